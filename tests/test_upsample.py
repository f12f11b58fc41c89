"""Guided ×2 disparity up-sampling (frsnet/models/upsample.py) against explicit loops, and in FRSNet."""
from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

import frsnet
from frsnet.models.refinement import upsample_disparity
from frsnet.models.upsample import OFFSETS, PRIOR_FLOOR, GuidedUpsample, bilinear_prior
from frsnet.weights_io import save_weights


def _bilinear_1d(i: int, n: int) -> dict[int, float]:
    """PyTorch's align_corners=False weights of fine index ``i`` (of ``2n``) over coarse indices."""
    x = max((i + 0.5) / 2 - 0.5, 0.0)
    x0 = int(math.floor(x))
    x1 = min(x0 + 1, n - 1)
    f = x - x0
    out: dict[int, float] = {}
    out[x0] = out.get(x0, 0.0) + 1 - f
    out[x1] = out.get(x1, 0.0) + f
    return out


def _reference(up: GuidedUpsample, disp: torch.Tensor, guide: torch.Tensor) -> torch.Tensor:
    """Per-pixel loops for everything but the two convolutions."""
    b, c, hh, ww = guide.shape
    h, w = hh // 2, ww // 2
    cl = lambda v, n: min(max(v, 0), n - 1)  # noqa: E731  replicate at the edges
    pooled = torch.zeros(b, c, h, w, dtype=guide.dtype)
    for i in range(h):
        for j in range(w):
            pooled[:, :, i, j] = guide[:, :, 2 * i: 2 * i + 2, 2 * j: 2 * j + 2].mean(dim=(-1, -2))
    cand = torch.zeros(b, 9, hh, ww, dtype=disp.dtype)
    prior = torch.zeros(1, 9, hh, ww, dtype=disp.dtype)
    sims = torch.zeros(b, 9, hh, ww, dtype=guide.dtype)
    for y in range(hh):
        for x in range(ww):
            for k, (dy, dx) in enumerate(OFFSETS):
                cy, cx = cl(y // 2 + dy, h), cl(x // 2 + dx, w)
                cand[:, k, y, x] = 2 * disp[:, 0, cy, cx]
                # the weight bilinear interpolation gives this neighbour, away from the image edges
                wy = {0: {-1: 0.25, 0: 0.75, 1: 0.0}, 1: {-1: 0.0, 0: 0.75, 1: 0.25}}[y % 2][dy]
                wx = {0: {-1: 0.25, 0: 0.75, 1: 0.0}, 1: {-1: 0.0, 0: 0.75, 1: 0.25}}[x % 2][dx]
                prior[0, k, y, x] = math.log(max(wy * wx, PRIOR_FLOOR))
                sims[:, k, y, x] = F.cosine_similarity(guide[:, :, y, x], pooled[:, :, cy, cx], dim=1, eps=1e-12)
    bil = (prior.exp() * cand).sum(1, keepdim=True) / prior.exp().sum(1, keepdim=True)
    rel = ((cand - bil) / up.disp_scale).clamp(-8, 8)
    x_in = torch.cat([guide, rel, sims], dim=1)
    delta = up.conv2(F.relu(up.conv1(x_in)))
    wts = torch.softmax(prior + delta, dim=1)
    return (wts * cand).sum(1, keepdim=True)


def _randomise(up: GuidedUpsample, seed: int) -> GuidedUpsample:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in up.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)
    return up


def test_prior_is_bilinear_interpolation():
    """exp(prior) restricted to weights above the floor equals PyTorch's bilinear weights (interior)."""
    prior = bilinear_prior().exp()
    for py in (0, 1):
        for px in (0, 1):
            wy, wx = _bilinear_1d(2 * 3 + py, 8), _bilinear_1d(2 * 3 + px, 8)
            for k, (dy, dx) in enumerate(OFFSETS):
                want = wy.get(3 + dy, 0.0) * wx.get(3 + dx, 0.0)
                assert prior[k, py, px].item() == pytest.approx(max(want, PRIOR_FLOOR), rel=1e-6)


def test_new_module_is_bilinear():
    """Zero-initialised last layer: bilinear up-sampling, borders included, to the prior's floor."""
    torch.manual_seed(1)
    disp = torch.rand(2, 1, 7, 10) * 40
    guide = torch.randn(2, 12, 14, 20)
    up = GuidedUpsample(12)
    out = up(disp, guide)
    ref = upsample_disparity(disp, (14, 20))
    spread = 2 * (disp.max() - disp.min())
    assert out.shape == (2, 1, 14, 20)
    assert (out - ref).abs().max() <= 6 * PRIOR_FLOOR * spread


def test_matches_loop_reference():
    torch.manual_seed(2)
    disp = torch.rand(2, 1, 4, 6) * 10
    guide = torch.randn(2, 5, 8, 12)
    up = _randomise(GuidedUpsample(5, hidden=6), 3)
    torch.testing.assert_close(up(disp, guide), _reference(up, disp, guide), atol=1e-5, rtol=1e-5)


def test_can_keep_an_edge_sharp():
    """Weights can pick one side of a step: a large logit on the parent reproduces nearest up-sampling."""
    disp = torch.zeros(1, 1, 4, 6)
    disp[..., 3:] = 20.0
    up = GuidedUpsample(3)
    with torch.no_grad():
        up.conv2.bias[4] = 50.0  # OFFSETS[4] == (0, 0): the parent cell
    out = up(disp, torch.randn(1, 3, 8, 12))
    torch.testing.assert_close(out, 2 * disp.repeat_interleave(2, -2).repeat_interleave(2, -1), atol=1e-4, rtol=0)
    blended = upsample_disparity(disp, (8, 12))
    assert ((blended > 1) & (blended < 39)).any()  # bilinear puts values between the surfaces


def test_gradcheck():
    torch.manual_seed(4)
    up = _randomise(GuidedUpsample(3, hidden=4), 5).double()
    disp = (torch.rand(1, 1, 3, 4, dtype=torch.double) * 4).requires_grad_()
    guide = torch.randn(1, 3, 6, 8, dtype=torch.double, requires_grad=True)
    assert torch.autograd.gradcheck(up, (disp, guide), eps=1e-6, atol=1e-5)


def test_wrong_guide_size():
    with pytest.raises(ValueError, match="twice"):
        GuidedUpsample(4)(torch.zeros(1, 1, 4, 4), torch.zeros(1, 4, 6, 8))


def test_preset_option_and_warm_start(tmp_path):
    """A bilinear file warm-starts a guided model (same output at first); inference still loads strictly."""
    torch.manual_seed(6)
    plain = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    path = tmp_path / "plain.safetensors"
    save_weights(plain, path)
    with pytest.raises(ValueError, match="missing keys"):
        frsnet.create_model("frsnet_aa_fast_tiny", weights=str(path), upsample="guided")
    guided = frsnet.create_model("frsnet_aa_fast_tiny", weights=str(path), warm_start=True, upsample="guided")
    assert sorted(guided.upsamplers) == ["12", "3", "6"]
    left, right = torch.rand(1, 3, 96, 192), torch.rand(1, 3, 96, 192)
    with torch.no_grad():
        a, b = plain(left, right), guided.eval()(left, right)
    assert (a - b).abs().max() < 0.05
    # it learns: the new layers get gradients through the training outputs
    guided.train()
    preds = guided(left, right)
    ups = [p for p in preds if p.kind == "up"]
    assert [(p.tag, p.factor, tuple(p.disp.shape[-2:])) for p in ups] == \
        [("up@12", 12, (8, 16)), ("up@6", 6, (16, 32)), ("up@3", 3, (32, 64))]
    from frsnet.train.loss import UPSAMPLE_WEIGHT, prediction_weights

    assert all(prediction_weights(preds)[p.tag] == UPSAMPLE_WEIGHT for p in ups)
    # a seed on the 1/12 grid is not up-sampled there: no up@12
    seeded = guided(left, right, init_disp=torch.full((1, 1, 96, 192), 4.0), init_scale=12)
    assert [p.tag for p in seeded if p.kind == "up"] == ["up@6", "up@3"]
    sum(p.disp.mean() for p in preds).backward()
    assert guided.upsamplers["3"].conv2.weight.grad.abs().sum() > 0
    # and a file saved from it rebuilds the guided model from its metadata
    path2 = tmp_path / "guided.safetensors"
    save_weights(guided, path2)
    again = frsnet.create_model(weights=str(path2))
    assert again.upsamplers is not None and again.config.get("upsample") == "guided"
    with pytest.raises(ValueError, match="upsample must be one of"):
        frsnet.create_model("frsnet_aa_fast_tiny", upsample="nearest")


def test_onnx_export_equals_torch(tmp_path):
    """The guided up-sampler is standard ONNX ops: onnxruntime equals torch (two passes, one size)."""
    from frsnet.api import with_passes
    from frsnet.deploy.onnx_export import export_onnx, size_multiple
    from frsnet.deploy.runtimes import OnnxStereo

    torch.manual_seed(7)
    m = frsnet.create_model("frsnet_aa_fast_tiny", upsample="guided").eval()
    with torch.no_grad():
        m.refinement.stages[-1].final.bias.add_(5.0)  # a non-zero output that depends on every layer
        for up in m.upsamplers.values():
            _randomise(up, 8)
    path = tmp_path / "guided.onnx"
    export_onnx(m, path, passes=2)
    mult = size_multiple(m, 2)
    g = torch.Generator().manual_seed(9)
    left, right = torch.rand(1, 3, mult, 2 * mult, generator=g), torch.rand(1, 3, mult, 2 * mult, generator=g)
    got = OnnxStereo(path, "onnxruntime")(left, right)
    with torch.no_grad():
        want = with_passes(m, 2)(left, right)
    assert float(want.abs().mean()) > 1.0
    torch.testing.assert_close(got, want, atol=1e-3, rtol=1e-4)
