"""Convolution + LeakyReLU as one oneDNN call (frsnet/models/fuse.py: fuse_activations)."""
from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

import frsnet
from frsnet.api import as_precision
from frsnet.models.fuse import (ConvLeakyReLU, ConvTransposeLeakyReLU, _fused_available, fuse_activations,
                                fuse_batchnorm)
from frsnet.models.lowp import to_native

needs_onednn = pytest.mark.skipif(not _fused_available(), reason="this torch build has no oneDNN pointwise ops")


def _conv_loops(x, w, b, stride, padding, dilation, groups):
    """Direct 2-D cross-correlation with explicit loops over output pixels and taps (float64)."""
    x, w = x.double(), w.double()
    bsz, cin, h, wd = x.shape
    cout, cpg, kh, kw = w.shape
    ho = (h + 2 * padding[0] - dilation[0] * (kh - 1) - 1) // stride[0] + 1
    wo = (wd + 2 * padding[1] - dilation[1] * (kw - 1) - 1) // stride[1] + 1
    out = torch.zeros(bsz, cout, ho, wo, dtype=torch.float64)
    opg = cout // groups
    for o in range(cout):
        g = o // opg
        for i in range(ho):
            for j in range(wo):
                acc = torch.zeros(bsz, dtype=torch.float64)
                for c in range(cpg):
                    for u in range(kh):
                        for v in range(kw):
                            y = i * stride[0] - padding[0] + u * dilation[0]
                            z = j * stride[1] - padding[1] + v * dilation[1]
                            if 0 <= y < h and 0 <= z < wd:
                                acc += x[:, g * cpg + c, y, z] * w[o, c, u, v]
                out[:, o, i, j] = acc + (0.0 if b is None else float(b[o]))
    return out


def _conv_transpose_loops(x, w, b, stride, padding):
    """Transposed convolution as explicit scatter loops: each input pixel adds its kernel-weighted
    copy at ``stride * position - padding`` (float64; no groups, no dilation, no output padding)."""
    x, w = x.double(), w.double()
    bsz, cin, h, wd = x.shape
    _, cout, kh, kw = w.shape
    ho = (h - 1) * stride[0] - 2 * padding[0] + kh
    wo = (wd - 1) * stride[1] - 2 * padding[1] + kw
    out = torch.zeros(bsz, cout, ho, wo, dtype=torch.float64)
    for c in range(cin):
        for i in range(h):
            for j in range(wd):
                for u in range(kh):
                    for v in range(kw):
                        y, z = i * stride[0] - padding[0] + u, j * stride[1] - padding[1] + v
                        if 0 <= y < ho and 0 <= z < wo:
                            out[:, :, y, z] += x[:, c, i, j, None] * w[c, :, u, v]
    if b is not None:
        out += b.double().view(1, -1, 1, 1)
    return out


def _leaky(x, slope):
    return torch.where(x >= 0, x, x * slope)


def _fuse_one(module: nn.Module, slope: float = 0.2) -> nn.Module:
    seq = nn.Sequential(module, nn.Identity(), nn.LeakyReLU(slope, inplace=True)).eval()
    assert fuse_activations(seq) == 1
    assert type(seq[2]) is nn.Identity
    return seq


@needs_onednn
@pytest.mark.parametrize("channels_last", [False, True])
@pytest.mark.parametrize("cfg", [dict(k=3, stride=1, padding=1, dilation=1, groups=1, bias=False),
                                 dict(k=5, stride=3, padding=2, dilation=1, groups=1, bias=True),
                                 dict(k=3, stride=1, padding=2, dilation=2, groups=2, bias=False)])
def test_fused_conv_matches_loops(cfg, channels_last):
    torch.manual_seed(0)
    conv = nn.Conv2d(4, 6, cfg["k"], cfg["stride"], cfg["padding"], cfg["dilation"], groups=cfg["groups"],
                     bias=cfg["bias"])
    x = torch.randn(2, 4, 9, 11)
    ref = _leaky(_conv_loops(x, conv.weight, conv.bias, conv.stride, conv.padding, conv.dilation, conv.groups), 0.2)
    seq = _fuse_one(conv)
    assert type(seq[0]) is ConvLeakyReLU
    if channels_last:
        seq = seq.to(memory_format=torch.channels_last)
        x = x.to(memory_format=torch.channels_last)
    with torch.no_grad():
        out = seq(x)
    assert out.is_contiguous(memory_format=torch.channels_last) == channels_last
    torch.testing.assert_close(out.double(), ref, atol=1e-4, rtol=1e-4)
    # bf16 weights and activations (as after to_native): the activation before the rounding, so within bf16's step
    seq16 = copy.deepcopy(seq).to(torch.bfloat16)
    with torch.no_grad():
        out16 = seq16(x.to(torch.bfloat16))
    assert out16.dtype == torch.bfloat16
    ref16 = _leaky(_conv_loops(x.to(torch.bfloat16), seq16[0].weight, seq16[0].bias, conv.stride, conv.padding,
                               conv.dilation, conv.groups), 0.2)
    torch.testing.assert_close(out16.double(), ref16, atol=2e-2, rtol=1e-2)


@needs_onednn
@pytest.mark.parametrize("channels_last", [False, True])
def test_fused_conv_transpose_matches_loops(channels_last):
    torch.manual_seed(1)
    conv = nn.ConvTranspose2d(5, 3, 4, 2, 1, bias=True)
    x = torch.randn(2, 5, 6, 7)
    ref = _leaky(_conv_transpose_loops(x, conv.weight, conv.bias, conv.stride, conv.padding), 0.1)
    seq = _fuse_one(conv, 0.1)
    assert type(seq[0]) is ConvTransposeLeakyReLU
    if channels_last:
        seq = seq.to(memory_format=torch.channels_last)
        x = x.to(memory_format=torch.channels_last)
    with torch.no_grad():
        out = seq(x)
    assert out.shape == ref.shape
    torch.testing.assert_close(out.double(), ref, atol=1e-4, rtol=1e-4)


def test_plain_path_under_autograd_autocast_and_tracing():
    """Where the oneDNN op cannot serve (autograd, autocast's mixed dtypes, tracing) the layer runs conv
    then LeakyReLU, with gradients."""
    torch.manual_seed(2)
    conv = nn.Conv2d(3, 4, 3, 1, 1)
    plain = nn.Sequential(copy.deepcopy(conv), nn.LeakyReLU(0.2)).eval()
    seq = _fuse_one(conv)
    x = torch.randn(1, 3, 8, 8, requires_grad=True)
    out = seq(x)
    out.square().sum().backward()
    ref_x = x.detach().clone().requires_grad_(True)
    ref = plain(ref_x)
    ref.square().sum().backward()
    torch.testing.assert_close(out, ref)
    torch.testing.assert_close(x.grad, ref_x.grad)
    torch.testing.assert_close(seq[0].weight.grad, plain[0].weight.grad)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):  # fp32 weights, bf16 input
        a, b = seq(x.detach().to(torch.bfloat16)), plain(x.detach().to(torch.bfloat16))
    torch.testing.assert_close(a.float(), b.float())
    traced = torch.jit.trace(seq, x.detach())
    assert "mkldnn" not in str(traced.graph)


def test_fusion_keeps_keys_and_skips_batchnorm_and_lone_convs():
    seq = nn.Sequential(nn.Conv2d(3, 4, 3, padding=1), nn.BatchNorm2d(4), nn.LeakyReLU(0.2),
                        nn.Conv2d(4, 4, 1), nn.Conv2d(4, 4, 3, padding=1), nn.LeakyReLU(0.2)).eval()
    keys = list(seq.state_dict())
    assert fuse_activations(seq) == 1  # the BatchNorm stops the first; the 1x1 has no activation after it
    assert [type(m) for m in seq] == [nn.Conv2d, nn.BatchNorm2d, nn.LeakyReLU, nn.Conv2d, ConvLeakyReLU, nn.Identity]
    assert list(seq.state_dict()) == keys
    with pytest.raises(ValueError, match="eval"):
        fuse_activations(nn.Sequential(nn.Conv2d(1, 1, 1), nn.LeakyReLU()).train())


@needs_onednn
@pytest.mark.parametrize("name", ["frsnet_aa_fast_tiny", "frsnet_aa_tiny"])
def test_fused_model_matches_unfused(name):
    torch.manual_seed(0)
    m = frsnet.create_model(name).eval()
    with torch.no_grad():
        m.refinement.stages[-1].final.bias.add_(5.0)  # a non-trivial map
    fuse_batchnorm(m)
    g = torch.Generator().manual_seed(1)
    base = torch.rand(1, 3, 48, 100, generator=g)
    left, right = base[..., 4:].contiguous(), base[..., :96].contiguous()
    f = copy.deepcopy(m)
    assert fuse_activations(f) > 10
    with torch.no_grad():
        ref, out = m(left, right), f(left, right)
    assert float(ref.abs().mean()) > 1.0
    torch.testing.assert_close(out, ref, atol=1e-3, rtol=1e-4)  # fp32: the same numbers up to rounding
    # as frsnet predict runs it in native bf16: fused against unfused, both native, the same tolerance as
    # native against fp32 (tests/test_lowp.py)
    n = as_precision(copy.deepcopy(m), "bf16-native")
    assert any(type(x) is ConvLeakyReLU for x in n.modules())
    plain = to_native(copy.deepcopy(m).to(memory_format=torch.channels_last))
    with torch.no_grad():
        a, b = n(left, right), plain(left, right)
    assert float((a - b).abs().mean()) < 0.25
    assert float((a - ref).abs().mean()) < 0.25


@needs_onednn
def test_bf16_probe_follows_the_cpu():
    """oneDNN's bf16 convolutions need AVX-512 BW/VL/DQ or AVX-NE-CONVERT: on an AVX2-only CPU the fused op
    raises, so the probe must say no for bf16 there (and the layers run the plain ops, which do work)."""
    assert _fused_available(torch.bfloat16) == torch.ops.mkldnn._is_mkldnn_bf16_supported()
    seq = _fuse_one(nn.Conv2d(3, 4, 3, 1, 1)).to(torch.bfloat16)
    x = torch.randn(1, 3, 8, 8).to(torch.bfloat16)
    with torch.no_grad():
        out = seq(x)
    ref = _leaky(_conv_loops(x, seq[0].weight, seq[0].bias, (1, 1), (1, 1), (1, 1), 1), 0.2)
    torch.testing.assert_close(out.double(), ref, atol=2e-2, rtol=1e-2)
