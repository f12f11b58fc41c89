"""LGA against an explicit loop; gradcheck; normalised weights keep constant volumes."""
import pytest
import torch

from frsnet.ops.lga import LGA, lga, normalize_lga_weights


def lga_reference(volume, weights):
    """Explicit loops. volume (B, C, D, H, W), weights (B, 75, H, W) normalised."""
    b, c, d, h, w = volume.shape
    out = torch.zeros_like(volume)
    for bi in range(b):
        for ci in range(c):
            for di in range(d):
                for y in range(h):
                    for x in range(w):
                        acc = 0.0
                        for dd in (-1, 0, 1):
                            for r in range(-2, 3):
                                for cc in range(-2, 3):
                                    e, yy, xx = di + dd, y + r, x + cc
                                    if 0 <= e < d and 0 <= yy < h and 0 <= xx < w:
                                        k = (dd + 1) * 25 + (r + 2) * 5 + (cc + 2)
                                        acc = acc + weights[bi, k, y, x] * volume[bi, ci, e, yy, xx]
                        out[bi, ci, di, y, x] = acc
    return out


@pytest.mark.parametrize("shape", [(1, 1, 1, 1, 1), (2, 1, 3, 4, 5), (1, 2, 4, 6, 3), (1, 1, 2, 7, 2)])
def test_lga_matches_loop(shape):
    b, c, d, h, w = shape
    vol = torch.randn(shape, dtype=torch.float64)
    wts = torch.randn(b, 75, h, w, dtype=torch.float64)
    torch.testing.assert_close(lga(vol, wts), lga_reference(vol, normalize_lga_weights(wts)))


def test_lga_iterated_and_4d():
    vol = torch.randn(2, 3, 5, 4, dtype=torch.float64)  # (B, D, H, W)
    wts = torch.randn(2, 75, 5, 4, dtype=torch.float64)
    wn = normalize_lga_weights(wts)
    ref = vol.unsqueeze(1)
    for _ in range(3):
        ref = lga_reference(ref, wn)
    out = LGA(iterations=3)(vol, wts)
    assert out.shape == vol.shape
    torch.testing.assert_close(out, ref.squeeze(1))


def test_lga_constant_volume_invariant_inside():
    # Non-negative normalised weights sum to one: a constant stays constant away from the zero padding.
    vol = torch.full((1, 2, 5, 9, 10), 3.0)
    wts = torch.rand(1, 75, 9, 10)
    out = lga(vol, wts)
    torch.testing.assert_close(out[:, :, 1:-1, 2:-2, 2:-2], vol[:, :, 1:-1, 2:-2, 2:-2])


def test_lga_gradcheck():
    vol = torch.randn(1, 2, 3, 4, 3, dtype=torch.float64, requires_grad=True)
    wts = torch.randn(1, 75, 4, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda v, w: lga(v, w, iterations=2), (vol, wts))


def test_lga_bad_input():
    with pytest.raises(ValueError, match="weights"):
        lga(torch.zeros(1, 2, 3, 4), torch.zeros(1, 74, 3, 4))
    with pytest.raises(ValueError, match="iterations"):
        lga(torch.zeros(1, 2, 3, 4), torch.zeros(1, 75, 3, 4), iterations=0)
    with pytest.raises(ValueError, match="volume"):
        lga(torch.zeros(2, 3, 4), torch.zeros(1, 75, 3, 4))
