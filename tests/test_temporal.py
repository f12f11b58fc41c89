"""Video: the frames' image motion, moving a map by it, and the temporal filter, against loops."""
import numpy as np
import pytest
import torch

from frsnet.data.synthetic.dataset import generate
from frsnet.data.synthetic.sequence import pan_sequence
from frsnet.models.temporal import TemporalFilter, estimate_shift, shift_map


def _t(img):
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]


@pytest.mark.parametrize("step", [(1, 8), (-3, 5), (0, -12), (4, 0)])
def test_estimate_shift_recovers_a_pan(step):
    big = generate(np.random.default_rng(3), 200, 330, "layers", 30.0)
    a, b = pan_sequence(big, 2, (150, 260), step, start=(20, 30))
    dy, dx = estimate_shift(_t(a.left), _t(b.left))
    assert dy == pytest.approx(step[0], abs=0.05) and dx == pytest.approx(step[1], abs=0.05)
    assert estimate_shift(_t(a.left), _t(a.left)) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_estimate_shift_is_sub_pixel_and_works_on_shrunk_frames():
    big = generate(np.random.default_rng(4), 300, 620, "layers", 30.0)
    img = _t(big.left)
    moved, _ = shift_map(img, (0.4, -2.3))
    dy, dx = estimate_shift(img, moved)
    assert dy == pytest.approx(0.4, abs=0.05) and dx == pytest.approx(-2.3, abs=0.05)
    # on frames shrunk 3x (the longer side above the limit)
    dy, dx = estimate_shift(img, moved, max_side=256)
    assert dy == pytest.approx(0.4, abs=0.15) and dx == pytest.approx(-2.3, abs=0.15)


def test_shift_map_against_loops():
    rng = np.random.default_rng(0)
    x = rng.random((1, 2, 7, 9))
    for dy, dx in [(1, -2), (0.25, 1.5), (-1.75, -0.5)]:
        out, seen = shift_map(torch.from_numpy(x), (dy, dx))
        ref = np.zeros_like(x)
        ref_seen = np.zeros((7, 9), bool)
        for v in range(7):
            for u in range(9):
                y, xx = v + dy, u + dx
                ref_seen[v, u] = 0 <= y <= 6 and 0 <= xx <= 8
                y, xx = min(max(y, 0), 6), min(max(xx, 0), 8)  # edges replicated
                y0, x0 = int(np.floor(y)), int(np.floor(xx))
                y1, x1 = min(y0 + 1, 6), min(x0 + 1, 8)
                fy, fx = y - y0, xx - x0
                ref[0, :, v, u] = ((1 - fy) * (1 - fx) * x[0, :, y0, x0] + (1 - fy) * fx * x[0, :, y0, x1]
                                   + fy * (1 - fx) * x[0, :, y1, x0] + fy * fx * x[0, :, y1, x1])
        np.testing.assert_allclose(out.numpy(), ref, atol=1e-6)
        np.testing.assert_array_equal(seen[0, 0].numpy(), ref_seen)


def _box_loop(x, r):
    h, w = x.shape
    out = np.zeros_like(x)
    for v in range(h):
        for u in range(w):
            vals = [x[min(max(v + i, 0), h - 1), min(max(u + j, 0), w - 1)]
                    for i in range(-r, r + 1) for j in range(-r, r + 1)]
            out[v, u] = np.mean(vals)
    return out


@pytest.mark.parametrize("margin", [None, 0.05])
def test_filter_against_loops(margin):
    rng = np.random.default_rng(1)
    h, w = 12, 16
    left = torch.from_numpy(rng.random((1, 3, h, w)))
    right = torch.from_numpy(rng.random((1, 3, h, w)))
    prev_left = left + torch.from_numpy(rng.normal(0, 0.05, (1, 3, h, w)))  # some pixels agree, some not
    disp = torch.from_numpy(rng.uniform(0, 5, (1, 1, h, w)))
    prev = disp + torch.from_numpy(rng.choice([-3.0, -0.5, 0.2, 2.0], (1, 1, h, w)))
    seen = torch.from_numpy(rng.random((1, 1, h, w)) < 0.8)
    flt = TemporalFilter(alpha=0.3, delta=1.0, tau=0.04, window=3, margin=margin)
    out, changed = flt(disp, left, right, prev, prev_left, seen)
    g, gp = left.mean(1)[0].numpy(), prev_left.mean(1)[0].numpy()
    box = _box_loop(np.abs(g - gp), 1)
    zd, zp = flt.score(disp, left, right)[0, 0].numpy(), flt.score(prev, left, right)[0, 0].numpy()
    d, p = disp[0, 0].numpy(), prev[0, 0].numpy()
    ref, ref_changed = d.copy(), np.zeros((h, w), bool)
    for v in range(h):
        for u in range(w):
            same = bool(seen[0, 0, v, u]) and box[v, u] <= 0.04
            if not same:
                continue
            if abs(d[v, u] - p[v, u]) <= 1.0:
                ref[v, u] = 0.3 * d[v, u] + 0.7 * p[v, u]
                ref_changed[v, u] = True
            elif margin is not None and zd[v, u] - zp[v, u] <= margin:
                ref[v, u] = p[v, u]
                ref_changed[v, u] = True
    np.testing.assert_allclose(out[0, 0].numpy(), ref, atol=1e-6)
    np.testing.assert_array_equal(changed[0, 0].numpy(), ref_changed)
    assert ref_changed.any() and not ref_changed.all()


def test_filter_keeps_a_stable_answer_and_follows_a_better_one():
    big = generate(np.random.default_rng(5), 96, 160, "layers", 12.0)
    left, right, gt = _t(big.left), _t(big.right), torch.from_numpy(big.disp)[None, None]
    seen = torch.ones_like(gt, dtype=torch.bool)
    flt = TemporalFilter()
    # the previous answer is right; the new one jumps by 6 px and matches worse: the previous stays
    out, _ = flt(gt + 6.0, left, right, gt, left, seen)
    textured = (flt.score(gt, left, right) > 0.5) & torch.from_numpy(big.noc)[None, None]
    assert textured.float().mean() > 0.3
    assert ((out - gt)[textured].abs() < 1e-6).float().mean() > 0.9
    # the previous answer is wrong by 6 px; the new one is right and matches better: the new one wins
    out, _ = flt(gt, left, right, gt + 6.0, left, seen)
    assert ((out - gt)[textured].abs() < 1e-6).float().mean() > 0.9
    # where the images do not agree (another surface moved in), nothing is taken from the previous frame
    other = _t(generate(np.random.default_rng(6), 96, 160, "layers", 12.0).left)
    _, changed = flt(gt + 0.5, left, right, gt, other, seen)
    _, changed_same = flt(gt + 0.5, left, right, gt, left, seen)
    assert changed_same.all() and changed.float().mean() < 0.2
    # small noise is averaged: the frame-to-frame difference shrinks
    rng = torch.Generator().manual_seed(0)
    prev_out, diffs_raw, diffs_out = None, [], []
    prev_raw = None
    for _ in range(6):
        raw = gt + 0.3 * torch.randn(gt.shape, generator=rng, dtype=gt.dtype)
        cur = raw if prev_out is None else flt(raw, left, right, prev_out, left, seen)[0]
        if prev_out is not None:
            diffs_raw.append(float((raw - prev_raw).abs().mean()))
            diffs_out.append(float((cur - prev_out).abs().mean()))
        prev_out, prev_raw = cur, raw
    assert np.mean(diffs_out) < 0.6 * np.mean(diffs_raw)


def test_filter_settings_are_checked():
    for kwargs in ({"alpha": 0}, {"alpha": 1.5}, {"delta": 0}, {"tau": -1}, {"window": 4}, {"margin": -0.1},
                   {"window_zncc": 2}):
        with pytest.raises(ValueError):
            TemporalFilter(**kwargs)
