"""The exportable anti-aliased half against PyTorch's anti-aliased resize and an explicit loop."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from frsnet.ops.resample import half_antialiased


def _reference(x: np.ndarray) -> np.ndarray:
    """Per output pixel: the triangle weights of the input pixels within 2 px of its centre, those
    inside the image only, normalised (the definition of anti-aliased bilinear at factor 2)."""
    h, w = x.shape[-2:]
    out = np.zeros((*x.shape[:-2], h // 2, w // 2))
    for i in range(h // 2):
        for j in range(w // 2):
            acc = wsum = 0.0
            for y in range(h):
                for xx in range(w):
                    wy = max(0.0, 1 - abs(y + 0.5 - (2 * i + 1)) / 2)
                    wx = max(0.0, 1 - abs(xx + 0.5 - (2 * j + 1)) / 2)
                    acc = acc + wy * wx * x[..., y, xx]
                    wsum += wy * wx
            out[..., i, j] = acc / wsum
    return out


@pytest.mark.parametrize("shape", [(1, 3, 8, 12), (2, 1, 2, 2), (1, 2, 10, 6)])
def test_half_antialiased_matches_the_definition_and_torch(shape):
    x = torch.rand(shape, generator=torch.Generator().manual_seed(sum(shape)))
    got = half_antialiased(x)
    np.testing.assert_allclose(got.numpy(), _reference(x.double().numpy()), atol=1e-6)
    ref = F.interpolate(x, size=(shape[2] // 2, shape[3] // 2), mode="bilinear", align_corners=False, antialias=True)
    torch.testing.assert_close(got, ref, atol=1e-6, rtol=0)


def test_half_antialiased_gradient_and_odd_sizes():
    x = torch.rand(1, 2, 6, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(half_antialiased, (x,))
    with pytest.raises(ValueError, match="even"):
        half_antialiased(torch.rand(1, 1, 5, 4))
