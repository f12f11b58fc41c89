import pytest
import torch

from frsnet.ops.regression import soft_argmin
from frsnet.ops.warp import warp


@pytest.mark.parametrize("d", [0, 1, 3, 7])
def test_warp_integer_shift_reproduces_left(d, device):
    h, w = 5, 16
    right = torch.rand(2, 3, h, w)
    # left(x) = right(x - d): the left view sees the right image shifted by d.
    left = torch.zeros_like(right)
    left[..., d:] = right[..., : w - d]
    disp = torch.full((2, 1, h, w), float(d))
    warped, valid = warp(right.to(device), disp.to(device))
    warped, valid = warped.cpu(), valid.cpu()
    assert valid[..., :d].sum() == 0 and bool(valid[..., d:].all())
    torch.testing.assert_close(warped[..., d:], left[..., d:])
    assert warped[..., :d].abs().max() == 0 if d else True


def test_warp_fractional_is_linear_interpolation():
    right = torch.arange(10.0).view(1, 1, 1, 10).repeat(1, 1, 2, 1)
    warped, valid = warp(right, torch.full((1, 1, 2, 10), 0.25))
    # x - 0.25 sampled linearly from a ramp gives x - 0.25 where inside.
    torch.testing.assert_close(warped[..., 1:], (torch.arange(10.0) - 0.25)[1:].expand(1, 1, 2, 9))
    assert valid[..., 0].sum() == 0


def test_warp_gradcheck():
    right = torch.rand(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    # keep samples away from pixel centres, where bilinear interpolation is not differentiable
    disp = (torch.rand(1, 1, 3, 6, dtype=torch.float64) * 2 + 0.3).requires_grad_()
    assert torch.autograd.gradcheck(lambda r, d: warp(r, d)[0], (right, disp))


def test_warp_bad_shapes():
    with pytest.raises(ValueError):
        warp(torch.zeros(1, 3, 4, 4), torch.zeros(1, 2, 4, 4))


@pytest.mark.parametrize("symmetric", [True, False])
def test_soft_argmin_one_hot(symmetric):
    d = 8
    hyps = list(range(-4, 4)) if symmetric else list(range(8))
    for i in range(d):
        vol = torch.full((1, d, 2, 3), -1e4)
        vol[:, i] = 1e4
        out = soft_argmin(vol, symmetric=symmetric, similarity=True)
        assert out.shape == (1, 1, 2, 3)
        torch.testing.assert_close(out, torch.full_like(out, float(hyps[i])))
        cost = soft_argmin(-vol, symmetric=symmetric, similarity=False)
        torch.testing.assert_close(cost, out)


def test_soft_argmin_matches_loop():
    vol = torch.randn(2, 6, 3, 4)
    out = soft_argmin(vol, symmetric=True)
    hyps = torch.arange(-3, 3).float()
    for b in range(2):
        for y in range(3):
            for x in range(4):
                p = torch.softmax(vol[b, :, y, x], 0)
                assert torch.isclose(out[b, 0, y, x], (p * hyps).sum(), atol=1e-6)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_warp_keeps_channels_last_both_ways(dtype):
    """NHWC features come back NHWC, and so does their gradient (grid_sample alone gives NCHW for both),
    with the values and gradients of the NCHW path."""
    cl = torch.channels_last
    torch.manual_seed(3)
    right = torch.randn(2, 6, 5, 11, dtype=dtype)
    disp = torch.rand(2, 1, 5, 11) * 4
    g = torch.randn(2, 6, 5, 11, dtype=dtype)
    got = []
    for fmt in (torch.contiguous_format, cl):
        r = right.clone(memory_format=fmt).requires_grad_()
        out, _ = warp(r, disp)
        assert out.is_contiguous(memory_format=fmt) and out.dtype == dtype
        (out.float() * g.float()).sum().backward()
        # a leaf's gradient is laid out like the leaf anyway: check the one reaching the warp's input
        r2 = right.clone(memory_format=fmt).requires_grad_()
        seen = []
        x = r2 * 1
        x.register_hook(lambda gr: seen.append(gr.is_contiguous(memory_format=fmt)))
        (warp(x, disp)[0].float() * g.float()).sum().backward()
        assert seen == [True]
        got.append((out.detach(), r.grad))
    for a, b in zip(*got):
        torch.testing.assert_close(a.float(), b.float())
