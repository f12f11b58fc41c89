"""Occlusion fill (frsnet/models/occlusion_fill.py) against explicit per-row loops."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import frsnet
from cli_helpers import check_full_size_pass_only, check_load_model_on_and_cli_off, varied_tiny_net
from frsnet.models.occlusion_fill import (OcclusionFill, dilate_rows, fill_background, fill_left_border,
                                          fill_occlusions, occlusion_mask)


def _random_map(seed, b=2, h=5, w=23, scale=12.0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, 1, h, w, generator=g, dtype=torch.float64) * scale


def _border_loops(d, margin):
    out = d.clone()
    b, _, h, w = d.shape
    for n in range(b):
        for y in range(h):
            x0 = next((x for x in range(w) if x - float(d[n, 0, y, x]) >= margin), None)
            if x0 is None:
                continue
            for x in range(x0):
                out[n, 0, y, x] = d[n, 0, y, x0]
    return out


def _occluded_loops(d, tol):
    b, _, h, w = d.shape
    out = torch.zeros_like(d, dtype=torch.bool)
    for n in range(b):
        for y in range(h):
            for x in range(w):
                here = x - float(d[n, 0, y, x])
                out[n, 0, y, x] = any(xx - float(d[n, 0, y, xx]) < here - tol for xx in range(x + 1, w))
    return out


def _dilate_loops(m, r):
    out = torch.zeros_like(m)
    w = m.shape[-1]
    for x in range(w):
        out[..., x] = m[..., max(0, x - r):x + r + 1].any(-1)
    return out


def _background_loops(d, mask):
    out = d.clone()
    b, _, h, w = d.shape
    for n in range(b):
        for y in range(h):
            for x in range(w):
                if not mask[n, 0, y, x]:
                    continue
                vals = []
                for xx in range(x - 1, -1, -1):
                    if not mask[n, 0, y, xx]:
                        vals.append(float(d[n, 0, y, xx]))
                        break
                for xx in range(x + 1, w):
                    if not mask[n, 0, y, xx]:
                        vals.append(float(d[n, 0, y, xx]))
                        break
                if vals:
                    out[n, 0, y, x] = min(vals)
    return out


@pytest.mark.parametrize("margin", [0.0, 3.0, 10.0])
def test_left_border_matches_loops(margin):
    for seed in range(3):
        d = _random_map(seed)
        d[0, 0, 1] = 40.0  # a row with no pixel inside by the margin: left alone
        torch.testing.assert_close(fill_left_border(d, margin), _border_loops(d, margin))


@pytest.mark.parametrize("tol", [0.0, 0.5, 2.0])
def test_occlusion_mask_matches_loops(tol):
    for seed in range(3):
        d = _random_map(seed + 10)
        assert torch.equal(occlusion_mask(d, tol), _occluded_loops(d, tol))


@pytest.mark.parametrize("radius", [0, 1, 3])
def test_dilate_rows_matches_loops(radius):
    m = torch.rand(2, 1, 4, 17, generator=torch.Generator().manual_seed(radius)) > 0.8
    assert torch.equal(dilate_rows(m, radius), _dilate_loops(m, radius))


def test_background_fill_matches_loops_and_the_sgbm_filler():
    from frsnet.eval.sgbm import fill_invalid_background

    for seed in range(3):
        d = _random_map(seed + 20)
        mask = torch.rand(d.shape, generator=torch.Generator().manual_seed(seed)) > 0.6
        mask[1, 0, 2] = True  # a row with nothing to fill from: unchanged
        got = fill_background(d, mask)
        torch.testing.assert_close(got, _background_loops(d, mask))
        for n in range(d.shape[0]):  # the benchmark's SGBM filler, on rows that have a valid pixel
            ref = fill_invalid_background(d[n, 0].numpy(), mask[n, 0].numpy())
            rows = (~mask[n, 0]).any(-1).numpy()
            np.testing.assert_allclose(got[n, 0].numpy()[rows], ref[rows], rtol=1e-6)


def test_fill_occlusions_is_the_three_steps():
    d = _random_map(30, h=6, w=31, scale=15.0)
    b = _border_loops(d, 10.0)
    want = _background_loops(b, _dilate_loops(_occluded_loops(b, 0.5), 1))
    torch.testing.assert_close(fill_occlusions(d), want)
    torch.testing.assert_close(OcclusionFill(margin=4.0, tol=1.0, dilation=0)(d), fill_occlusions(d, 4.0, 1.0, 0))


def test_recovers_the_background_of_a_scene():
    """A plane at 6 px with a box at 16 px (columns 30-44): in the right view the box covers the
    plane's columns 21-29, and columns 0-5 match left of the image. A map with noise on the plane there
    and guesses at the border gets the background's value back, and nothing else changes."""
    h, w = 8, 60
    gt = torch.full((1, 1, h, w), 6.0)
    gt[..., 30:45] = 16.0
    assert torch.equal(occlusion_mask(gt, 0.5)[0, 0, 0], torch.arange(w).ge(21) & torch.arange(w).lt(30))
    est = gt.clone()
    est[..., 21:30] = 6.0 + torch.rand(h, 9, generator=torch.Generator().manual_seed(0)) - 0.5  # noise
    est[..., :6] = torch.tensor([1.0, 3.0, 9.0, 5.0, 7.0, 8.0])  # guesses where x - d < 0
    out = fill_occlusions(est, margin=0.0, tol=0.5, dilation=0)
    torch.testing.assert_close(out[..., :30], torch.full((1, 1, h, 30), 6.0))
    torch.testing.assert_close(out[..., 30:], est[..., 30:])


def test_gradient_flows_to_the_chosen_values():
    d = (_random_map(40, b=1, h=3, w=19, scale=14.0)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: fill_occlusions(x, 3.0, 0.5, 1), (d,), eps=1e-7, atol=1e-6)
    out = fill_occlusions(d, 3.0, 0.5, 1)
    out.sum().backward()
    # each output pixel is one input pixel: the gradient counts how often each input was chosen
    assert float(d.grad.sum()) == pytest.approx(out.numel())


def test_rejects_bad_settings():
    with pytest.raises(ValueError, match="margin"):
        OcclusionFill(margin=-1)
    with pytest.raises(ValueError, match="dilation"):
        OcclusionFill(dilation=-1)


def test_frsnet_applies_it_in_eval_after_the_edges_and_not_to_the_seed_pass():
    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)
    net = varied_tiny_net(20.0)  # a map reaching past the left border
    with torch.no_grad():
        plain = net(left, right)
        net.occlusion_fill = OcclusionFill()
        got = net(left, right)
        torch.testing.assert_close(got, fill_occlusions(plain))
        assert (got != plain).any()
    check_full_size_pass_only(net, "occlusion_fill", left, right)


def test_load_model_turns_it_on_and_the_cli_off(tmp_path, capsys, monkeypatch):
    check_load_model_on_and_cli_off(tmp_path, capsys, monkeypatch, "occlusion_fill", OcclusionFill, "occlusions", "--no-occlusion-fill")


def test_onnx_export_leaves_it_to_torch(tmp_path):
    """No ONNX form (row scans): the export drops it from the graph and restores it; OnnxStereo runs it
    on the runtime's output."""
    pytest.importorskip("onnxruntime")
    from frsnet.deploy.onnx_export import export_onnx
    from frsnet.deploy.runtimes import OnnxStereo

    net = frsnet.api.load_model("frsnet_aa_fast_tiny", None, edges=False)
    fill = net.occlusion_fill
    path = tmp_path / "m.onnx"
    export_onnx(net, path, passes=1)
    assert net.occlusion_fill is fill
    torch.manual_seed(1)
    left, right = torch.rand(1, 3, 48, 96), torch.rand(1, 3, 48, 96)
    raw = OnnxStereo(path)(left, right)
    torch.testing.assert_close(OnnxStereo(path, occlusion_fill=OcclusionFill())(left, right), fill_occlusions(raw))
