"""Cut-out objects pasted in front of photo pairs (synthetic/objects.py)."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from frsnet.data.synthetic import SyntheticStereoDataset, generate_photo, object_source, objects_for, paste_objects
from frsnet.data.synthetic.objects import _fit


def _disc(size=40, colour=(0.9, 0.1, 0.1)):
    """An RGBA cut-out: a coloured disc on a transparent (garbage-coloured) surround."""
    yy, xx = np.mgrid[0:size, 0:size]
    a = ((yy - size / 2 + 0.5) ** 2 + (xx - size / 2 + 0.5) ** 2 <= (size / 2 - 2) ** 2).astype(np.float32)
    rgb = np.where(a[..., None] > 0, np.array(colour, np.float32), np.float32(1.0))  # white outside
    return np.concatenate([rgb, a[..., None]], axis=2).astype(np.float32)


def _scene(h=64, w=96, seed=0):
    rng = np.random.default_rng(seed)
    left = rng.random((h, w, 3)).astype(np.float32)
    disp = np.tile(np.linspace(2, 20, w, dtype=np.float32), (h, 1))
    labels = np.zeros((h, w), np.int64)
    labels[:, w // 2:] = 1
    return left, disp, labels


def test_fit_does_not_bleed_the_surround():
    rgb, alpha = _fit(_disc(40), 25, 25)
    inside = alpha > 0.5
    assert inside.sum() > 100
    # a white surround would pull the red disc's edge towards white without un-premultiplying
    np.testing.assert_allclose(rgb[inside], np.broadcast_to([0.9, 0.1, 0.1], rgb[inside].shape), atol=1e-4)


@pytest.mark.parametrize("seed", range(4))
def test_paste_objects_in_front_and_consistent(seed):
    left, disp, labels = _scene(seed=seed)
    max_disp = 40.0
    rng = np.random.default_rng(seed)
    colours = [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)]
    cuts = [_disc(40, colours[0]), _disc(30, colours[1])]
    l2, d2, lab2 = paste_objects(rng, left, disp, labels, cuts, max_disp)
    assert l2.shape == left.shape and d2.dtype == np.float32 and lab2.shape == labels.shape
    assert d2.min() >= 0 and d2.max() <= max_disp
    new = lab2 > labels.max()
    # explicit check, pixel by pixel: an object pixel has the object's colour and is nearer than the
    # (moved back) scene it covers by at least 5 % of max_disp; every other pixel keeps its colour
    # and its label, and its disparity is the scene's scaled by one common factor
    scale = None
    for y in range(disp.shape[0]):
        for x in range(disp.shape[1]):
            if new[y, x]:
                assert any(np.allclose(l2[y, x], colour, atol=1e-3) for colour in colours)
            else:
                assert lab2[y, x] == labels[y, x]
                np.testing.assert_array_equal(l2[y, x], left[y, x])
                f = d2[y, x] / disp[y, x]
                scale = f if scale is None else scale
                assert abs(f - scale) < 1e-4
    assert scale is not None and 0.5 - 1e-4 <= scale <= 0.85 + 1e-4
    for k in np.unique(lab2[new]):
        m = lab2 == k
        assert (d2[m] >= disp[m] * scale + 0.05 * max_disp - 1e-3).all()
        # one plane per object: d = c + a x + b y fits exactly
        ys, xs = np.nonzero(m)
        A = np.stack([np.ones_like(xs), xs, ys], 1).astype(np.float64)
        coef, *_ = np.linalg.lstsq(A, d2[m].astype(np.float64), rcond=None)
        assert np.abs(A @ coef - d2[m]).max() < 1e-3
        assert np.abs(coef[1:]).max() <= 0.03 + 1e-6


def test_no_cutouts_is_the_old_pair():
    img = np.random.default_rng(3).random((48, 64, 3)).astype(np.float32)
    a = generate_photo(np.random.default_rng(1), 48, 64, 16.0, photometric_noise=False, image=img)
    b = generate_photo(np.random.default_rng(1), 48, 64, 16.0, photometric_noise=False, image=img, cutouts=[])
    np.testing.assert_array_equal(a.right, b.right)
    np.testing.assert_array_equal(a.disp, b.disp)


def test_pair_with_objects_warps_consistently():
    """The right view is rendered from the pasted left view: on visible pixels the ground truth maps
    the right view back onto the left view (integer-valued object planes keep it exact)."""
    h, w = 48, 96
    img = np.repeat(np.linspace(0.2, 0.6, w, dtype=np.float32)[None, :, None], 3, 2).repeat(h, 0)  # smooth ramp
    found = False
    for seed in range(8):
        s = generate_photo(np.random.default_rng(seed), h, w, 24.0, photometric_noise=False, image=img,
                           cutouts=[_disc(40)])
        red = (s.left[..., 0] > 0.8) & (s.left[..., 1] < 0.2)
        if red.sum() < 20:
            continue
        found = True
        ys, xs = np.nonzero(red & s.noc)
        xr = np.round(xs - s.disp[ys, xs]).astype(int)
        ok = (xr >= 0) & (xr < w)
        assert ok.sum() >= 10
        # the object pixels land on object-coloured right pixels (the object is in front of everything)
        assert (s.right[ys[ok], xr[ok], 0] > 0.6).mean() > 0.9
    assert found


def _write_folder(tmp_path, n=3):
    rows = ["file\tkind"]
    for i in range(n):
        a = (_disc(32 + 8 * i) * 255).astype(np.uint8)
        Image.fromarray(a, "RGBA").save(tmp_path / f"o{i}.png")
        rows.append(f"o{i}.png\tphoto")
    Image.fromarray(np.zeros((16, 16, 4), np.uint8), "RGBA").save(tmp_path / "g.png")
    rows.append("g.png\tgraphic")
    (tmp_path / "MANIFEST.tsv").write_text("\n".join(rows) + "\n")


def test_object_folder_and_dataset(tmp_path, monkeypatch):
    _write_folder(tmp_path)
    assert object_source("none") == "none" and object_source(None) == "none"
    src = object_source(str(tmp_path))
    folder = objects_for(src)
    assert len(folder) == 3  # the graphic is not read
    assert folder[0].shape[2] == 4 and folder[0].max() <= 1.0
    monkeypatch.setenv("FRSNET_OBJECT_DIR", str(tmp_path / "missing"))
    assert object_source("auto") == "none"
    monkeypatch.setenv("FRSNET_OBJECT_DIR", str(tmp_path))
    assert object_source("auto") == src
    kw = dict(length=4, seed=2, mode="photo", photometric=False)
    a = SyntheticStereoDataset((48, 64), objects=str(tmp_path), **kw)
    b = SyntheticStereoDataset((48, 64), objects=str(tmp_path), **kw)
    c = SyntheticStereoDataset((48, 64), **kw)
    for i in range(4):
        np.testing.assert_array_equal(a.sample(i).right, b.sample(i).right)  # deterministic
    assert any(not np.array_equal(a.sample(i).disp, c.sample(i).disp) for i in range(4))
    with pytest.raises(FileNotFoundError, match="objects"):
        SyntheticStereoDataset((48, 64), objects=str(tmp_path / "nope"), **kw)
    with pytest.raises(ValueError, match="objects_per_pair"):
        SyntheticStereoDataset((48, 64), objects=str(tmp_path), objects_per_pair=0, **kw)


def test_trainer_names_the_synthetic_sources(tmp_path):
    from frsnet.train.data import Augmented, synthetic_sources

    ds = SyntheticStereoDataset((32, 48), length=2, mode="photo", photos="none", objects="none")
    assert synthetic_sources(ds) == "photo pairs, photos none, objects none"
    assert synthetic_sources(Augmented(ds, None)) == synthetic_sources(ds)
    assert synthetic_sources([1, 2]) == ""
