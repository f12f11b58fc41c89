"""The "ember" colour map: perceptual (monotonic lightness), in gamut, and colorize's indexing."""
import numpy as np
import pytest

from frsnet.io.colormap import colorize, ember_lut, lab_to_linear_rgb, linear_to_srgb, srgb_to_lab


def test_lut_lightness_is_monotonic_and_spans_the_range():
    lut = ember_lut()
    assert lut.shape == (256, 3) and lut.dtype == np.uint8
    lightness = srgb_to_lab(lut / 255.0)[:, 0]
    assert (np.diff(lightness) > 0).all()
    assert lightness[0] < 15 and lightness[-1] > 90
    # roughly uniform steps (perceptual): no step more than 3x the mean step
    assert np.diff(lightness).max() < 3 * np.diff(lightness).mean()


def test_lab_round_trip():
    rng = np.random.default_rng()
    rgb = rng.random((50, 3))
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    lab = srgb_to_lab(rgb)
    np.testing.assert_allclose(lab_to_linear_rgb(lab), lin, atol=1e-9)
    np.testing.assert_allclose(linear_to_srgb(lab_to_linear_rgb(lab)), rgb, atol=1e-9)


def test_colorize_against_explicit_loop():
    rng = np.random.default_rng()
    d = (rng.random((6, 8)) * 50 - 5).astype(np.float32)
    d[0, 0] = np.nan
    rgb, vmax = colorize(d, vmax=40.0)
    assert vmax == 40.0 and rgb.shape == (6, 8, 3) and rgb.dtype == np.uint8
    lut = ember_lut()
    for i in range(6):
        for j in range(8):
            x = float(d[i, j])
            if not np.isfinite(x) or x <= 0:
                assert rgb[i, j].tolist() == [0, 0, 0]
            else:
                k = int(round(min(x / 40.0, 1.0) * 255))
                assert rgb[i, j].tolist() == lut[k].tolist()


def test_auto_range_and_errors():
    d = np.array([[0.0, 2.0, 8.0]], np.float32)
    rgb, vmax = colorize(d)
    assert vmax == 8.0
    assert rgb[0, 2].tolist() == ember_lut()[-1].tolist()
    assert colorize(np.zeros((2, 2)))[1] == 1.0  # nothing valid: a harmless default range
    with pytest.raises(ValueError):
        colorize(d, vmax=-1.0)


def test_colorize_by_blocks_matches_the_per_pixel_lookup():
    rng = np.random.default_rng(4)
    d = rng.uniform(-5, 100, (600, 6)).astype(np.float32)  # taller than one 256-row block
    d[0, 0] = np.inf
    rgb, vmax = colorize(d)
    lut = ember_lut()
    assert vmax == float(d[np.isfinite(d) & (d > 0)].max())
    for (y, x), v in np.ndenumerate(d):
        want = lut[int(np.rint(min(max(v / vmax, 0), 1) * 255))] if np.isfinite(v) and v > 0 else (0, 0, 0)
        assert tuple(rgb[y, x]) == tuple(want)
