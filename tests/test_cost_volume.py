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
