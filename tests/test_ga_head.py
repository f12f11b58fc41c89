"""GAHead, GANet-deep head and guidance on tiny shapes; the GA presets."""
import pytest
import torch

import frsnet
from frsnet.models.baselines_ga import GANetDeepHead, guided_regression
from frsnet.models.guidance import Guidance
from frsnet.models.heads.ga import GAHead


def test_guidance_shapes():
    g = Guidance(5, [(4, 0), (6, 1)], num_lga=2, hidden=(8, 8))
    out = g(torch.randn(2, 3, 30, 42), torch.randn(2, 5, 10, 14))
    assert [tuple(t.shape) for t in out["sga"]] == [(2, 4, 5, 4, 10, 14), (2, 4, 5, 6, 5, 7)]
    assert [tuple(t.shape) for t in out["lga"]] == [(2, 75, 10, 14)] * 2


@pytest.mark.parametrize("extra_sga,iters", [(True, 3), (False, 1), (True, 0)])
def test_ga_head_forward_backward(extra_sga, iters):
    head = GAHead(6, num_disp=4, channels=4, extra_sga=extra_sga, lga_iterations=iters, guidance_hidden=8)
    assert head.level_factors == (1,) and head.num_disp == 4 and head.symmetric
    # The score conv starts at zero (zero-residual prior); perturb it so gradients reach the input.
    torch.nn.init.normal_(head.to_cost.weight)
    left = torch.randn(2, 6, 5, 7, requires_grad=True)
    right = torch.randn(2, 6, 5, 7)
    image = torch.randn(2, 3, 15, 21)
    (res,) = head(left, right, image=image)
    assert res.shape == (2, 1, 5, 7) and res.dtype == torch.float32
    # Soft-argmin over −2 … 1 keeps the residual inside the hypotheses' hull.
    assert res.min() >= -2 - 1e-5 and res.max() <= 1 + 1e-5
    res.sum().backward()
    assert torch.isfinite(left.grad).all() and left.grad.abs().sum() > 0
    missing = [n for n, p in head.named_parameters() if p.grad is None]
    assert not missing
    n_sga = len(head.sga_blocks)
    assert n_sga == (3 if extra_sga else 2)


def test_ga_head_needs_image():
    head = GAHead(4, num_disp=2, channels=2, guidance_hidden=4)
    with pytest.raises(ValueError, match="image"):
        head(torch.randn(1, 4, 3, 3), torch.randn(1, 4, 3, 3))


def test_ganet_deep_head_forward_backward():
    head = GANetDeepHead(4, num_disp=8, channels=(2, 3, 4, 4), guidance_hidden=(4, 4))
    left = torch.randn(1, 4, 8, 16, requires_grad=True)
    (disp,) = head(left, torch.randn(1, 4, 8, 16), image=torch.randn(1, 3, 24, 48))
    assert disp.shape == (1, 1, 8, 16)
    # Signed LGA weights after the softmax (GANet) can leave the hull of 0 … 7, but not ±7.
    assert torch.isfinite(disp).all() and disp.abs().max() <= 7 + 1e-4  # Σ|p| = 1 after renormalising
    disp.mean().backward()
    assert not [n for n, p in head.named_parameters() if p.grad is None]
    with pytest.raises(ValueError, match="divisible by 8"):
        GANetDeepHead(4, num_disp=12)


def test_guided_regression_identity_weights_is_soft_argmin():
    # LGA weights that pick the centre tap make the regression plain soft-argmin over 0 … D−1.
    cost = torch.randn(1, 6, 4, 5)
    w = torch.zeros(1, 75, 4, 5)
    w[:, 37] = 1.0  # δd = 0, r = 0, c = 0
    d = guided_regression(cost, w, w, symmetric=False)
    ref = (torch.softmax(-cost, 1) * torch.arange(6.0).view(1, -1, 1, 1)).sum(1, keepdim=True)
    torch.testing.assert_close(d, ref)


def test_presets_reach_and_scales():
    m = frsnet.create_model("frsnet_ga_tiny")
    assert m.scales == (48, 24, 12, 6, 3)
    assert m.max_disparity == 186  # Σ (4/2)·s over 48, 24, 12, 6, 3
    g = frsnet.create_model("ganet_deep_tiny", num_disp=64)
    assert g.scales == (3,) and g.max_disparity == 63 * 3
    assert "frsnet_ga" in frsnet.list_models() and "ganet_deep" in frsnet.list_models()


@pytest.mark.parametrize("name", ["frsnet_ga_tiny", "ganet_deep_tiny"])
def test_tiny_models_odd_size(name):
    m = frsnet.create_model(name).eval()
    with torch.no_grad():
        out = m(torch.rand(1, 3, 29, 53), torch.rand(1, 3, 29, 53))
    assert out.shape == (1, 1, 29, 53) and torch.isfinite(out).all()


def test_ga_head_starts_near_zero_residual():
    """Zero-residual prior: a fresh symmetric head predicts residuals close to 0 (not the −0.5 px mean)."""
    head = GAHead(6, num_disp=4, channels=4, guidance_hidden=8)
    (res,) = head(torch.randn(1, 6, 5, 7), torch.randn(1, 6, 5, 7), image=torch.randn(1, 3, 15, 21))
    assert res.abs().max() < 0.1


def test_guidance_groups_share_one_weight_set_per_group_against_a_loop():
    """``sga_groups=G``: the weight heads have 20·G outputs and channel c gets the set of group
    c // (C / G), checked element by element; kernel 1 is a 1×1 conv; groups must divide C."""
    torch.manual_seed(0)
    g = Guidance(5, [(8, 0), (4, 1)], num_lga=1, hidden=(8, 8), sga_groups=2, kernel=1)
    assert [h.out_channels for h in g.sga_heads] == [40, 40] and all(h.kernel_size == (1, 1) for h in g.sga_heads)
    assert g.lga_heads[0][1].kernel_size == (1, 1)
    image, feat = torch.randn(2, 3, 30, 42), torch.randn(2, 5, 10, 14)
    out = g(image, feat)
    assert [tuple(t.shape) for t in out["sga"]] == [(2, 4, 5, 8, 10, 14), (2, 4, 5, 4, 5, 7)]
    g0 = g.trunk0(torch.cat([g.image_conv(torch.nn.functional.interpolate(image, size=(10, 14), mode="area")),
                              feat], 1))
    raw = g.sga_heads[0](g0).view(2, 4, 5, 2, 10, 14)  # the G = 2 sets before sharing
    w = out["sga"][0]
    for c in range(8):
        assert torch.equal(w[:, :, :, c], raw[:, :, :, c // 4])
    w.sum().backward()
    assert g.sga_heads[0].weight.grad is not None and g.sga_heads[0].weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="sga_groups"):
        Guidance(5, [(6, 0)], sga_groups=4)
    with pytest.raises(ValueError, match="kernel"):
        Guidance(5, [(6, 0)], kernel=5)


def test_frsnet_ga_fast_preset():
    fast, full = frsnet.create_model("frsnet_ga_fast"), frsnet.create_model("frsnet_ga")
    assert fast.scales == full.scales and fast.max_disparity == full.max_disparity == 186
    assert sum(p.numel() for p in fast.parameters()) < 0.6 * sum(p.numel() for p in full.parameters())
    assert [h.sga_blocks[0].channels for h in fast.heads.values()] == [16, 16, 16, 8, 8]
    assert all(head.sga_groups == [4] * 3 for head in (h.guidance for h in fast.heads.values()))
    fast.eval()
    with torch.no_grad():
        out = fast(torch.rand(1, 3, 50, 70), torch.rand(1, 3, 50, 70))
    assert out.shape == (1, 1, 50, 70) and torch.isfinite(out).all()
