"""SGA against an explicit loop over pixels, directions and disparities; gradcheck."""
import pytest
import torch

from frsnet.ops.sga import SGA, normalize_sga_weights, sga, weights_from_guidance


def sga_reference(volume, weights):
    """Obviously-correct SGA: Python loops over batch, channel, direction, pixel, disparity.

    volume (B, C, D, H, W), weights (B, 4, 5, C, H, W) already normalised.
    """
    b, c, d, h, w = volume.shape
    out = None
    # (dy, dx) of r for down, up, right, left: p − r is the previous pixel of the scan.
    steps = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    for k, (dy, dx) in enumerate(steps):
        cr = {}  # (bi, ci, di, y, x) -> scalar tensor; a dict keeps autograd happy (no in-place)
        ys = range(h) if dy >= 0 else range(h - 1, -1, -1)
        xs = range(w) if dx >= 0 else range(w - 1, -1, -1)
        for bi in range(b):
            for ci in range(c):
                for y in ys:
                    for x in xs:
                        w0, w1, w2, w3, w4 = (weights[bi, k, j, ci, y, x] for j in range(5))
                        py, px = y - dy, x - dx
                        inside = 0 <= py < h and 0 <= px < w
                        if inside:
                            mx = torch.stack([cr[bi, ci, i, py, px] for i in range(d)]).max()
                        for di in range(d):
                            own = volume[bi, ci, di, y, x]
                            if inside:
                                same = cr[bi, ci, di, py, px]
                                lower = cr[bi, ci, di - 1, py, px] if di - 1 >= 0 else own
                                upper = cr[bi, ci, di + 1, py, px] if di + 1 < d else own
                            else:
                                same = lower = upper = mx_ = own
                            cr[bi, ci, di, y, x] = (w0 * own + w1 * same + w2 * lower + w3 * upper
                                                    + w4 * (mx if inside else mx_))
        vol_k = torch.stack([cr[key] for key in sorted(cr)]).view(b, c, d, h, w)
        out = vol_k if out is None else torch.maximum(out, vol_k)
    return out


SHAPES = [(1, 1, 1, 1, 1), (1, 2, 1, 3, 4), (2, 1, 3, 5, 3), (1, 3, 4, 4, 7), (2, 2, 5, 3, 2), (1, 1, 2, 6, 1)]


@pytest.mark.parametrize("shape", SHAPES)
def test_sga_matches_loop(shape):
    g = torch.Generator().manual_seed(hash(shape) % 1000)
    b, c, d, h, w = shape
    vol = torch.randn(shape, generator=g, dtype=torch.float64)
    wts = torch.randn(b, 4, 5, c, h, w, generator=g, dtype=torch.float64)
    ref = sga_reference(vol, normalize_sga_weights(wts))
    out = sga(vol, wts)
    torch.testing.assert_close(out, ref)
    # The autograd path gives the same forward as the inference path.
    out_grad = sga(vol.clone().requires_grad_(), wts)
    torch.testing.assert_close(out_grad.detach(), ref)


def test_sga_float32_and_module():
    vol = torch.randn(2, 3, 4, 5, 6)
    guid = torch.randn(2, 60, 5, 6)
    out = SGA()(vol, guid)
    ref = sga_reference(vol.double(), normalize_sga_weights(weights_from_guidance(guid, 3).double()))
    torch.testing.assert_close(out, ref.float(), rtol=1e-4, atol=1e-5)
    assert out.dtype == torch.float32


@pytest.mark.parametrize("shape", [(1, 2, 3, 4, 3), (2, 1, 1, 3, 4), (1, 1, 4, 1, 5)])
def test_sga_gradcheck(shape):
    b, c, d, h, w = shape
    vol = torch.randn(shape, dtype=torch.float64, requires_grad=True)
    wts = torch.randn(b, 4, 5, c, h, w, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(sga, (vol, wts), eps=1e-6, atol=1e-5)


def test_sga_grad_matches_autograd_through_loop():
    vol = torch.randn(1, 2, 3, 3, 4, dtype=torch.float64, requires_grad=True)
    wts = torch.randn(1, 4, 5, 2, 3, 4, dtype=torch.float64, requires_grad=True)
    gout = torch.randn(1, 2, 3, 3, 4, dtype=torch.float64)
    gv, gw = torch.autograd.grad((sga(vol, wts) * gout).sum(), (vol, wts))
    rv, rw = torch.autograd.grad((sga_reference(vol, normalize_sga_weights(wts)) * gout).sum(), (vol, wts))
    torch.testing.assert_close(gv, rv)
    torch.testing.assert_close(gw, rw)


def test_sga_constant_volume_nonneg_weights_is_invariant():
    # Non-negative normalised weights sum to one, and every term of a constant volume is the constant.
    vol = torch.full((1, 2, 3, 4, 5), 2.5)
    wts = torch.rand(1, 4, 5, 2, 4, 5)
    torch.testing.assert_close(sga(vol, wts), vol)


def test_sga_bad_shapes():
    with pytest.raises(ValueError, match="weights"):
        sga(torch.zeros(1, 2, 3, 4, 5), torch.zeros(1, 4, 5, 3, 4, 5))
    with pytest.raises(ValueError, match="volume"):
        sga(torch.zeros(2, 3, 4, 5), torch.zeros(1, 4, 5, 3, 4, 5))
    with pytest.raises(ValueError, match="guidance"):
        weights_from_guidance(torch.zeros(1, 7, 4, 5), 2)
