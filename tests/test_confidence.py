"""Confidence cues against explicit-loop references, and the combined confidence on a built scene."""
import math

import numpy as np
import pytest
import torch

from reference_helpers import sample_row
from frsnet.models.confidence import (
    HeadDistribution,
    WithConfidence,
    lr_difference,
    peak_mass,
    photometric_error,
    right_disparity,
    rival_zncc,
    zncc,
)


def test_lr_difference_matches_loops():
    h, w = 5, 17
    dl = torch.rand(1, 1, h, w) * 6
    dr = torch.rand(1, 1, h, w) * 6
    diff, inside = lr_difference(dl, dr)
    for y in range(h):
        for x in range(w):
            seen = sample_row(dr[0, 0, y].tolist(), x - float(dl[0, 0, y, x]))
            if seen is None:
                assert not inside[0, 0, y, x] and math.isinf(diff[0, 0, y, x])
            else:
                assert inside[0, 0, y, x]
                assert float(diff[0, 0, y, x]) == pytest.approx(abs(float(dl[0, 0, y, x]) - seen), abs=1e-5)


def test_consistent_constant_disparities_agree():
    d = torch.full((1, 1, 8, 40), 5.0)
    diff, inside = lr_difference(d, d)
    assert torch.all(diff[inside] < 1e-5) and not inside[..., :5].any() and inside[..., 5:].all()


def _box_ref(img, y, x, window):
    """Mean of img over the window centred on (y, x), replicate-padded."""
    h, w = len(img), len(img[0])
    r = window // 2
    vals = [img[min(max(y + dy, 0), h - 1)][min(max(x + dx, 0), w - 1)]
            for dy in range(-r, r + 1) for dx in range(-r, r + 1)]
    return sum(vals) / len(vals)


def test_photometric_error_matches_loops():
    h, w, win = 6, 14, 3
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    disp = torch.rand(1, 1, h, w) * 4
    out = photometric_error(left, right, disp, window=win)
    per = [[0.0] * w for _ in range(h)]
    for y in range(h):
        for x in range(w):
            xs = x - float(disp[0, 0, y, x])
            if xs < 0 or xs > w - 1:
                per[y][x] = 1.0
                continue
            per[y][x] = sum(abs(float(left[0, c, y, x]) - sample_row(right[0, c, y].tolist(), xs))
                            for c in range(3)) / 3
    for y in range(h):
        for x in range(w):
            assert float(out[0, 0, y, x]) == pytest.approx(_box_ref(per, y, x, win), abs=1e-5)


def test_zncc_matches_loops_and_flat_patches_score_zero():
    h, w, win = 7, 12, 3
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    disp = torch.zeros(1, 1, h, w)
    out = zncc(left, right, disp, window=win)
    a = left.mean(1)[0].tolist()
    b = right.mean(1)[0].tolist()
    for y in range(h):
        for x in range(w):
            ma, mb = _box_ref(a, y, x, win), _box_ref(b, y, x, win)
            va = _box_ref([[v * v for v in r] for r in a], y, x, win) - ma * ma
            vb = _box_ref([[v * v for v in r] for r in b], y, x, win) - mb * mb
            cov = _box_ref([[p * q for p, q in zip(ra, rb)] for ra, rb in zip(a, b)], y, x, win) - ma * mb
            ref = cov / max(math.sqrt(max(va, 0) * max(vb, 0)), 1e-4)
            assert float(out[0, 0, y, x]) == pytest.approx(max(-1, min(1, ref)), abs=1e-4)
    same = zncc(left, left, disp)
    assert torch.all(same[..., 3:-3, 3:-3] > 0.99)
    flat = zncc(torch.full((1, 3, 9, 9), 0.5), torch.full((1, 3, 9, 9), 0.5), torch.zeros(1, 1, 9, 9))
    assert torch.all(flat.abs() < 1e-3)


def test_rival_zncc_matches_loops():
    h, w, win = 6, 14, 3
    torch.manual_seed(3)
    left, right = torch.rand(1, 3, h, w, dtype=torch.float64), torch.rand(1, 3, h, w, dtype=torch.float64)
    disp = torch.rand(1, 1, h, w, dtype=torch.float64) * 6
    out = rival_zncc(left, right, disp, exclude=1.5, window=win, max_disp=7)
    a = left.mean(1)[0].tolist()
    b = right.mean(1)[0].tolist()
    for y in range(h):
        for x in range(w):
            best = -1.0
            for k in range(8):
                if abs(float(disp[0, 0, y, x]) - k) <= 1.5:
                    continue
                bk = [[row[max(u - k, 0)] for u in range(w)] for row in b]  # right shifted by k, edge replicated
                ma, mb = _box_ref(a, y, x, win), _box_ref(bk, y, x, win)
                va = _box_ref([[v * v for v in r] for r in a], y, x, win) - ma * ma
                vb = _box_ref([[v * v for v in r] for r in bk], y, x, win) - mb * mb
                cov = _box_ref([[p * q for p, q in zip(ra, rb)] for ra, rb in zip(a, bk)], y, x, win) - ma * mb
                best = max(best, max(-1, min(1, cov / max(math.sqrt(max(va, 0) * max(vb, 0)), 1e-4))))
            assert float(out[0, 0, y, x]) == pytest.approx(best, abs=1e-9)
    # a texture repeated every 4 px: another disparity matches as well as the true one (ambiguous)
    base = torch.rand(1, 3, 16, 4).repeat(1, 1, 1, 8)
    shifted = torch.roll(base, -2, dims=-1)  # right[x] = left[x + 2]: true disparity 2 (and 6, 10, ...)
    d = torch.full((1, 1, 16, 32), 2.0)
    rival = rival_zncc(base, shifted, d)
    own = zncc(base, shifted, d)
    inner = (slice(None), slice(None), slice(3, -3), slice(16, -3))
    assert torch.all(rival[inner] > own[inner] - 1e-4)
    unique = torch.rand(1, 3, 16, 32)
    rival_u = rival_zncc(unique, torch.roll(unique, -2, dims=-1), d)
    own_u = zncc(unique, torch.roll(unique, -2, dims=-1), d)
    assert float((own_u[inner] - rival_u[inner]).mean()) > 0.3


def test_peak_mass_matches_loops():
    logits = torch.randn(2, 8, 3, 4) * 3
    out = peak_mass(logits, radius=1)
    p = torch.softmax(logits, 1)
    for b in range(2):
        for y in range(3):
            for x in range(4):
                col = p[b, :, y, x].tolist()
                k = max(range(8), key=lambda i: col[i])
                ref = sum(col[j] for j in range(max(0, k - 1), min(8, k + 2)))
                assert float(out[b, 0, y, x]) == pytest.approx(ref, abs=1e-6)


def test_right_disparity_runs_the_mirrored_pair():
    seen = []

    def model(left, right):
        seen.append((left.clone(), right.clone()))
        return left[:, :1] * 10  # a "disparity" that remembers which image came in as the left view

    left, right = torch.rand(1, 3, 4, 9), torch.rand(1, 3, 4, 9)
    out = right_disparity(model, left, right)
    assert torch.equal(seen[0][0], right.flip(-1)) and torch.equal(seen[0][1], left.flip(-1))
    assert torch.allclose(out, right[:, :1] * 10)


def test_head_distribution_records_the_finest_logits():
    from frsnet.models.passes import TwoPass
    from frsnet.models.presets import _TINY, build_frsnet_aa

    net = build_frsnet_aa(**_TINY).eval()
    left, right = torch.rand(1, 3, 96, 192), torch.rand(1, 3, 96, 192)
    with torch.no_grad(), HeadDistribution(TwoPass(net)) as hd:
        TwoPass(net)(left, right)
    s = net.scales[-1]
    head = net.heads[str(s)]
    assert hd.supported and hd.scale == s
    assert hd.logits.shape == (1, head.num_disp, 96 // s, 192 // s)  # the full-resolution pass, last
    assert not net.heads[str(s)].final[0]._forward_hooks  # removed on exit


# ------------------------------------------------------------------ the combined confidence
def _layered_scene(h=96, w=192, seed=0):
    """Textured background at 8 px, a textured box at 24 px (left columns 100-140), a flat patch in
    the background (left columns 30-60, rows 20-70). Returns left, right (1, 3, H, W) and masks of the
    left view: textured visible background, the flat patch, the band the box hides in the right view."""
    rng = np.random.default_rng(seed)
    tb = rng.random((h, w + 64))
    tf = rng.random((h, w + 64))
    tb[20:70, 30:60] = 0.5  # texture coordinates = left columns: a flat patch seen by both views
    db, df, a, b = 8, 24, 100, 140
    left = np.empty((h, w))
    right = np.empty((h, w))
    for x in range(w):
        left[:, x] = tf[:, x] if a <= x < b else tb[:, x]
        xr = x
        right[:, xr] = tf[:, xr + df] if a - df <= xr < b - df else tb[:, xr + db]
    masks = {"textured": np.zeros((h, w), bool), "flat": np.zeros((h, w), bool), "occluded": np.zeros((h, w), bool)}
    masks["textured"][10:-10, 65:90] = True
    masks["flat"][25:65, 35:55] = True
    masks["occluded"][10:-10, a - (df - db) + 2: a - 2] = True
    to_t = lambda img: torch.from_numpy(np.repeat(img[None, None], 3, 1)).float()  # noqa: E731
    return to_t(left), to_t(right), masks


def test_confidence_is_low_on_flat_and_occluded_pixels():
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    from frsnet.eval.sgbm import SGBMMatcher

    left, right, masks = _layered_scene()
    model = WithConfidence(SGBMMatcher(max_disparity=32), lr_check=True)
    disp, conf, terms = model(left, right, cues=True)
    assert disp.shape == conf.shape == (1, 1, 96, 192)
    assert float(conf.min()) >= 0 and float(conf.max()) <= 1
    assert set(terms) == {"photometric", "zncc", "left_right"}
    c = conf[0, 0].numpy()
    textured = c[masks["textured"]].mean()
    assert textured > 0.5
    assert c[masks["flat"]].mean() < 0.75 * textured
    assert c[masks["occluded"]].mean() < 0.5 * textured


def test_confidence_of_a_network_with_two_passes():
    from frsnet.models.passes import TwoPass
    from frsnet.models.presets import _TINY, build_frsnet_aa

    net = TwoPass(build_frsnet_aa(**_TINY).eval())
    left, right = torch.rand(2, 3, 96, 192), torch.rand(2, 3, 96, 192)
    with torch.no_grad():
        disp, conf, terms = WithConfidence(net)(left, right, cues=True)
        plain = net(left, right)
    assert torch.allclose(disp, plain)  # the confidence does not change the disparity
    assert set(terms) == {"photometric", "zncc", "two_pass"} and conf.shape == (2, 1, 96, 192)
    assert torch.isfinite(conf).all() and float(conf.min()) >= 0 and float(conf.max()) <= 1


def test_api_returns_disparity_and_confidence():
    import frsnet

    class Shift(torch.nn.Module):
        def forward(self, left, right):
            return torch.full((left.shape[0], 1, *left.shape[-2:]), 3.0 * left.shape[-1] / 64)  # 3 px at 64 wide

    rng = np.random.default_rng(1)
    img = rng.random((40, 64, 3)).astype(np.float32)
    right = np.roll(img, -3, axis=1)  # the left view seen 3 px further left: disparity 3 everywhere
    disp, conf = frsnet.predict(img, right, model=Shift(), return_confidence=True, lr_check=True, max_side=32)
    assert disp.shape == conf.shape == (40, 64) and conf.dtype == np.float32
    assert 0 <= conf.min() and conf.max() <= 1
    assert conf[5:-5, 10:-5].mean() > 0.5  # consistent, textured, photometrically exact
    assert conf[:, :2].max() < 0.05  # matches that leave the right image fail the left-right check
    only = frsnet.predict(img, right, model=Shift())
    assert isinstance(only, np.ndarray) and np.allclose(only, disp)
    checked = frsnet.predict(img, right, model=Shift(), lr_check=True)  # the check alone, no confidence
    assert np.allclose(checked, disp)  # a model without final steps: its own map
    with pytest.raises(ValueError, match="hybrid excludes"):
        frsnet.predict(img, right, model=Shift(), lr_check=True, hybrid="sgbm")


def test_opinion_tier_matches_loops():
    from frsnet.models.confidence import opinion_tier

    g = torch.Generator().manual_seed(7)
    disp = torch.rand(2, 1, 5, 9, generator=g) * 20
    other = disp + (torch.rand(2, 1, 5, 9, generator=g) - 0.5) * 12
    accepted = torch.rand(2, 1, 5, 9, generator=g) > 0.3
    tier = opinion_tier(disp, other, accepted, 3.0)
    for b in range(2):
        for y in range(5):
            for x in range(9):
                if not accepted[b, 0, y, x]:
                    want = 0.5
                else:
                    want = 1.0 if abs(float(disp[b, 0, y, x]) - float(other[b, 0, y, x])) <= 3.0 else 0.0
                assert float(tier[b, 0, y, x]) == want
    with pytest.raises(ValueError, match="one shape"):
        opinion_tier(disp, other[:, :, :4], accepted, 3.0)


def test_sgbm_range_follows_the_estimate_and_the_width():
    from frsnet.eval.sgbm import range_for

    assert range_for(10.0, 640) == 16  # at least 16
    assert range_for(100.0, 640) == 112  # 110 rounded up to 16
    assert range_for(500.0, 200) == 192  # capped: SGBM needs the image wider than range + block // 2
    assert range_for(500.0, 194) == 176
    assert range_for(3.0, 18) is None  # not even 16 fits


def test_sgbm_check_ranks_by_its_verdict_first():
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    from frsnet.eval.sgbm import SGBMMatcher, sgbm_opinion

    left, right, masks = _layered_scene()
    sgbm = SGBMMatcher(max_disparity=32)
    with torch.no_grad():
        d_plain, c_plain = WithConfidence(sgbm)(left, right)
        d, conf, terms = WithConfidence(sgbm, sgbm_check=True)(left, right, cues=True)
    assert torch.equal(d, d_plain)  # the check ranks, it does not change the disparity
    assert set(terms) == {"photometric", "zncc", "sgbm"}
    other, accepted = sgbm_opinion(left, right, d)
    tier = terms["sgbm"]
    assert torch.equal(tier, torch.where(accepted, ((d - other).abs() <= 3).float(), torch.full_like(d, 0.5)))
    # each verdict owns a third of [0, 1]; the cues order the pixels within it
    pos = c_plain > 0
    assert torch.allclose(conf[pos], ((2 * tier + c_plain) / 3)[pos])
    assert (conf[~pos] == 0).all()
    assert float(tier[0, 0][masks["textured"]].mean()) > 0.8  # SGBM agrees with itself on texture
    # a wrong map: where SGBM accepted the pixel it now contradicts it, and those pixels fall below a third
    class Off(torch.nn.Module):
        def forward(self, left, right):
            return sgbm(left, right) + 10.0

    with torch.no_grad():
        _, c_off, t_off = WithConfidence(Off(), sgbm_check=True)(left, right, cues=True)
    contra = (t_off["sgbm"] == 0) & (c_off > 0)
    assert contra.float().mean() > 0.3 and float(c_off[contra].max()) < 1 / 3 + 1e-6


def test_sgbm_check_in_the_api_needs_the_confidence():
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    import frsnet

    class Shift(torch.nn.Module):
        def forward(self, left, right):
            return torch.full((left.shape[0], 1, *left.shape[-2:]), 3.0)

    rng = np.random.default_rng(2)
    img = rng.random((48, 96, 3)).astype(np.float32)
    right = np.roll(img, -3, axis=1)
    disp, conf = frsnet.predict(img, right, model=Shift(), return_confidence=True, sgbm_check=True)
    assert disp.shape == conf.shape == (48, 96) and 0 <= conf.min() and conf.max() <= 1
    assert np.median(conf[8:-8, 24:-8]) >= 2 / 3  # SGBM finds the same 3 px on random texture
    with pytest.raises(ValueError, match="needs return_confidence"):
        frsnet.predict(img, right, model=Shift(), sgbm_check=True)
