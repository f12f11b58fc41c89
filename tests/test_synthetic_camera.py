"""Camera realism effects of the synthetic generator (frsnet/data/synthetic/camera.py)."""
import numpy as np
import pytest

from frsnet.data import synthetic as S
from frsnet.data.synthetic import EFFECTS, Camera, SyntheticStereoDataset
from frsnet.data.synthetic.sample import RenderedPair

H, W = 48, 96
MD = [12, 30]


def _warp_right(right, disp):
    """Bilinear backward warp of the right view into the left view (numpy reference)."""
    h, w = disp.shape
    xr = np.arange(w, dtype=np.float32)[None, :] - disp
    yy = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    return S._bilinear(right, xr, yy)


def _ds(mode, camera, seed=5, photometric=False, size=(H, W)):
    return SyntheticStereoDataset(size, length=8, seed=seed, mode=mode, max_disp=MD, camera=camera,
                                  photometric=photometric)


@pytest.mark.parametrize("mode", ["layers", "photo"])
@pytest.mark.parametrize("effect", EFFECTS)
def test_each_effect_is_deterministic_in_range_and_really_on(mode, effect):
    on, off = _ds(mode, {effect: 1.0}), _ds(mode, "none")
    for i in (0, 3):
        a, b, ref = on.sample(i), _ds(mode, {effect: 1.0}).sample(i), off.sample(i)
        for k in ("left", "right", "disp", "noc"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert a.left.shape == (H, W, 3) and a.left.dtype == np.float32 and a.right.dtype == np.float32
        assert a.disp.shape == (H, W) and a.disp.dtype == np.float32 and a.noc.dtype == bool
        for img in (a.left, a.right):
            assert np.isfinite(img).all() and img.min() >= 0 and img.max() <= 1
        assert a.disp.min() >= 0 and a.disp.max() <= MD[1]
        assert not (np.array_equal(a.left, ref.left) and np.array_equal(a.right, ref.right))
        if effect != "stretch":  # effects draw from their own streams: same scene, same ground truth
            np.testing.assert_array_equal(a.disp, ref.disp)
            if effect != "occluders":
                np.testing.assert_array_equal(a.noc, ref.noc)


def test_probability_zero_and_one_and_independence():
    probs = {"jpeg": 1.0, "vignetting": 0.0}
    cam = Camera(probs, [1, 2])
    assert cam.on["jpeg"] and not cam.on["vignetting"] and not cam.on["stretch"]
    # turning another effect on does not change this one's decision or parameters
    a = Camera({"jpeg": 1.0}, [1, 2]).rng["jpeg"].random()
    b = Camera({"jpeg": 1.0, "defocus": 1.0, "stretch": 1.0}, [1, 2]).rng["jpeg"].random()
    assert a == b
    # with probability p an effect is on in about p of the pairs
    frac = np.mean([Camera({"exposure": 0.3}, [0, i]).on["exposure"] for i in range(400)])
    assert 0.22 < frac < 0.38


@pytest.mark.parametrize("mode", ["layers", "photo"])
@pytest.mark.parametrize("effect", ["stretch", "occluders", "textureless"])
def test_geometric_effects_keep_warp_consistency(mode, effect):
    """Stretch resamples both views and scales the disparity; occluders hide right pixels and take
    the left pixels they hide out of ``noc``; a textureless surface is painted alike in both views.
    Warping the right view by the ground truth still reproduces the left view on ``noc``."""
    ds = _ds(mode, {effect: 1.0}, seed=9)
    for i in range(3):
        s = ds.sample(i)
        err = np.abs(_warp_right(s.right, s.disp) - s.left).mean(axis=2)
        err_bad = np.abs(_warp_right(s.right, s.disp + 1.5) - s.left).mean(axis=2)
        assert s.noc.mean() > 0.4
        assert np.median(err[s.noc]) < 0.02
        assert err[s.noc].mean() < 0.04
        assert err[s.noc].mean() < 0.6 * err_bad[s.noc].mean()


def test_occluders_only_remove_visible_pixels():
    on, off = _ds("layers", {"occluders": 1.0}), _ds("layers", "none")
    for i in range(3):
        a, b = on.sample(i), off.sample(i)
        assert not (a.noc & ~b.noc).any() and (b.noc & ~a.noc).any()
        np.testing.assert_array_equal(a.left, b.left)  # the left view never sees them


def test_vertical_misalignment_breaks_exact_consistency_by_design():
    """``misalign`` shifts the right view by 0.1-0.5 px vertically and keeps the ground truth: the one
    effect that breaks the warp consistency (as imperfect rectification does). Undoing the shift
    restores it."""
    on, off = _ds("layers", {"misalign": 1.0}), _ds("layers", "none")
    for i in range(3):
        a, b = on.sample(i), off.sample(i)
        np.testing.assert_array_equal(a.disp, b.disp)
        np.testing.assert_array_equal(a.left, b.left)
        assert np.abs(a.right - b.right).mean() > 1e-3
        ea = np.abs(_warp_right(a.right, a.disp) - a.left).mean(axis=2)[a.noc].mean()
        eb = np.abs(_warp_right(b.right, b.disp) - b.left).mean(axis=2)[b.noc].mean()
        assert ea > eb


def _plane_pair(h, w, a, b, c, ids=None):
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    disp = (a * xs + b * ys + c).astype(np.float32)
    img = np.random.default_rng(0).random((h, w, 3), dtype=np.float32)
    ids = np.zeros((h, w), np.int16) if ids is None else ids
    return RenderedPair(img, img.copy(), disp, np.ones((h, w), bool), ids, ids.copy())


@pytest.mark.parametrize("key", [[0, 1], [3, 7], [11, 2]])
def test_stretch_scales_the_ground_truth_exactly(key):
    cam = Camera({"stretch": 1.0}, key)
    fx, fy = cam.stretch
    assert 0.8 * 0.9 <= fx <= 1.25 * 1.1 and 0.8 <= fy <= 1.25
    hs, ws, md = cam.source_size(40, 80, 30.0)
    assert md == pytest.approx(30.0 / fx)
    # a constant disparity c becomes fx * c everywhere
    out = cam.geometry(_plane_pair(hs, ws, 0.0, 0.0, 7.0), 40, 80)
    assert out.disp.shape == (40, 80) and out.left.shape == (40, 80, 3)
    np.testing.assert_allclose(out.disp, np.float32(fx) * np.float32(7.0), rtol=1e-6)
    # a plane a*x + b*y + c in source px is the plane with slopes a (x) and fx*b/fy (y) in target px:
    # the disparity of a horizontally stretched image grows with it
    out = Camera({"stretch": 1.0}, key).geometry(_plane_pair(hs, ws, 0.1, 0.05, 2.0), 40, 80)
    np.testing.assert_allclose(np.diff(out.disp, axis=1), 0.1, atol=2e-4)
    np.testing.assert_allclose(np.diff(out.disp, axis=0), fx * 0.05 / fy, atol=2e-4)
    # across a surface edge the disparity is not blended: every value is one surface's
    ids = np.zeros((hs, ws), np.int16)
    ids[:, ws // 2:] = 1
    p = _plane_pair(hs, ws, 0.0, 0.0, 3.0, ids)
    p.disp[:, ws // 2:] = 9.0
    out = Camera({"stretch": 1.0}, key).geometry(p, 40, 80)
    v = out.disp.ravel()
    assert (np.isclose(v, 3.0 * fx, rtol=1e-6) | np.isclose(v, 9.0 * fx, rtol=1e-6)).all()


@pytest.mark.parametrize("mode", ["layers", "photo", "mixed"])
def test_default_camera_keeps_disparities_in_range(mode):
    ds = SyntheticStereoDataset((H, W), length=10, seed=2, mode=mode, max_disp=[8, 40], camera="default")
    for i in range(10):
        s = ds.sample(i)
        assert s.disp.min() >= 0 and s.disp.max() <= 40
        for img in (s.left, s.right):
            assert img.dtype == np.float32 and img.min() >= 0 and img.max() <= 1
        item = ds[i]
        assert item["left"].shape == (3, H, W) and bool(item["valid"].all())


def test_camera_option_errors():
    with pytest.raises(ValueError, match="unknown camera effect"):
        SyntheticStereoDataset((H, W), camera={"lens_flare": 0.5})
    with pytest.raises(ValueError, match="probability"):
        SyntheticStereoDataset((H, W), camera={"jpeg": 1.5})
    with pytest.raises(ValueError, match="camera"):
        SyntheticStereoDataset((H, W), camera="strong")
    assert S.parse_camera("default") == S.DEFAULT_CAMERA and S.parse_camera({"jpeg": 0}) is None
