import math

import pytest
import torch
import torch.nn.functional as F

from frsnet.ops import deform_conv as dc
from frsnet.ops.deform_conv import ModulatedDeformConv2d, deform_conv2d


def _bilinear(img, y, x):
    """img (C, H, W); zero outside, per corner (DCN semantics)."""
    c, h, w = img.shape
    y0, x0 = math.floor(y), math.floor(x)
    out = torch.zeros(c, dtype=img.dtype)
    for yy, xx in ((y0, x0), (y0, x0 + 1), (y0 + 1, x0), (y0 + 1, x0 + 1)):
        if 0 <= yy < h and 0 <= xx < w:
            wgt = (1 - abs(y - yy)) * (1 - abs(x - xx))
            out += wgt * img[:, yy, xx]
    return out


def _ref(x, offset, weight, bias, mask, stride, pad, dil):
    b, cin, h, w = x.shape
    cout, _, kh, kw = weight.shape
    k = kh * kw
    ho = (h + 2 * pad - dil * (kh - 1) - 1) // stride + 1
    wo = (w + 2 * pad - dil * (kw - 1) - 1) // stride + 1
    g = offset.shape[1] // (2 * k)
    cg = cin // g
    out = torch.zeros(b, cout, ho, wo, dtype=x.dtype)
    for n in range(b):
        for oy in range(ho):
            for ox in range(wo):
                col = torch.zeros(cin, kh, kw, dtype=x.dtype)
                for gi in range(g):
                    for i in range(kh):
                        for j in range(kw):
                            t = i * kw + j
                            dy = offset[n, 2 * (gi * k + t), oy, ox].item()
                            dx = offset[n, 2 * (gi * k + t) + 1, oy, ox].item()
                            m = 1.0 if mask is None else mask[n, gi * k + t, oy, ox].item()
                            py = oy * stride - pad + i * dil + dy
                            px = ox * stride - pad + j * dil + dx
                            col[gi * cg:(gi + 1) * cg, i, j] = m * _bilinear(x[n, gi * cg:(gi + 1) * cg], py, px)
                out[n, :, oy, ox] = (weight * col).sum(dim=(1, 2, 3))
                if bias is not None:
                    out[n, :, oy, ox] += bias
    return out


@pytest.mark.parametrize("stride,pad,dil", [(1, 1, 1), (2, 1, 1), (1, 2, 2)])
def test_zero_offset_unit_mask_is_conv2d(stride, pad, dil, device):
    x = torch.randn(2, 4, 9, 11)
    wgt = torch.randn(5, 4, 3, 3)
    bias = torch.randn(5)
    ho = (9 + 2 * pad - dil * 2 - 1) // stride + 1
    wo = (11 + 2 * pad - dil * 2 - 1) // stride + 1
    off = torch.zeros(2, 2 * 2 * 9, ho, wo)
    mask = torch.ones(2, 2 * 9, ho, wo)
    got = deform_conv2d(x.to(device), off.to(device), wgt.to(device), bias.to(device), mask.to(device), stride, pad, dil).cpu()
    torch.testing.assert_close(got, F.conv2d(x, wgt, bias, stride, pad, dil), atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("groups,stride,pad,dil", [(1, 1, 1, 1), (2, 2, 1, 1), (2, 1, 2, 2)])
def test_matches_loop_reference(groups, stride, pad, dil):
    x = torch.randn(1, 4, 6, 7, dtype=torch.float64)
    wgt = torch.randn(3, 4, 3, 3, dtype=torch.float64)
    bias = torch.randn(3, dtype=torch.float64)
    ho = (6 + 2 * pad - dil * 2 - 1) // stride + 1
    wo = (7 + 2 * pad - dil * 2 - 1) // stride + 1
    off = torch.randn(1, 2 * groups * 9, ho, wo, dtype=torch.float64) * 1.5
    mask = torch.rand(1, groups * 9, ho, wo, dtype=torch.float64)
    got = deform_conv2d(x, off, wgt, bias, mask, stride, pad, dil)
    torch.testing.assert_close(got, _ref(x, off, wgt, bias, mask, stride, pad, dil))


def test_row_chunking_is_exact(monkeypatch):
    x = torch.randn(1, 4, 10, 8, dtype=torch.float64)
    wgt = torch.randn(2, 4, 3, 3, dtype=torch.float64)
    off = torch.randn(1, 18, 10, 8, dtype=torch.float64)
    mask = torch.rand(1, 9, 10, 8, dtype=torch.float64)
    full = deform_conv2d(x, off, wgt, None, mask, 1, 1, 1)
    monkeypatch.setattr(dc, "_MAX_COLUMN_ELEMS", 4 * 9 * 8 * 3)  # 3 rows per chunk (autograd: listed, joined)
    monkeypatch.setattr(dc, "_MAX_COLUMN_ELEMS_NO_GRAD", 4 * 9 * 8 * 4)  # 4 rows (no graph: written in place)
    torch.testing.assert_close(deform_conv2d(x, off, wgt, None, mask, 1, 1, 1), full)
    xg = x.clone().requires_grad_(True)
    torch.testing.assert_close(deform_conv2d(xg, off, wgt, None, mask, 1, 1, 1).detach(), full)
    torch.testing.assert_close(deform_conv2d(x, off, wgt, None, mask, 1, 1, 1), _ref(x, off, wgt, None, mask, 1, 1, 1))


def test_gradcheck():
    x = torch.randn(1, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    wgt = torch.randn(2, 2, 3, 3, dtype=torch.float64, requires_grad=True)
    # fractional offsets away from integer positions keep bilinear sampling differentiable
    off = (torch.rand(1, 18, 4, 5, dtype=torch.float64) * 0.6 + 0.2).requires_grad_()
    mask = torch.rand(1, 9, 4, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, o, w, m: deform_conv2d(a, o, w, None, m, 1, 1, 1), (x, off, wgt, mask))


def test_module_starts_as_plain_conv():
    layer = ModulatedDeformConv2d(4, 6, 3, dilation=2, groups=2)
    x = torch.randn(1, 4, 8, 8)
    torch.testing.assert_close(layer(x), F.conv2d(x, layer.weight, None, 1, 2, 2), atol=1e-4, rtol=1e-4)
    layer(x).sum().backward()
    assert layer.offset_mask.weight.grad is not None


def test_bf16_runs_close_to_fp32():
    x = torch.randn(1, 8, 12, 12)
    off = torch.randn(1, 18, 12, 12)
    wgt = torch.randn(8, 8, 3, 3)
    ref = deform_conv2d(x, off, wgt, None, None, 1, 1, 1)
    got = deform_conv2d(x.bfloat16(), off.bfloat16(), wgt.bfloat16(), None, None, 1, 1, 1)
    assert got.dtype == torch.bfloat16
    assert (got.float() - ref).abs().mean() < 0.05 * ref.abs().mean()


def test_agrees_with_torchvision_when_available():
    tv = pytest.importorskip("torchvision.ops", reason="torchvision is not installed (optional backend)")
    x = torch.randn(1, 4, 7, 9)
    wgt = torch.randn(3, 4, 3, 3)
    off = torch.randn(1, 36, 7, 9)
    mask = torch.rand(1, 18, 7, 9)
    torch.testing.assert_close(
        deform_conv2d(x, off, wgt, None, mask, 1, 1, 1),
        tv.deform_conv2d(x, off, wgt, None, (1, 1), (1, 1), (1, 1), mask), atol=1e-4, rtol=1e-4)


def test_bad_offset_shape():
    with pytest.raises(ValueError, match="offset"):
        deform_conv2d(torch.zeros(1, 2, 5, 5), torch.zeros(1, 17, 5, 5), torch.zeros(2, 2, 3, 3), padding=1)


def test_bf16_keeps_subpixel_positions_on_wide_images():
    """Positions are computed in float32: a bf16 grid would be off by whole pixels at x ≈ 1000."""
    w = 1400
    x = torch.sin(torch.arange(w, dtype=torch.float32) * 0.7).view(1, 1, 1, w).repeat(1, 1, 3, 1)
    wgt = torch.zeros(1, 1, 3, 3)
    wgt[0, 0, 1, 1] = 1.0  # centre tap only: output = x sampled at (y, x + dx)
    off = torch.zeros(1, 18, 3, w)
    off[:, 9] = 0.37  # dx of the centre tap
    ref = deform_conv2d(x, off, wgt, None, None, 1, 1, 1)
    got = deform_conv2d(x.bfloat16(), off.bfloat16(), wgt.bfloat16(), None, None, 1, 1, 1).float()
    assert (got - ref)[..., 900:1300].abs().max() < 0.02
