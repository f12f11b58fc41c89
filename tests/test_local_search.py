"""Local search (frsnet/models/local_search.py) against per-pixel loops, and its place among FRSNet's final steps."""
from __future__ import annotations

import math

import pytest
import torch

import frsnet
from cli_helpers import check_full_size_pass_only, check_load_model_on_and_cli_off, varied_tiny_net
from frsnet.models.local_search import LocalSearch, local_search


def _bilinear_row(row, xs):
    """``row`` (W values) at column ``xs``: linear between neighbours, 0 outside ``[0, W − 1]`` (the warp)."""
    w = len(row)
    if xs < 0 or xs > w - 1:
        return 0.0
    x0 = math.floor(xs)
    t = xs - x0
    return row[x0] * (1 - t) + row[min(x0 + 1, w - 1)] * t


def _loops(disp, left, right, radius, step, window, margin, eps=1e-4):
    """Per pixel, per offset: the window's grey values (edges replicated), the right ones sampled at
    ``x − d − k``, their ZNCC written out; the first best offset, its parabola, the margin rule."""
    _, _, h, w = disp.shape
    a = left[0].mean(0).tolist()
    b = right[0].mean(0).tolist()
    d = disp[0, 0].tolist()
    n = int(round(radius / step))
    r = window // 2
    out = torch.zeros_like(disp)
    for y in range(h):
        for x in range(w):
            scores = []
            for i in range(2 * n + 1):
                k = (i - n) * step
                pa, pb = [], []
                for dy in range(-r, r + 1):
                    for dx in range(-r, r + 1):
                        qy, qx = min(max(y + dy, 0), h - 1), min(max(x + dx, 0), w - 1)
                        pa.append(a[qy][qx])
                        pb.append(_bilinear_row(b[qy], qx - (d[qy][qx] + k)))
                m = len(pa)
                ma, mb = sum(pa) / m, sum(pb) / m
                va = max(sum(v * v for v in pa) / m - ma * ma, 0.0)
                vb = max(sum(v * v for v in pb) / m - mb * mb, 0.0)
                cov = sum(u * v for u, v in zip(pa, pb)) / m - ma * mb
                scores.append(min(max(cov / max(math.sqrt(va * vb), eps), -1.0), 1.0))
            best = max(range(len(scores)), key=lambda j: (scores[j], -j))  # the first of equal maxima
            delta = 0.0
            if 0 < best < 2 * n:
                lo, top, hi = scores[best - 1], scores[best], scores[best + 1]
                denom = lo - 2 * top + hi
                if denom < -1e-6:
                    delta = min(max(0.5 * (lo - hi) / denom, -0.5), 0.5)
            keep = best == n or scores[best] - scores[n] > margin
            out[0, 0, y, x] = d[y][x] + ((best - n) * step + delta * step if keep else 0.0)
    return out


def _pair(seed, h=10, w=14):
    g = torch.Generator().manual_seed(seed)
    left = torch.rand(1, 3, h, w, generator=g, dtype=torch.float64)
    right = torch.rand(1, 3, h, w, generator=g, dtype=torch.float64)
    disp = torch.rand(1, 1, h, w, generator=g, dtype=torch.float64) * 4
    return disp, left, right


@pytest.mark.parametrize("radius,step,window,margin", [(1.0, 0.5, 3, 0.05), (1.5, 0.5, 5, 0.0), (2.0, 1.0, 3, 0.2)])
def test_matches_loops(radius, step, window, margin):
    disp, left, right = _pair(int(radius * 10 + window))
    got = local_search(disp, left, right, radius, step, window, margin)
    want = _loops(disp, left, right, radius, step, window, margin)
    torch.testing.assert_close(got, want, rtol=0, atol=1e-9)
    assert (got != disp).any()


def test_finds_a_shift_within_its_radius_on_texture():
    """A textured pair at a constant 5.3 px; a map off by +2.2 px (and −1.4 px in a block) comes back to
    5.3 px within 0.15 px where the windows see one offset (away from the block's edges, the border
    band and the image edges)."""
    g = torch.Generator().manual_seed(3)
    h, w, true = 40, 80, 5.3
    right = torch.rand(1, 3, h, w, generator=g)
    right = torch.nn.functional.avg_pool2d(right, 3, stride=1, padding=1)  # smooth enough to interpolate
    from frsnet.ops.warp import warp

    left, _ = warp(right, torch.full((1, 1, h, w), true))
    disp = torch.full((1, 1, h, w), true + 2.2)
    disp[..., 10:30, 30:60] = true - 1.4
    got = local_search(disp, left, right)
    for region in (got[..., 14:26, 34:56], got[..., 34:-3, 15:-3], got[..., 3:6, 15:-3]):
        assert (region - true).abs().max() < 0.15
    far = local_search(torch.full((1, 1, h, w), true + 6.0), left, right)  # beyond the radius: stays off
    assert (far[..., 5:-5, 15:-5] - true).abs().min() > 2.5


def test_flat_images_leave_the_map_alone():
    disp = torch.rand(1, 1, 12, 20) * 8
    grey = torch.full((1, 3, 12, 20), 0.5)
    torch.testing.assert_close(local_search(disp, grey, grey), disp)


def test_half_input_keeps_its_dtype_and_shape():
    disp, left, right = _pair(5)
    half = local_search(disp.float().half(), left.float(), right.float())
    assert half.dtype == torch.float16 and half.shape == disp.shape


def test_rejects_bad_input():
    disp, left, right = _pair(6)
    with pytest.raises(ValueError, match="odd window"):
        LocalSearch(window=4)
    with pytest.raises(ValueError, match="step > 0"):
        local_search(disp, left, right, step=0)
    with pytest.raises(ValueError, match="of its size"):
        local_search(disp, left[..., :-1], right[..., :-1])


def test_frsnet_applies_it_after_the_edges_and_before_the_fill_in_eval_only():
    from frsnet.models.guided_median import GuidedMedian, guided_median
    from frsnet.models.occlusion_fill import OcclusionFill, fill_occlusions

    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)
    net = varied_tiny_net(5.0)
    with torch.no_grad():
        plain = net(left, right)
        net.local_search, net.occlusion_fill, net.guided_median = LocalSearch(), OcclusionFill(), GuidedMedian()
        got = net(left, right)
        back = [(x - net.mean) / net.std * net.std + net.mean for x in (left, right)]  # the network's views
        want = guided_median(fill_occlusions(local_search(plain, *back)), back[0])
        torch.testing.assert_close(got, want)
        net.local_search = None
        assert (net(left, right) != got).any()
        net.local_search = LocalSearch()
    check_full_size_pass_only(net, "local_search", left, right)


def test_load_model_turns_it_on_and_the_cli_off(tmp_path, capsys, monkeypatch):
    check_load_model_on_and_cli_off(tmp_path, capsys, monkeypatch, "local_search", LocalSearch, "search", "--no-search")


def test_onnx_graph_holds_it(tmp_path):
    pytest.importorskip("onnxruntime")
    from frsnet.deploy.onnx_export import export_onnx
    from frsnet.deploy.runtimes import OnnxStereo

    net = frsnet.api.load_model("frsnet_aa_fast_tiny", None, edges=False, occlusions=False, median=False)
    assert isinstance(net.local_search, LocalSearch)
    path = tmp_path / "m.onnx"
    export_onnx(net, path, passes=1)
    torch.manual_seed(1)
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        want = net(left, right)
    got = OnnxStereo(path)(left, right)
    assert (got - want).abs().mean() < 0.05  # the backend tolerance; a near-tie may flip a pixel


def test_gradients_are_finite_on_flat_patches():
    """The ZNCC's variance floor sits under the square root: no ∞·0 on flat patches (the tiler's gradient
    probe back-propagates through every final step)."""
    disp = (torch.rand(1, 1, 12, 20) * 8).requires_grad_(True)
    left = torch.rand(1, 3, 12, 20)
    left[..., :, :10] = 0.5  # half of the image flat
    right = left.roll(-2, dims=-1).requires_grad_(True)
    local_search(disp, left, right).sum().backward()
    assert torch.isfinite(disp.grad).all() and torch.isfinite(right.grad).all()
