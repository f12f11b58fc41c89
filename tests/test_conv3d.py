"""3D convs as 2D convs equal PyTorch's own conv3d / conv_transpose3d (and an explicit loop)."""
import pytest
import torch
import torch.nn.functional as F

from frsnet.ops.conv3d import Conv3dAs2d, ConvTranspose3dAs2d


def conv3d_loop(x, w, stride, pad):
    """Explicit loop over output voxels (tiny shapes only)."""
    xp = F.pad(x, (pad,) * 6)
    b, c, d, h, ww = x.shape
    co, _, k, _, _ = w.shape
    od, oh, ow = ((n + 2 * pad - k) // stride + 1 for n in (d, h, ww))
    out = torch.zeros(b, co, od, oh, ow, dtype=x.dtype)
    for z in range(od):
        for y in range(oh):
            for q in range(ow):
                patch = xp[:, :, z * stride : z * stride + k, y * stride : y * stride + k, q * stride : q * stride + k]
                out[:, :, z, y, q] = torch.einsum("bcijk,ocijk->bo", patch, w)
    return out


@pytest.mark.parametrize("stride,pad,shape", [(1, 1, (2, 3, 4, 5, 6)), (2, 1, (1, 2, 5, 7, 4)), (1, 0, (1, 2, 3, 4, 4))])
def test_conv3d_as_2d(stride, pad, shape):
    conv = Conv3dAs2d(shape[1], 4, 3, stride, pad, bias=True).double()
    x = torch.randn(shape, dtype=torch.float64)
    out = conv(x)
    torch.testing.assert_close(out, F.conv3d(x, conv.weight, conv.bias, stride, pad))
    ref = conv3d_loop(x, conv.weight.detach(), stride, pad) + conv.bias.detach().view(1, -1, 1, 1, 1)
    torch.testing.assert_close(out.detach(), ref)


@pytest.mark.parametrize("k,stride,pad,shape", [(4, 2, 1, (1, 3, 2, 3, 4)), (3, 1, 1, (2, 2, 3, 2, 2)), (3, 2, 1, (1, 2, 3, 3, 3))])
def test_conv_transpose3d_as_2d(k, stride, pad, shape):
    conv = ConvTranspose3dAs2d(shape[1], 2, k, stride, pad, bias=True).double()
    x = torch.randn(shape, dtype=torch.float64, requires_grad=True)
    out = conv(x)
    torch.testing.assert_close(out, F.conv_transpose3d(x, conv.weight, conv.bias, stride, pad))
    out.sum().backward()
    assert x.grad is not None and conv.weight.grad is not None


def test_gradients_match():
    conv = Conv3dAs2d(2, 3, 3, 1, 1, bias=False).double()
    x = torch.randn(1, 2, 3, 4, 5, dtype=torch.float64, requires_grad=True)
    g1 = torch.autograd.grad(conv(x).square().sum(), (x, conv.weight))
    g2 = torch.autograd.grad(F.conv3d(x, conv.weight, None, 1, 1).square().sum(), (x, conv.weight))
    for a, b in zip(g1, g2):
        torch.testing.assert_close(a, b)
