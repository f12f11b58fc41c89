import pytest
import torch

from frsnet.ops.cost_volume import concat_volume, correlation_volume, hypotheses


def test_hypotheses():
    assert hypotheses(8).tolist() == [-4, -3, -2, -1, 0, 1, 2, 3]
    assert hypotheses(8, symmetric=False).tolist() == list(range(8))
    assert hypotheses(1).tolist() == [0]
    with pytest.raises(ValueError):
        hypotheses(0)


def _ref_corr(left, right, ds):
    b, c, h, w = left.shape
    out = torch.zeros(b, len(ds), h, w, dtype=left.dtype)
    for i, d in enumerate(ds):
        for y in range(h):
            for x in range(w):
                xr = x - d
                if 0 <= xr < w:
                    out[:, i, y, x] = (left[:, :, y, x] * right[:, :, y, xr]).sum(1) / c
    return out


def _ref_concat(left, right, ds):
    b, c, h, w = left.shape
    out = torch.zeros(b, 2 * c, len(ds), h, w, dtype=left.dtype)
    for i, d in enumerate(ds):
        for y in range(h):
            for x in range(w):
                xr = x - d
                if 0 <= xr < w:
                    out[:, :c, i, y, x] = left[:, :, y, x]
                    out[:, c:, i, y, x] = right[:, :, y, xr]
    return out


@pytest.mark.parametrize("num,symmetric", [(8, True), (4, False), (5, True), (1, True), (12, False)])
def test_correlation_matches_loop(num, symmetric, device):
    left, right = torch.randn(2, 3, 4, 9), torch.randn(2, 3, 4, 9)
    ds = hypotheses(num, symmetric).long().tolist()
    got = correlation_volume(left.to(device), right.to(device), num, symmetric).cpu()
    torch.testing.assert_close(got, _ref_corr(left, right, ds))


@pytest.mark.parametrize("num,symmetric", [(4, True), (3, False), (6, True)])
def test_concat_matches_loop(num, symmetric, device):
    left, right = torch.randn(1, 2, 3, 7), torch.randn(1, 2, 3, 7)
    ds = hypotheses(num, symmetric).long().tolist()
    got = concat_volume(left.to(device), right.to(device), num, symmetric).cpu()
    assert got.shape == (1, 4, num, 3, 7)
    torch.testing.assert_close(got, _ref_concat(left, right, ds))


def test_volume_wider_than_image():
    left, right = torch.randn(1, 2, 2, 3), torch.randn(1, 2, 2, 3)
    ds = hypotheses(10).long().tolist()
    torch.testing.assert_close(correlation_volume(left, right, 10), _ref_corr(left, right, ds))


def test_shape_errors_name_both_shapes():
    with pytest.raises(ValueError, match=r"\(1, 2, 3, 4\).*\(1, 2, 3, 5\)"):
        correlation_volume(torch.zeros(1, 2, 3, 4), torch.zeros(1, 2, 3, 5), 4)


@pytest.mark.parametrize("num,symmetric,w", [(8, True, 9), (4, False, 9), (5, True, 6), (10, True, 3)])
def test_correlation_backward_matches_the_loop_reference(num, symmetric, w):
    """The written-out backward (``_Correlation``) gives the gradients of the explicit loop."""
    torch.manual_seed(num * 10 + w)
    left = torch.randn(2, 3, 4, w, dtype=torch.float64, requires_grad=True)
    right = torch.randn(2, 3, 4, w, dtype=torch.float64, requires_grad=True)
    g = torch.randn(2, num, 4, w, dtype=torch.float64)
    ds = hypotheses(num, symmetric).long().tolist()
    (correlation_volume(left, right, num, symmetric) * g).sum().backward()
    got = left.grad.clone(), right.grad.clone()
    left.grad = right.grad = None
    (_ref_corr(left, right, ds) * g).sum().backward()
    torch.testing.assert_close(got[0], left.grad)
    torch.testing.assert_close(got[1], right.grad)


def test_correlation_gradcheck():
    left = torch.randn(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    right = torch.randn(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: correlation_volume(a, b, 4, True), (left, right))
    assert torch.autograd.gradcheck(lambda a, b: correlation_volume(a, b, 3, False), (left, right))


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_correlation_keeps_channels_last(dtype):
    """NHWC features give an NHWC volume and NHWC gradients (no mixed-layout kernels after it),
    with the values of the NCHW path."""
    cl = torch.channels_last
    left, right = torch.randn(2, 8, 5, 12, dtype=dtype), torch.randn(2, 8, 5, 12, dtype=dtype)
    g = torch.randn(2, 6, 5, 12, dtype=dtype)
    grads = []
    for fmt in (torch.contiguous_format, cl):
        a = left.clone(memory_format=fmt).requires_grad_()
        b = right.clone(memory_format=fmt).requires_grad_()
        vol = correlation_volume(a, b, 6)
        assert vol.is_contiguous(memory_format=fmt)
        (vol * g).sum().backward()
        assert a.grad.is_contiguous(memory_format=fmt) and b.grad.is_contiguous(memory_format=fmt)
        grads.append((vol.detach(), a.grad, b.grad))
    for x, y in zip(*grads):
        torch.testing.assert_close(x.float(), y.float())
