"""Row strips with halos (frsnet.ops.strips) and the lean eval paths built on them: same results as
the whole computation, on fresh random inputs and weights, with strips small enough for many seams."""
from __future__ import annotations

import pytest
import torch
from torch import nn

import frsnet.ops.strips as strips
from frsnet.models.blocks import Conv2x, Hourglass
from frsnet.models.features import FeatureExtractor
from frsnet.models.refinement import RefinementStage
from frsnet.ops.strips import map_row_strips, strip_rows, use_strips
from frsnet.registry import create_model


def _randomise(module: nn.Module, seed: int) -> nn.Module:
    """Random weights everywhere, BatchNorm statistics included, and non-zero deformable offsets."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)
        for m in module.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.copy_(torch.randn(m.running_mean.shape, generator=g) * 0.1)
                m.running_var.copy_(torch.rand(m.running_var.shape, generator=g) + 0.5)
    return module.eval()


@pytest.fixture
def tiny_strips(monkeypatch):
    monkeypatch.setattr(strips, "STRIP_PIXELS", 64)  # a few rows per strip: many seams
    monkeypatch.setattr(strips, "MIN_ROWS_PER_HALO", 0)


def test_default_strips_are_several_halos_tall(monkeypatch):
    monkeypatch.setattr(strips, "STRIP_PIXELS", 64)
    seen = []
    x = torch.randn(1, 1, 120, 10)
    out = map_row_strips(lambda t: seen.append(t.shape[-2]) or t * 2, [(x, 1)], 1, halo=4)
    torch.testing.assert_close(out, x * 2)
    assert len(seen) > 1 and min(seen[:-1]) >= strips.MIN_ROWS_PER_HALO * 4


def test_strip_rows_are_aligned_and_bounded():
    for h, w, align, px in [(96, 100, 3, 1000), (97, 10, 1, 50), (48, 1000, 16, 10), (8, 1, 2, 10 ** 9)]:
        rows = strip_rows(h, w, align, px)
        assert rows % align == 0 and rows >= align
        assert rows <= -(-h // align) * align
        if px // w >= align and px // w < h:
            assert rows <= px // w


def test_strided_chain_equals_whole_and_needs_its_halo():
    torch.manual_seed(0)
    conv = nn.Sequential(nn.Conv2d(3, 5, 3, 1, 1), nn.LeakyReLU(0.2), nn.Conv2d(5, 4, 5, 3, 2))  # ±3 px field
    x = torch.randn(2, 3, 48, 20)
    with torch.no_grad():
        whole = conv(x)
        for rows in (3, 6, 9, 30):
            got = map_row_strips(conv, [(x, 1)], 3, halo=6, rows=rows)
            torch.testing.assert_close(got, whole, atol=1e-5, rtol=1e-5)
        short = map_row_strips(conv, [(x, 1)], 3, halo=0, rows=6)  # no halo: wrong at every seam
    assert (short - whole).abs().max() > 1e-3


def test_two_resolutions_with_a_transposed_convolution():
    torch.manual_seed(1)
    step = _randomise(Conv2x(6, 4, deconv=True), 1)
    low, skip = torch.randn(1, 6, 10, 7), torch.randn(1, 4, 20, 14)
    with torch.no_grad():
        whole = step(low, skip)
        for rows in (2, 4, 8):
            torch.testing.assert_close(map_row_strips(step, [(low, 2), (skip, 1)], 1, halo=4, rows=rows),
                                       whole, atol=1e-5, rtol=1e-5)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="reference height"):
        map_row_strips(lambda a, b: a, [(torch.zeros(1, 1, 8, 4), 1), (torch.zeros(1, 1, 3, 2), 2)], 1, 2)
    with pytest.raises(ValueError, match="alignment"):
        map_row_strips(lambda a: a, [(torch.zeros(1, 1, 9, 4), 1)], 2, 2)
    with pytest.raises(ValueError, match="at least one"):
        map_row_strips(lambda: None, [], 1, 2)


def test_use_strips_only_in_eval_without_autograd():
    m = nn.Conv2d(1, 1, 1)
    with torch.no_grad():
        assert not use_strips(m.train())
        assert use_strips(m.eval())
    assert not use_strips(m.eval())  # autograd on: the caller may want gradients


def test_hourglass_finest_equals_forward(tiny_strips):
    hg = _randomise(Hourglass((4, 6, 8, 10, 12), deformable=True), 2)
    x = torch.randn(1, 4, 64, 48)
    d = torch.randn(1, 1, 64, 48)
    head = nn.Conv2d(4, 1, 3, 1, 1)
    with torch.no_grad():
        whole = hg(x)[0]
        torch.testing.assert_close(hg.forward_finest(x.clone()), whole, atol=1e-4, rtol=1e-4)
        got = hg.forward_finest(x.clone(), tail=lambda f, dd: dd + head(f), extra=[(d, 1)], tail_halo=1)
        torch.testing.assert_close(got, d + head(whole), atol=1e-4, rtol=1e-4)


def test_refinement_stage_strips_equal_whole(tiny_strips):
    stage = _randomise(RefinementStage((4, 6, 8, 10, 12), deformable=True), 3)
    with torch.no_grad():
        stage.final.bias.add_(5.0)  # keep the output away from the ReLU's zeros
    g = torch.Generator().manual_seed(3)
    left, right = torch.randn(1, 3, 64, 80, generator=g), torch.randn(1, 3, 64, 80, generator=g)
    disp_low = torch.rand(1, 1, 32, 40, generator=g) * 6
    with torch.enable_grad():  # autograd on: the whole path
        whole = stage(disp_low, left, right).detach()
    with torch.no_grad():
        got = stage(disp_low, left, right)
    assert (whole > 0).float().mean() > 0.9
    torch.testing.assert_close(got, whole, atol=1e-4, rtol=1e-4)


def test_extractor_strips_equal_whole(tiny_strips):
    ex = _randomise(FeatureExtractor((4, 6, 8, 10, 12), deformable=True), 4)
    img = torch.randn(2, 3, 96, 48)
    with torch.enable_grad():
        whole = {s: f.detach() for s, f in ex(img).items()}
    with torch.no_grad():
        got = ex(img)
    for s in whole:
        torch.testing.assert_close(got[s], whole[s], atol=1e-4, rtol=1e-4)


def test_frsnet_lean_eval_equals_the_graph_path(tiny_strips):
    model = _randomise(create_model("frsnet_aa_tiny"), 5)
    with torch.no_grad():
        model.refinement.stages[-1].final.bias.add_(5.0)
    g = torch.Generator().manual_seed(5)
    left, right = torch.rand(1, 3, 96, 96, generator=g), torch.rand(1, 3, 96, 96, generator=g)
    with torch.enable_grad():
        whole = model(left, right).detach()
    with torch.no_grad():
        got = model(left, right)
    assert (whole > 0).float().mean() > 0.9
    torch.testing.assert_close(got, whole, atol=1e-4, rtol=1e-4)


def test_strips_lower_the_live_memory_of_a_full_resolution_stage(monkeypatch):
    """The lean path holds fewer input-resolution maps: measured by the allocations the profiler sees."""
    from torch.profiler import ProfilerActivity, profile

    monkeypatch.setattr(strips, "STRIP_PIXELS", 8192)  # 32 rows of 256
    monkeypatch.setattr(strips, "MIN_ROWS_PER_HALO", 0)

    stage = _randomise(RefinementStage((8, 8, 8, 8, 8), deformable=False), 6)
    left, right = torch.rand(1, 3, 256, 256), torch.rand(1, 3, 256, 256)
    disp_low = torch.rand(1, 1, 128, 128) * 4

    def live_peak(grad: bool) -> int:
        with torch.set_grad_enabled(grad), profile(activities=[ProfilerActivity.CPU], profile_memory=True) as p:
            stage(disp_low, left, right)
        cur = peak = 0
        for e in sorted(p.events(), key=lambda e: e.time_range.start):
            cur += e.self_cpu_memory_usage
            peak = max(peak, cur)
        return peak

    stage.requires_grad_(False)  # no graph either way: the difference is the strip path alone
    whole, lean = live_peak(True), live_peak(False)
    assert lean < 0.6 * whole, (lean, whole)


def test_low_precision_runs_small_images_whole_and_large_ones_in_strips(monkeypatch):
    from frsnet.ops import strips as S

    calls = []

    def fn(x):
        calls.append(x.shape[-2])
        return x * 2

    x = torch.rand(1, 2, 64, 96)
    monkeypatch.setattr(S, "STRIP_PIXELS", 16 * 96)  # fp32: 16-row strips
    out = S.map_row_strips(fn, [(x, 1)], 1, halo=1)
    assert len(calls) > 1 and torch.equal(out, x * 2)
    calls.clear()
    xb = x.bfloat16()
    assert S.low_precision(fn, [xb])
    out = S.map_row_strips(fn, [(xb, 1)], 1, halo=1)
    assert calls == [64] and torch.equal(out, xb * 2)  # whole: at most LOW_PRECISION_WHOLE_PIXELS
    calls.clear()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert S.low_precision(fn, [x])
        S.map_row_strips(fn, [(x, 1)], 1, halo=1)
    assert calls == [64]
    calls.clear()
    conv = torch.nn.Conv2d(2, 2, 3, padding=1).bfloat16()
    assert S.low_precision(conv, [x]) and not S.low_precision(torch.nn.Conv2d(2, 2, 3), [x])
    monkeypatch.setattr(S, "LOW_PRECISION_WHOLE_PIXELS", 32 * 96)  # larger than this: strips again
    S.map_row_strips(fn, [(xb, 1)], 1, halo=1)
    assert len(calls) > 1
