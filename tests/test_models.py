"""Registry-driven model tests (timm style): every registered tiny variant."""
import pytest
import torch
from torch import nn

import frsnet
from frsnet.models.features import FeatureExtractor
from frsnet.models.frsnet import FRSNet
from frsnet.registry import is_test_model

TINY = [n for n in frsnet.list_models(include_test=True) if is_test_model(n)]


def test_every_full_model_has_a_tiny_variant():
    for name in frsnet.list_models():
        assert f"{name}_tiny" in TINY, f"{name} has no tiny test variant"


@pytest.mark.parametrize("name", TINY)
@pytest.mark.parametrize("size", [(37, 101), (1, 1)])
def test_eval_forward_any_size(name, size):
    model = frsnet.create_model(name).eval()
    left, right = torch.rand(1, 3, *size), torch.rand(1, 3, *size)
    with torch.no_grad():
        out = model(left, right)
    assert out.shape == (1, 1, *size)
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", TINY)
def test_train_backward_reaches_every_parameter(name):
    model = frsnet.create_model(name).train()
    left, right = torch.rand(2, 3, 37, 101), torch.rand(2, 3, 37, 101)
    preds = model(left, right)
    assert preds[-1].factor == 1 and preds[-1].disp.shape == (2, 1, 37, 101)
    loss = sum(p.disp.mean() for p in preds)
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.requires_grad and (p.grad is None)]
    assert not missing, f"parameters without gradient: {missing[:10]}"
    for n, p in model.named_parameters():
        assert torch.isfinite(p.grad).all(), n
    for p in preds:
        assert torch.isfinite(p.disp).all(), p.tag
        h, w = -(-37 // p.factor), -(-101 // p.factor)
        assert p.disp.shape == (2, 1, h, w), p.tag


def test_uint8_input_equals_float_input():
    model = frsnet.create_model("frsnet_aa_tiny").eval()
    left = torch.randint(0, 256, (1, 3, 20, 30), dtype=torch.uint8)
    right = torch.randint(0, 256, (1, 3, 20, 30), dtype=torch.uint8)
    with torch.no_grad():
        a = model(left, right)
        b = model(left.float() / 255, right.float() / 255)
    torch.testing.assert_close(a, b)


@pytest.mark.parametrize(
    "left,right,match",
    [
        (torch.rand(1, 3, 10, 10), torch.rand(1, 3, 10, 12), "differ in shape"),
        (torch.rand(1, 4, 10, 10), torch.rand(1, 4, 10, 10), "3 channels"),
        (torch.rand(3, 10, 10), torch.rand(3, 10, 10), r"\(B, 3, H, W\)"),
        (torch.full((1, 3, 4, 4), float("nan")), torch.rand(1, 3, 4, 4), "NaN"),
        (torch.rand(1, 3, 0, 4), torch.rand(1, 3, 0, 4), "empty"),
        (torch.rand(1, 3, 4, 4) * 255, torch.rand(1, 3, 4, 4) * 255, r"\[0, 1\]"),
    ],
)
def test_bad_input_raises_clear_error(left, right, match):
    model = frsnet.create_model("frsnet_aa_tiny").eval()
    with pytest.raises(ValueError, match=match):
        model(left, right)


def test_max_disparity_presets():
    assert frsnet.create_model("frsnet_aa").max_disparity == 180


class ConstHead(nn.Module):
    """Stub head: a constant residual ``c`` at every level."""

    def __init__(self, c: float, num_disp: int = 4, levels=(1,)):
        super().__init__()
        self.c, self.num_disp, self.symmetric, self.level_factors = c, num_disp, True, tuple(levels)
        self.dummy = nn.Parameter(torch.zeros(()))

    def forward(self, left, right, image=None):
        b, _, h, w = left.shape
        return [torch.full((b, 1, h // f, w // f), self.c) + self.dummy for f in self.level_factors]


def test_five_scale_dcv4_reaches_186():
    ext = FeatureExtractor((4, 4, 4, 4, 4), deformable=False)
    model = FRSNet(ext, {s: ConstHead(0.0, 4) for s in (48, 24, 12, 6, 3)})
    assert model.max_disparity == 186


def test_icfr_loop_sums_residuals_over_scales():
    """A constant residual c at every scale gives c·Σ s_i at full resolution (pins the ×2 scaling)."""
    c = 0.5
    scales = (24, 12, 6, 3)
    ext = FeatureExtractor((4, 4, 4, 4, 4), deformable=False)
    model = FRSNet(ext, {s: ConstHead(c, levels=(2, 1)) for s in scales}, refinement=None).eval()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 96, 192), torch.rand(1, 3, 96, 192))
    torch.testing.assert_close(out, torch.full_like(out, c * sum(scales)))
    model.train()
    preds = model(torch.rand(1, 3, 96, 192), torch.rand(1, 3, 96, 192))
    by_tag = {p.tag: p for p in preds}
    # at scale s the absolute disparity is c·Σ_{s' >= s} s'/s
    for s in scales:
        expect = c * sum(t / s for t in scales if t >= s)
        torch.testing.assert_close(by_tag[f"head@{s}"].disp, torch.full_like(by_tag[f"head@{s}"].disp, expect))
    assert by_tag["head@3"].kind == "head_final"


def test_symmetric_off_changes_reach():
    model = frsnet.create_model("frsnet_aa_tiny", symmetric=False)
    assert model.max_disparity == sum(3 * s for s in (24, 12, 6, 3))


def test_scales_and_dcv_are_settings():
    model = frsnet.create_model("frsnet_aa_tiny", scales=(12, 6, 3), num_disp=[8, 4, 4])
    assert model.scales == (12, 6, 3)
    assert model.max_disparity == 4 * 12 + 2 * 6 + 2 * 3
    with pytest.raises(ValueError):
        frsnet.create_model("frsnet_aa_tiny", scales=(5, 3))


def test_full_model_on_odd_real_size():
    """Issue 2's acceptance check: the full preset maps a 500×741 pair to a finite (1, 1, 500, 741)."""
    model = frsnet.create_model("frsnet_aa").eval()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 500, 741), torch.rand(1, 3, 500, 741))
    assert out.shape == (1, 1, 500, 741) and torch.isfinite(out).all()


def test_aa_head_starts_as_identity():
    """Zero-residual prior: a fresh AAHead's output residual is near 0 (not the −0.5 px mean of −D/2 … D/2−1)."""
    from frsnet.models.heads.aa import AAHead

    head = AAHead(8, num_disp=8, pyramid_channels=(8, 8, 8), num_modules=2, num_deformable=1)
    outs = head(torch.randn(1, 8, 16, 32), torch.randn(1, 8, 16, 32))
    assert outs[-1].abs().max() < 0.1  # the level the iCFR chain adds (D = 8)


def test_zero_init_aggregation_starts_as_relu_of_its_volumes():
    """``zero_init_residual``: each ISA block and cross-level term contributes nothing at the start, so an
    aggregation module maps volumes ``x_l`` to ``LeakyReLU(ReLU(x_l)) = ReLU(x_l)``, level by level (train and eval
    mode), and its residual branches still get gradients (their BatchNorm scales)."""
    from frsnet.models.heads.aa import AdaptiveAggregation

    dims = (8, 4, 2)
    xs = [torch.randn(2, d, 12 // 2 ** l, 20 // 2 ** l, requires_grad=True) for l, d in enumerate(dims)]
    for train in (True, False):
        module = AdaptiveAggregation(dims, zero_init=True).train(train)
        outs = module(xs)
        for x, y in zip(xs, outs):
            torch.testing.assert_close(y, x.relu(), rtol=0, atol=1e-6)
    sum(y.square().sum() for y in outs).backward()
    bn_scales = [m.weight for m in module.modules() if isinstance(m, torch.nn.BatchNorm2d) and not m.weight.any()]
    assert len(bn_scales) == len(dims) + len(dims) * (len(dims) - 1)  # one per ISA block, one per cross term
    assert all(w.grad is not None and w.grad.abs().sum() > 0 for w in bn_scales)
    plain = AdaptiveAggregation(dims, zero_init=False).train()
    assert not all(torch.allclose(y, x.relu()) for x, y in zip(xs, plain(xs)))


def test_zero_init_residual_reaches_the_heads_through_model_overrides():
    model = frsnet.create_model("frsnet_aa_fast_tiny", zero_init_residual=True)
    for head in model.heads.values():
        for module in head.aggregation:
            assert not module.isa[0][0].conv3[1].weight.any()
    fresh = frsnet.create_model("frsnet_aa_fast_tiny")
    assert all(h.aggregation[0].isa[0][0].conv3[1].weight.all() for h in fresh.heads.values())


def test_models_command_marks_the_default_and_says_which_weights_are_bundled(capsys):
    from frsnet.cli import main as M
    from frsnet.registry import DEFAULT_MODEL
    from frsnet.weights_io import bundled_weights_path

    assert M.main(["models"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line for line in lines if not line.startswith("*")}
    assert set(rows) == set(frsnet.list_models())
    for name, line in rows.items():
        assert (" * " in f" {line.split()[1]} ") == (name == DEFAULT_MODEL)
        assert ("none bundled" in line) == (bundled_weights_path(name) is None)
    if bundled_weights_path(DEFAULT_MODEL) is not None:  # the shipped file carries its devval figures
        assert "KITTI D1" in rows[DEFAULT_MODEL] and "training steps" in rows[DEFAULT_MODEL]
