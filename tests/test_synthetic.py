import numpy as np
import pytest
import torch

from frsnet.data import synthetic as S
from frsnet.data.synthetic import Layer, SyntheticStereoDataset, Texture

H, W = 48, 96


def _warp_right(right, disp):
    """Bilinear backward warp of the right view into the left view (numpy reference)."""
    h, w = disp.shape
    xr = np.arange(w, dtype=np.float32)[None, :] - disp
    yy = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    return S._bilinear(right, xr, yy)


def _occlusion_loops(disp, tol=1.0):
    """Explicit loops: a left pixel is occluded when its right position falls outside the image or
    another left pixel with a clearly larger disparity lands within half a pixel of it."""
    h, w = disp.shape
    occ = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            xr = x - disp[y, x]
            if xr < 0 or xr > w - 1:
                occ[y, x] = True
                continue
            for x2 in range(w):
                if disp[y, x2] > disp[y, x] + tol and abs((x2 - disp[y, x2]) - xr) < 0.5:
                    occ[y, x] = True
                    break
    return occ


def test_bilinear_matches_loop_reference():
    rng = np.random.default_rng(1)
    img = rng.random((5, 7, 3), dtype=np.float32)
    u = rng.uniform(-3, 10, 50).astype(np.float32)
    v = rng.uniform(-3, 8, 50).astype(np.float32)
    out = S._bilinear(img, u, v)
    for i in range(50):
        x, y = min(max(u[i], 0), 6), min(max(v[i], 0), 4)
        x0, y0 = min(int(x), 5), min(int(y), 3)
        fx, fy = x - x0, y - y0
        ref = ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x0 + 1]
               + (1 - fx) * fy * img[y0 + 1, x0] + fx * fy * img[y0 + 1, x0 + 1])
        np.testing.assert_allclose(out[i], ref, atol=1e-5)
    # mirror mode: reflecting about the borders
    m = S._bilinear(img, np.array([-1.0, 7.0, 13.0], np.float32), np.zeros(3, np.float32), mirror=True)
    np.testing.assert_allclose(m, img[0, [1, 5, 1]], atol=1e-5)


def test_polygon_inside_matches_matplotlib_path():
    mpath = pytest.importorskip("matplotlib.path")
    rng = np.random.default_rng(2)
    shape, bbox = S._random_shape(rng, 20.0, 15.0, 12.0, kind="polygon")
    layer = Layer(shape, bbox, (0.0, 0.0, 1.0), Texture(np.zeros((1, 1, 3), np.float32)))
    pts = rng.uniform(0, 40, (400, 2)).astype(np.float32)
    ours = layer.inside(pts[:, 0], pts[:, 1])
    ref = mpath.Path(np.stack([shape[1], shape[2]], 1)).contains_points(pts)
    assert (ours == ref).mean() > 0.99  # points exactly on an edge may differ
    assert ours.any() and not ours.all()


def test_forward_warp_matches_loop_reference():
    rng = np.random.default_rng(3)
    h, w = 3, 20
    left = rng.random((h, w, 3), dtype=np.float32)
    labels = np.repeat((np.arange(w) // 6)[None], h, 0)
    disp = (rng.uniform(0, 4, (h, w)) * 0 + rng.uniform(0, 5, labels.max() + 1)[labels]
            + 0.1 * np.arange(w)[None]).astype(np.float32)
    right, owner = S.forward_warp(left, disp, labels)
    for y in range(h):
        zb = np.full(w, -1.0)
        col = np.zeros((w, 3))
        for x in range(w):
            xb = x + 1 if x + 1 < w and labels[y, x + 1] == labels[y, x] else x
            pa, pb = x - disp[y, x], xb - disp[y, xb]
            for xi in range(int(np.ceil(min(pa, pb))), int(np.floor(max(pa, pb) + 1e-4)) + 1):
                if not 0 <= xi < w:
                    continue
                t = 0.0 if pb == pa else min(max((xi - pa) / (pb - pa), 0), 1)
                d = disp[y, x] * (1 - t) + disp[y, xb] * t
                if d > zb[xi]:
                    zb[xi] = d
                    col[xi] = left[y, x] * (1 - t) + left[y, xb] * t
        covered = zb >= 0
        np.testing.assert_array_equal(owner[y] >= 0, covered)
        np.testing.assert_allclose(right[y][covered], col[covered], atol=1e-5)


def test_integer_disparity_layers_warp_exactly():
    rng = np.random.default_rng(4)
    tex = S.value_noise(rng, 64, 160, 3, base_cell=8)
    layers = [
        Layer(("full",), (-2, W + 40, -2, H + 2), (0.0, 0.0, 3.0), Texture(tex)),
        Layer(("ellipse", 40.0, 24.0, 15.0, 10.0, 0.3), (25, 55, 9, 39), (0.0, 0.0, 11.0), Texture(tex[::-1].copy())),
        Layer(("polygon", np.array([60.0, 80, 75]), np.array([5.0, 10, 40])), (60, 80, 5, 40), (0.0, 0.0, 7.0),
              Texture(np.full((1, 1, 3), 0.3, np.float32))),
    ]
    left, disp, ids_l = S.render_layers(layers, H, W, "left")
    right, _, ids_r = S.render_layers(layers, H, W, "right")
    noc = S.visible_mask(disp, ids_l, ids_r)
    assert set(np.unique(disp)) == {3.0, 7.0, 11.0}
    warped = _warp_right(right, disp)
    assert noc.mean() > 0.7
    np.testing.assert_allclose(warped[noc], left[noc], atol=1e-5)
    # the loop reference agrees with the generator's visibility on these integer disparities
    occ = _occlusion_loops(disp, tol=0.5)
    assert ((~occ) == noc).mean() > 0.97


@pytest.mark.parametrize("mode,scene", [("layers", "driving"), ("layers", "indoor"), ("layers", "random"),
                                        ("photo", None)])
def test_warp_consistency_on_non_occluded_pixels(mode, scene):
    ds = SyntheticStereoDataset((H, W), length=4, seed=7, mode=mode, scene=scene, photometric=False)
    for i in range(2):
        s = ds.sample(i)
        occ = _occlusion_loops(s.disp)
        vis = ~occ
        assert vis.mean() > 0.5
        err = np.abs(_warp_right(s.right, s.disp) - s.left).mean(axis=2)
        # a wrong disparity (1.5 px off) must do clearly worse: the check has teeth
        err_bad = np.abs(_warp_right(s.right, s.disp + 1.5) - s.left).mean(axis=2)
        # residuals are bilinear re-interpolation of fine texture (exactness on integer
        # disparities is tested above)
        assert np.median(err[vis]) < 0.02
        assert np.percentile(err[vis], 90) < 0.1
        assert err[vis].mean() < 0.5 * err_bad[vis].mean()
        # the generator's own mask: pixels whose right neighbours show the same surface
        assert err[s.noc].mean() < 0.03
        assert (vis[s.noc]).mean() > 0.97


@pytest.mark.parametrize("mode", ["layers", "photo", "mixed"])
def test_determinism_and_range(mode):
    a = SyntheticStereoDataset((H, W), length=3, seed=11, mode=mode, max_disp=20)
    b = SyntheticStereoDataset((H, W), length=3, seed=11, mode=mode, max_disp=20)
    c = SyntheticStereoDataset((H, W), length=3, seed=12, mode=mode, max_disp=20)
    ia, ib, ic = a[1], b[1], c[1]
    for k in ("left", "right", "disp", "valid", "valid_noc"):
        assert torch.equal(ia[k], ib[k])
    assert not torch.equal(ia["left"], ic["left"])
    assert not torch.equal(ia["left"], a[2]["left"])  # items differ too
    for item in (ia, ic):
        assert item["left"].shape == (3, H, W) and item["left"].dtype == torch.float32
        assert item["disp"].shape == (1, H, W) and item["disp"].dtype == torch.float32
        assert item["valid"].dtype == torch.bool and item["valid"].all()
        assert 0 <= item["left"].min() and item["right"].max() <= 1
        assert item["disp"].min() >= 0 and item["disp"].max() <= 20
        assert torch.equal(item["disp_noc"], item["disp"] * item["valid_noc"])


def test_scene_types_have_their_structure():
    rng = np.random.default_rng(0)
    md = 40.0
    for seed in range(3):
        s = S.generate_layers(np.random.default_rng(seed), 64, 128, md, scene="driving", photometric_noise=False)
        # zero-disparity sky somewhere, disparity growing towards the bottom (ground plane)
        assert (s.disp == 0).any()
        assert np.median(s.disp[-1]) > np.median(s.disp[20]) + 5
        s = S.generate_layers(np.random.default_rng(seed), 64, 128, md, scene="indoor", photometric_noise=False)
        assert s.disp.min() > 0 and s.disp.max() <= md
    # large disparities are reachable at full resolution
    assert S.default_max_disp(960) >= 192
    s = S.generate_layers(rng, 96, 960, None, scene="random", photometric_noise=False)
    assert s.disp.max() > 96 and s.disp.max() <= 192


def test_photo_mode_with_given_image_and_no_skimage(monkeypatch):
    img = S.value_noise(np.random.default_rng(0), 80, 160, 3, base_cell=10)
    s = S.generate_photo(np.random.default_rng(1), H, W, 16, photometric_noise=False, image=img)
    assert s.disp.shape == (H, W) and 0 <= s.disp.min() and s.disp.max() <= 16
    monkeypatch.setitem(S._PHOTO_CACHE, "images", [])
    s = S.generate(np.random.default_rng(2), H, W, "mixed")
    assert np.isfinite(s.left).all()


def test_bad_arguments():
    with pytest.raises(ValueError, match="mode"):
        SyntheticStereoDataset((H, W), mode="nope")
    with pytest.raises(ValueError, match="scene"):
        S.generate_layers(np.random.default_rng(0), H, W, scene="beach")
    with pytest.raises(ValueError):
        SyntheticStereoDataset((2, 2))


def test_per_pair_max_disp_range():
    """``max_disp=[lo, hi]``: each pair draws its own maximum in [lo, hi]; deterministic; in range."""
    d = SyntheticStereoDataset((H, W), length=12, seed=4, mode="mixed", max_disp=[8, 40])
    again = SyntheticStereoDataset((H, W), length=12, seed=4, mode="mixed", max_disp=[8, 40])
    maxima = []
    for i in range(12):
        item = d[i]
        assert torch.equal(item["disp"], again[i]["disp"])
        assert item["disp"].min() >= 0 and item["disp"].max() <= 40
        maxima.append(float(item["disp"].max()))
    assert max(maxima) - min(maxima) > 8  # the ranges really differ between pairs
    with pytest.raises(ValueError, match="range"):
        SyntheticStereoDataset((H, W), max_disp=[40, 8])
    with pytest.raises(ValueError, match="range"):
        SyntheticStereoDataset((H, W), max_disp=[8, 20, 40])


def test_max_disp_dist_log_spreads_pairs_evenly_over_octaves():
    """``max_disp_dist="log"``: the per-pair bound is log-uniform (each octave of [8, 128] gets a quarter
    of the pairs); "uniform" keeps the draw it always made (explicit formula); bad names refused."""
    n = 4000
    log = SyntheticStereoDataset((H, W), length=n, seed=3, max_disp=[8, 128], max_disp_dist="log")
    uni = SyntheticStereoDataset((H, W), length=n, seed=3, max_disp=[8, 128])
    m_log = np.array([log.pair_max_disp(i) for i in range(n)])
    m_uni = np.array([uni.pair_max_disp(i) for i in range(n)])
    ref = np.array([np.random.default_rng([3, i, 1]).uniform(8, 128) for i in range(n)])
    np.testing.assert_array_equal(m_uni, ref)
    assert m_log.min() >= 8 and m_log.max() <= 128
    for lo in (8, 16, 32, 64):  # binomial sd of a quarter of 4000 is ~27 pairs: 0.03 is > 4 sd
        assert abs(np.mean((m_log >= lo) & (m_log < 2 * lo)) - 0.25) < 0.03
    assert np.mean(m_uni < 16) < 0.1  # uniform: only 1/15 of the pairs below 16 px
    fixed = SyntheticStereoDataset((H, W), length=4, max_disp=40, max_disp_dist="log")
    assert fixed.pair_max_disp(2) == 40.0  # a single bound is not drawn
    with pytest.raises(ValueError, match="max_disp_dist"):
        SyntheticStereoDataset((H, W), max_disp=[8, 128], max_disp_dist="normal")


# (mode, max_disp, seed, index) -> mean left, mean right, mean disp, disp at (50, 100), noc pixels: recorded
# at 96x192 with the single-module generator before it became a package (issue 11), so the split and
# the new options (off by default) provably leave the pairs as they were. Tolerances absorb only
# float-library differences between machines; any change to a draw or a formula moves these grossly.
_FINGERPRINTS = [
    ("layers", None, 0, 5, 0.118310, 0.132212, 9.00841, 37.45314, 14865),
    ("photo", None, 2, 17, 0.349790, 0.401526, 15.60766, 22.28051, 13809),
    ("mixed", [24, 128], 7, 3, 0.516601, 0.432443, 32.10343, 22.54188, 10812),
    ("layers", [24, 128], 123, 999, 0.486040, 0.341329, 22.18078, 3.32092, 15085),
    ("photo", [24, 128], 0, 0, 0.551546, 0.356507, 18.41917, 13.92518, 13121),
    ("mixed", None, 100000, 11, 0.381343, 0.269994, 13.18848, 9.45364, 16109),
]


@pytest.mark.parametrize("mode,max_disp,seed,index,ml,mr,md,d0,noc", _FINGERPRINTS)
def test_pairs_unchanged_since_the_single_module(mode, max_disp, seed, index, ml, mr, md, d0, noc, monkeypatch):
    monkeypatch.setenv("FRSNET_PHOTO_DIR", "/nonexistent/frsnet-photos")  # "auto" falls back to skimage
    kw = dict(size=(96, 192), length=1000, seed=seed, mode=mode, max_disp=max_disp)
    s = SyntheticStereoDataset(**kw).sample(index)
    assert float(s.left.mean()) == pytest.approx(ml, abs=2e-6)
    assert float(s.right.mean()) == pytest.approx(mr, abs=2e-6)
    assert float(s.disp.mean()) == pytest.approx(md, abs=2e-5)
    assert float(s.disp[50, 100]) == pytest.approx(d0, abs=2e-5)
    assert abs(int(s.noc.sum()) - noc) <= 10
    # the options' "off" values are the defaults, bit for bit
    for opts in ({"photos": "skimage", "camera": "none"}, {"photos": "auto", "camera": {}}, {"camera": {"jpeg": 0.0}}):
        t = SyntheticStereoDataset(**kw, **opts).sample(index)
        for k in ("left", "right", "disp", "noc"):
            np.testing.assert_array_equal(getattr(t, k), getattr(s, k))


def test_warp_consistency_mixed_mode():
    """``mixed`` dispatches to the two generators tested above; its pairs are as consistent."""
    ds = SyntheticStereoDataset((H, W), length=6, seed=3, mode="mixed", photometric=False)
    for i in range(4):
        s = ds.sample(i)
        err = np.abs(_warp_right(s.right, s.disp) - s.left).mean(axis=2)
        assert s.noc.mean() > 0.5 and err[s.noc].mean() < 0.03
