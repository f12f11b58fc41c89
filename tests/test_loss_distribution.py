"""The loss's distribution term (``MultiScaleLoss(ce_weight=...)``) and the head scores it reads."""
import math
from pathlib import Path

import pytest
import torch

from frsnet.models.frsnet import Prediction
from frsnet.ops.cost_volume import hypotheses
from frsnet.registry import create_model
from frsnet.train.loss import MultiScaleLoss, distribution_loss, resize_ground_truth, two_hot, valid_mask


def _ref_two_hot(t: float, offsets: list[float]) -> list[float] | None:
    """Explicit: weights on the two hypotheses around ``t`` (linear interpolation), None outside."""
    if t < offsets[0] or t > offsets[-1]:
        return None
    q = [0.0] * len(offsets)
    if len(offsets) == 1:
        q[0] = 1.0
        return q
    for k in range(len(offsets) - 1):
        if offsets[k] <= t <= offsets[k + 1]:
            a = t - offsets[k]
            q[k], q[k + 1] = 1.0 - a, a
            return q
    raise AssertionError("unreachable")


@pytest.mark.parametrize("num,symmetric", [(8, True), (4, True), (5, False), (1, True)])
def test_two_hot_matches_loop_reference(num, symmetric):
    torch.manual_seed(num)
    offsets = hypotheses(num, symmetric)
    lo, hi = float(offsets[0]), float(offsets[-1])
    t = torch.rand(2, 1, 5, 6) * (hi - lo + 4) + lo - 2  # some outside on both sides
    t[0, 0, 0, :3] = torch.tensor([lo, hi, (lo + hi) / 2])  # the ends and a midpoint exactly
    q, inside = two_hot(t, offsets)
    assert q.shape == (2, num, 5, 6)
    for n in range(2):
        for i in range(5):
            for j in range(6):
                ref = _ref_two_hot(float(t[n, 0, i, j]), offsets.tolist())
                assert bool(inside[n, 0, i, j]) == (ref is not None)
                want = torch.zeros(num) if ref is None else torch.tensor(ref)
                torch.testing.assert_close(q[n, :, i, j], want, atol=1e-6, rtol=0)
    # the target is the weights' mean wherever it lies inside
    mean = (q * offsets.view(1, -1, 1, 1)).sum(1, keepdim=True)
    torch.testing.assert_close(mean[inside], t[inside], atol=1e-5, rtol=0)


def test_distribution_loss_matches_loop_reference_and_gradcheck():
    torch.manual_seed(1)
    offsets = hypotheses(8, True)
    scores = torch.randn(2, 8, 4, 5, dtype=torch.float64)
    target = torch.rand(2, 1, 4, 5, dtype=torch.float64) * 10 - 5  # about a fifth outside -4 .. 3
    mask = torch.rand(2, 1, 4, 5) > 0.3
    got = distribution_loss(scores, offsets, target, mask)
    total, count = 0.0, 0
    for n in range(2):
        for i in range(4):
            for j in range(5):
                ref = _ref_two_hot(float(target[n, 0, i, j]), offsets.tolist())
                if ref is None or not mask[n, 0, i, j]:
                    continue
                s = [float(v) for v in scores[n, :, i, j]]
                lse = math.log(sum(math.exp(v) for v in s))
                total += -sum(qk * (sk - lse) for qk, sk in zip(ref, s))
                count += 1
    assert 0 < count < 40
    assert float(got) == pytest.approx(total / count, rel=1e-5)
    # gradient: the term computes in float32, so compare autograd with central differences at that precision
    s = scores.float().clone().requires_grad_(True)
    loss = distribution_loss(s, offsets, target.float(), mask)
    (g,) = torch.autograd.grad(loss, s)
    eps = 1e-2
    for idx in [(0, 0, 0, 0), (1, 3, 2, 4), (0, 7, 3, 1), (1, 5, 1, 2)]:
        sp, sm = s.detach().clone(), s.detach().clone()
        sp[idx] += eps
        sm[idx] -= eps
        num = (distribution_loss(sp, offsets, target.float(), mask) - distribution_loss(sm, offsets, target.float(), mask)) / (2 * eps)
        assert float(g[idx]) == pytest.approx(float(num), abs=2e-4)


def test_distribution_loss_without_valid_cells_is_zero_with_gradient():
    s = torch.randn(1, 4, 3, 3, requires_grad=True)
    loss = distribution_loss(s, hypotheses(4, True), torch.full((1, 1, 3, 3), 9.0), torch.ones(1, 1, 3, 3, dtype=torch.bool))
    assert float(loss.detach()) == 0.0
    loss.backward()
    assert s.grad is not None and float(s.grad.abs().sum()) == 0.0


@pytest.mark.parametrize("name", ["frsnet_aa_fast_tiny", "frsnet_ga_fast_tiny"])
def test_head_outputs_carry_the_scores_they_were_regressed_from(name):
    torch.manual_seed(0)
    m = create_model(name).train()
    left, right = torch.rand(2, 3, 50, 70), torch.rand(2, 3, 50, 70)
    preds = m(left, right)
    heads = [p for p in preds if p.kind in ("head", "head_final")]
    assert heads and all(p.scores is not None for p in heads)
    assert all(p.scores is None and p.prior is None for p in preds if p.kind == "refine")
    for p in heads:
        assert p.scores.shape[0] == 2 and p.scores.shape[-2:] == p.disp.shape[-2:] == p.prior.shape[-2:]
        assert p.offsets.shape == (p.scores.shape[1],)
        mean = (torch.softmax(p.scores, 1) * p.offsets.view(1, -1, 1, 1)).sum(1, keepdim=True)
        torch.testing.assert_close(p.prior + mean, p.disp, atol=1e-5, rtol=1e-5)
    # the coarsest output starts from zero
    assert float(heads[0].prior.abs().max()) == 0.0
    # eval mode: one map, unchanged by the training-time extras
    m.eval()
    with torch.no_grad():
        assert m(left, right).shape == (2, 1, 50, 70)


def test_loss_ce_weight_adds_the_weighted_term_and_zero_is_the_plain_loss():
    torch.manual_seed(2)
    m = create_model("frsnet_aa_fast_tiny").train()
    left, right = torch.rand(2, 3, 48, 96), torch.rand(2, 3, 48, 96)
    preds = m(left, right)
    gt = torch.rand(2, 1, 48, 96) * 30 + 1
    plain_total, plain = MultiScaleLoss(max_disp=m.max_disparity)(preds, gt)
    zero_total, zero = MultiScaleLoss(max_disp=m.max_disparity, ce_weight=0.0)(preds, gt)
    assert zero == plain and float(zero_total.detach()) == float(plain_total.detach())
    lf = MultiScaleLoss(max_disp=m.max_disparity, ce_weight=0.7)
    total, parts = lf(preds, gt)
    from frsnet.train.loss import prediction_weights

    weights = prediction_weights(preds)
    mask = valid_mask(gt, None, m.max_disparity)
    want = float(plain_total.detach())
    for p in preds:
        if p.scores is None:
            assert f"ce:{p.tag}" not in parts
            continue
        g, mm = resize_ground_truth(gt, mask, p.factor, lf.resize_mode(mask))
        ce = float(distribution_loss(p.scores, p.offsets, g - p.prior, mm).detach())
        assert parts[f"ce:{p.tag}"] == pytest.approx(ce, rel=1e-6, abs=1e-7)
        want += 0.7 * weights[p.tag] * ce
    assert parts["ce:head@24"] > 0  # the coarsest head starts at zero: its truth lies within ±4 cells
    assert float(total.detach()) == pytest.approx(want, rel=1e-5)
    total.backward()
    assert all(p.grad is not None for p in m.parameters() if p.requires_grad)


def test_prediction_without_scores_is_unaffected():
    p = Prediction(torch.rand(1, 1, 4, 4) * 5, 1, "refine", "refine@1")
    gt = torch.rand(1, 1, 4, 4) * 5 + 0.5
    assert MultiScaleLoss(ce_weight=2.0)([p], gt)[1] == MultiScaleLoss()([p], gt)[1]


@pytest.mark.parametrize("bad", ["loss.ce_weight=-1", "loss.ce_weight=yes", "loss.ce_weight=.nan"])
def test_config_refuses_a_bad_ce_weight(tmp_path, bad):
    from frsnet.train.config import load_config

    tiny = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"
    with pytest.raises(ValueError, match="loss.ce_weight"):
        load_config(tiny, [f"out_dir={tmp_path}", bad])
    assert load_config(tiny, [f"out_dir={tmp_path}", "loss.ce_weight=0.5"])["loss"]["ce_weight"] == 0.5
    with pytest.raises(ValueError, match="ce_weight"):
        MultiScaleLoss(ce_weight=-0.1)
