"""Tiled (bounded-memory) inference: the plan's arithmetic, exactness against the whole image, the
receptive field it relies on, and the budget that switches it on."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from frsnet import memory
from frsnet.models.passes import Seeded
from frsnet.models.tiling import (DEFAULT_HALO, Budgeted, Tiled, TiledPredictionNotice, gradient_extent, plan_tiles,
                                  tile_size_for)
from frsnet.ops.warp import warp
from predict_helpers import PassRecorder


class SmallFieldStereo(nn.Module):
    """An FRSNet-shaped network whose receptive field is known: ±RF rows/columns around a pixel, plus
    the right image at ``x - d`` (``d`` the seed, 0 unseeded) — what the tiler must cover.

    ``(B,3,H,W) x2 [, init_disp (B,1,H,W) px, init_scale] -> (B,1,H,W)`` px, padded at the
    bottom/right to multiples of 8 like FRSNet, a stride-2 stage so the pixel grid matters.
    """

    pad_multiple = 8
    scales = (4,)
    max_disparity = 12.0
    # rows/columns an output pixel reads, by hand: 3x3 (±1), 3x3 stride 2 and 3x3 at 1/2, bilinear 2x
    # up-sampling, 3x3 (±1): ±6 around an even pixel, 7 before and 5 after an odd one
    RF = 7

    def __init__(self) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.c1 = nn.Conv2d(6, 8, 3, 1, 1)
        self.c2 = nn.Conv2d(8, 8, 3, 2, 1)
        self.c3 = nn.Conv2d(8, 8, 3, 1, 1)
        self.c4 = nn.Conv2d(8, 1, 3, 1, 1)
        for p in self.parameters():
            p.data = torch.randn(p.shape, generator=g) * 0.3

    def reach(self, init_scale=None):
        return (-3.0, 3.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        h, w = left.shape[-2:]
        ph, pw = (-h) % 8, (-w) % 8
        lp, rp = (F.pad(x.float(), (0, pw, 0, ph), mode="replicate") for x in (left, right))
        d0 = lp.new_zeros(lp.shape[0], 1, *lp.shape[-2:]) if init_disp is None else \
            F.pad(init_disp.float(), (0, pw, 0, ph), mode="replicate")
        rw, _ = warp(rp, d0)
        x = torch.tanh(self.c1(torch.cat([lp, rw], 1)))
        x = torch.tanh(self.c3(torch.tanh(self.c2(x))))
        x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
        d = d0 + 3 * torch.tanh(self.c4(x))
        return d[..., :h, :w]


def _pair(h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)


# ------------------------------------------------------------------------------------ the plan
@pytest.mark.parametrize("h,w,tile,halo,align", [(50, 70, (16, 24), 5, 8), (96, 96, (96, 96), 0, 48),
                                                  (7, 300, (8, 64), 3, 8), (200, 33, (48, 48), 30, 16)])
def test_tile_cores_partition_the_image_and_windows_are_aligned(h, w, tile, halo, align):
    tiles = plan_tiles(h, w, tile, halo, align, left_reach=lambda core: core[2] % 17)
    cover = np.zeros((h, w), int)
    for t in tiles:
        y0, y1, x0, x1 = t.core
        cover[y0:y1, x0:x1] += 1
        wy0, wy1, wx0, wx1 = t.window
        assert wy0 <= y0 and wy1 >= y1 and wx0 <= x0 and wx1 >= x1  # the window holds its core
        assert wy0 % align == 0 and wx0 % align == 0  # grid-aligned corners ...
        assert wy1 == h or wy1 % align == 0
        assert wx1 == w or wx1 % align == 0  # ... or the image's own edge
        assert wy0 == 0 or wy0 <= y0 - halo  # the halo, and on the left also the disparity reach
        assert wy1 == h or wy1 >= y1 + halo
        assert wx0 == 0 or wx0 <= x0 - halo - x0 % 17
        assert wx1 == w or wx1 >= x1 + halo
    assert (cover == 1).all()  # disjoint and complete


def test_tile_size_fits_the_window_budget_and_refuses_a_hopeless_one():
    for pixels, (h, w) in [(2e6, (4000, 6000)), (5e5, (300, 9000)), (3e6, (500, 500))]:
        th, tw = tile_size_for(pixels, h, w, halo=64, align=32, extra=100)
        assert th % 32 == 0 and tw % 32 == 0 and th >= 32 and tw >= 32
        assert (th + 2 * 96) * (tw + 2 * 96 + 100) <= pixels or (th, tw) == (32 * -(-h // 32), 32 * -(-w // 32))
    assert tile_size_for(2e6, 300, 9000, 64, 32, 100)[0] == 320  # a short image: full-height strips
    with pytest.raises(ValueError, match="not even"):
        tile_size_for(1e4, 1000, 1000, halo=64, align=32, extra=100)
    with pytest.raises(ValueError, match="multiples"):
        plan_tiles(10, 10, (12, 8), 0, 8)


# ------------------------------------------------------------------------------------ exactness
@pytest.mark.parametrize("seeded", [False, True])
def test_tiles_equal_the_whole_image_when_the_halo_covers_the_field(seeded):
    net = SmallFieldStereo().eval()
    left, right = _pair(61, 95)  # not multiples of the pad: the bottom/right windows are padded
    seed = (torch.rand(1, 1, 61, 95, generator=torch.Generator().manual_seed(3)) * 9)
    inner = Seeded(net, lambda l, r: seed, init_scale=4) if seeded else net
    with torch.no_grad():
        whole = inner(left, right)
        tiled = Tiled(inner, tile=(8, 16), halo=net.RF)
        out = tiled(left, right)
        assert len(tiled.last_tiles) == 8 * 6  # many seams
        torch.testing.assert_close(out, whole, rtol=0, atol=1e-4)  # float32 summation order
        short = Tiled(inner, tile=(8, 16), halo=0)(left, right)  # the test can fail: no halo shows
    assert (short - whole).abs().max() > 1e-2


def test_tiled_frsnet_matches_the_whole_image_on_a_real_pair():
    from skimage import data

    from frsnet.api import load_model, with_passes

    l, r, _ = data.stereo_motorcycle()
    left, right = (torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255 for x in (l, r))
    inner = with_passes(load_model("frsnet_aa_fast"), 2)
    with torch.no_grad():
        whole = inner(left, right)
        tiled = Tiled(inner, tile=(288, 384), halo=DEFAULT_HALO)
        out = tiled(left, right)
    assert len(tiled.last_tiles) == 4
    diff = (out - whole).abs()
    assert float(diff.mean()) < 0.01, float(diff.mean())  # measured 0.0006 px (docs/scaling.md)


# ------------------------------------------------------------------------------------ the field
def test_gradient_extent_measures_the_known_field():
    net = SmallFieldStereo().eval()
    ext = gradient_extent(net, (40, 48), generator=torch.Generator().manual_seed(1))
    assert ext["rows"] == (6, 6) and ext["cols"] == (6, 6)  # the centre (20, 24) is even
    assert ext["rows@0.99"] <= 6
    odd = gradient_extent(net, (41, 49), generator=torch.Generator().manual_seed(1))  # centre (20, 24) again
    assert odd["rows"] == (6, 6)
    seeded = gradient_extent(net, (40, 48), seed=10.0, init_scale=4, generator=torch.Generator().manual_seed(1))
    # the right image is read 10 px further left (bilinear sampling at x - 10 may touch x - 11 by rounding)
    assert seeded["cols"][0] in (6 + 10, 6 + 11) and seeded["cols"][1] == 6


def test_default_halo_covers_the_bundled_models_effective_field():
    from frsnet.api import load_model

    ext = gradient_extent(load_model("frsnet_aa_fast"), (480, 480), seed=20.0, init_scale=12,
                          generator=torch.Generator().manual_seed(0), masses=(0.999,))
    assert ext["rows@0.999"] <= DEFAULT_HALO  # measured 228 at 960 x 960 with the round-5 file (docs/scaling.md)


# ------------------------------------------------------------------------------------ the budget
def test_budgeted_runs_whole_when_it_fits_and_tiles_when_not(monkeypatch):
    net = SmallFieldStereo().eval()
    left, right = _pair(64, 96)
    with torch.no_grad():
        whole = net(left, right)
        b = Budgeted(net, budget=memory.model_bytes(64 * 96), halo=8)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert torch.equal(b(left, right), whole)
        assert b.last_tiles == []
        monkeypatch.setattr(memory, "MIN_TILE_PIXELS", 64)
        b.budget = memory.model_bytes(40 * 60)
        with pytest.warns(TiledPredictionNotice, match=r"96x64 prediction .* tiles"):
            out = b(left, right)
    assert len(b.last_tiles) > 1
    assert all(t.window_pixels <= 40 * 60 for t in b.last_tiles)
    torch.testing.assert_close(out, whole, rtol=0, atol=1e-4)  # float32 summation order


def test_budget_too_small_for_a_tile_is_one_line():
    net = SmallFieldStereo().eval()
    left, right = _pair(64, 96)
    with pytest.raises(memory.InsufficientMemoryError, match="smallest tile") as exc:
        Budgeted(net, budget=memory.FIXED_BYTES + 10)(left, right)
    assert "\n" not in str(exc.value)


def test_parse_size():
    assert memory.parse_size("8G") == 8 * 2**30
    assert memory.parse_size("512M") == 512 * 2**20
    assert memory.parse_size("1.5GiB") == int(1.5 * 2**30)
    assert memory.parse_size("2e9") == 2 * 10**9
    assert memory.parse_size(1024) == 1024
    for bad in ("eight", "-1G", "0", "8X"):
        with pytest.raises(ValueError):
            memory.parse_size(bad)


@pytest.mark.parametrize("grow_above, factor, k", [(None, 3.0, 2), (100, 3.0, 4), (100, 5.0, 3)])
def test_a_reduced_first_pass_of_three_or_more_runs_its_own_passes(grow_above, factor, k):
    """Tiled with a first pass reduced by more than 2 (the half-size one would not fit): the reduced pair
    runs ceil(n - log2 factor) passes (at least two), as if the pyramid had started there."""
    from frsnet.models.passes import MultiPass, ThreePass, TwoPass

    model = PassRecorder().eval()
    inner = ThreePass(model, grow_above=grow_above)
    left, right = torch.rand(1, 3, 400, 600), torch.rand(1, 3, 400, 600)
    n = inner.passes_for(400, 600)
    assert k == max(2, int(np.ceil(n - np.log2(factor) - 1e-9)))
    seed = Tiled(inner, window_pixels=1e5, seed_factor=factor).seed(left, right)
    got_calls = list(model.calls)
    model.calls.clear()
    hs, ws = round(400 / factor), round(600 / factor)
    small = [F.interpolate(x, size=(hs, ws), mode="bilinear", align_corners=False, antialias=True).clamp(0, 1)
             for x in (left, right)]
    ref_net = MultiPass(model, k, None) if k >= 3 else TwoPass(model, 2.0)
    ref = F.interpolate(ref_net(*small), size=(400, 600), mode="bilinear", align_corners=False) * (600 / ws)
    assert got_calls == model.calls and got_calls[-1] == ((hs, ws), True)
    torch.testing.assert_close(seed, ref)
