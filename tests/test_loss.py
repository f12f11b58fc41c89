import math

import pytest
import torch

from frsnet.models.frsnet import Prediction
from frsnet.train.loss import (
    MultiScaleLoss,
    default_weight,
    prediction_weights,
    resize_ground_truth,
    smooth_l1,
    valid_mask,
)


def _ref_resize(gt, mask, f, mode):
    """Explicit loops over cells: the obviously-correct version of resize_ground_truth."""
    b, _, h, w = gt.shape
    hs, ws = -(-h // f), -(-w // f)
    out = torch.zeros(b, 1, hs, ws)
    om = torch.zeros(b, 1, hs, ws, dtype=torch.bool)
    for n in range(b):
        for i in range(hs):
            for j in range(ws):
                y0, y1 = i * f, min((i + 1) * f, h)
                x0, x1 = j * f, min((j + 1) * f, w)
                if mode == "nearest":
                    y, x = (y0 + y1 - 1) // 2, (x0 + x1 - 1) // 2
                    if mask[n, 0, y, x]:
                        out[n, 0, i, j] = gt[n, 0, y, x] / f
                        om[n, 0, i, j] = True
                else:
                    vals = [float(gt[n, 0, y, x]) for y in range(y0, y1) for x in range(x0, x1) if mask[n, 0, y, x]]
                    if vals:
                        out[n, 0, i, j] = sum(vals) / len(vals) / f
                        om[n, 0, i, j] = True
    return out, om


def test_smooth_l1_hand_values():
    x = torch.tensor([0.0, 0.5, -0.5, 1.0, 2.5, -3.0])
    expected = torch.tensor([0.0, 0.125, 0.125, 0.5, 2.0, 2.5])
    assert torch.allclose(smooth_l1(x), expected)


def _ref_huber(x: float, beta: float) -> float:
    """The textbook Huber form, one value at a time (beta = 0: plain L1)."""
    if beta > 0 and abs(x) < beta:
        return 0.5 * x * x / beta
    return abs(x) - 0.5 * beta


@pytest.mark.parametrize("beta", [0.0, 0.25, 1.0, 2.0])
def test_smooth_l1_beta_matches_reference(beta):
    x = torch.randn(200) * 3
    ref = torch.tensor([_ref_huber(float(v), beta) for v in x])
    assert torch.allclose(smooth_l1(x, beta), ref, atol=1e-6)


def test_loss_beta_moves_the_transition():
    gt = torch.full((1, 1, 2, 2), 4.0)
    pred = Prediction(torch.tensor([[4.5, 4.0], [3.0, 4.0]]).view(1, 1, 2, 2), 1, "refine", "refine@1")
    _, p1 = MultiScaleLoss(gt_resize="area")([pred], gt)
    _, p0 = MultiScaleLoss(gt_resize="area", beta=0.0)([pred], gt)
    assert p1["refine@1"] == pytest.approx((0.125 + 0.5) / 4)  # both errors on the quadratic branch
    assert p0["refine@1"] == pytest.approx((0.5 + 1.0) / 4)  # L1
    with pytest.raises(ValueError, match="beta"):
        MultiScaleLoss(beta=-1.0)


@pytest.mark.parametrize("mode", ["nearest", "area"])
@pytest.mark.parametrize("f", [1, 2, 3, 4])
def test_resize_matches_loop_reference(mode, f):
    g = torch.Generator().manual_seed(100 + f)
    gt = torch.rand(2, 1, 7, 10, generator=g) * 50
    mask = torch.rand(2, 1, 7, 10, generator=g) > 0.4
    out, om = resize_ground_truth(gt, mask, f, mode)
    ref, rm = _ref_resize(gt, mask, f, mode)
    assert out.shape == (2, 1, math.ceil(7 / f), math.ceil(10 / f))
    assert torch.equal(om, rm)
    assert torch.allclose(out, ref, atol=1e-5)


def test_resize_hand_values():
    gt = torch.tensor([[4.0, 8.0, 6.0], [0.0, 12.0, 6.0]]).view(1, 1, 2, 3)
    mask = gt > 0
    # area, f=2: cell (0,0) = mean(4, 8, 12) / 2 = 4; cell (0,1) (partial, column 2) = mean(6, 6) / 2 = 3
    g, m = resize_ground_truth(gt, mask, 2, "area")
    assert torch.allclose(g, torch.tensor([[[[4.0, 3.0]]]]))
    assert m.all()
    # nearest, f=2: cell (0,0) centre pixel (0, 0) = 4 -> 2; cell (0,1) covers column 2 only -> (0, 2) = 6 -> 3
    g, m = resize_ground_truth(gt, mask, 2, "nearest")
    assert torch.allclose(g, torch.tensor([[[[2.0, 3.0]]]]))
    # nearest keeps an invalid centre invalid instead of borrowing a neighbour
    mask2 = mask.clone()
    mask2[0, 0, 0, 0] = False
    g, m = resize_ground_truth(gt, mask2, 2, "nearest")
    assert m.tolist() == [[[[False, True]]]]


def test_valid_mask_bounds():
    gt = torch.tensor([0.0, 1.0, 191.9, 192.0, 300.0, float("nan"), 5.0]).view(1, 1, 1, 7)
    valid = torch.tensor([True] * 6 + [False]).view(1, 1, 1, 7)
    m = valid_mask(gt, valid, 192.0)
    assert m.flatten().tolist() == [False, True, True, False, False, False, False]


def test_loss_hand_computed_with_masking_and_scales():
    # full-res GT 2x4, one pixel invalid (value 0) and one beyond max_disp
    gt = torch.tensor([[2.0, 2.0, 4.0, 4.0], [2.0, 0.0, 4.0, 100.0]]).view(1, 1, 2, 4)
    full = Prediction(torch.tensor([[2.5, 0.0, 4.0, 7.0], [2.0, 9.0, 4.0, 0.0]]).view(1, 1, 2, 4), 1, "refine",
                      "refine@1")
    half = Prediction(torch.tensor([[1.0, 4.0]]).view(1, 1, 1, 2), 2, "refine", "refine@2")
    loss = MultiScaleLoss(max_disp=50.0, gt_resize="area")
    total, parts = loss([half, full], gt)
    # full: valid pixels (0,0) err .5 -> .125; (0,1) err 2 -> 1.5; (0,2) 0; (0,3) err 3 -> 2.5; (1,0) 0; (1,2) 0
    full_expected = (0.125 + 1.5 + 2.5) / 6
    # half: cell 0 = mean(2, 2, 2) / 2 = 1 -> err 0; cell 1 = mean(4, 4, 4) / 2 = 2 -> err 2 -> 1.5
    half_expected = (0.0 + 1.5) / 2
    assert parts["refine@1"] == pytest.approx(full_expected)
    assert parts["refine@2"] == pytest.approx(half_expected)
    assert float(total) == pytest.approx(1.0 * full_expected + 0.8 * half_expected)
    # the invalid pixel's huge error (9 px) and the out-of-range GT never enter


def test_no_valid_pixels_gives_zero_with_gradient():
    d = torch.ones(1, 1, 2, 2, requires_grad=True)
    total, _ = MultiScaleLoss()([Prediction(d, 1, "refine", "refine@1")], torch.zeros(1, 1, 2, 2))
    total.backward()
    assert float(total.detach()) == 0.0 and d.grad is not None


def test_default_weights_follow_paper():
    tags = [("head@24/l4", "head", 96), ("head@24", "head", 24), ("head@3/l4", "head", 12),
            ("head@3/l2", "head", 6), ("head@3", "head_final", 3), ("refine@2", "refine", 2),
            ("refine@1", "refine", 1)]
    preds = [Prediction(torch.zeros(1), f, k, t) for t, k, f in tags]
    w = prediction_weights(preds)
    assert [w["head@3/l4"], w["head@3/l2"], w["head@3"], w["refine@1"]] == pytest.approx([0.2, 0.4, 0.6, 1.0])
    assert w["refine@2"] == pytest.approx(0.8)
    assert w["head@24"] == pytest.approx(0.1) and w["head@24/l4"] == pytest.approx(0.05)
    w2 = prediction_weights(preds, {"head@24": 0.0})
    assert w2["head@24"] == 0.0
    with pytest.raises(ValueError, match="unknown prediction"):
        prediction_weights(preds, {"head@7": 1.0})
    assert default_weight("upsample@1", "refine", 1, 3) == 1.0


def test_loss_on_real_model_outputs_backward():
    from frsnet.registry import create_model

    m = create_model("frsnet_aa_tiny").train()
    left, right = torch.rand(2, 3, 48, 96), torch.rand(2, 3, 48, 96)
    preds = m(left, right)
    gt = torch.rand(2, 1, 48, 96) * 20 + 1
    total, parts = MultiScaleLoss(max_disp=m.max_disparity)(preds, gt)
    assert set(parts) == {p.tag for p in preds}
    assert torch.isfinite(total)
    total.backward()
    assert all(p.grad is not None for p in m.parameters() if p.requires_grad)


def test_bad_inputs():
    with pytest.raises(ValueError):
        MultiScaleLoss(gt_resize="bicubic")
    with pytest.raises(ValueError):
        resize_ground_truth(torch.zeros(1, 1, 4, 4), torch.ones(1, 1, 4, 4, dtype=torch.bool), 1.5)
    with pytest.raises(ValueError, match="expected"):
        MultiScaleLoss()([Prediction(torch.zeros(1, 1, 3, 3), 2, "refine", "refine@2")], torch.ones(1, 1, 4, 4))


@pytest.mark.parametrize("bad", ["loss.beta=-0.5", "loss.beta=.nan", "loss.beta=yes"])
def test_config_refuses_a_bad_beta(tmp_path, bad):
    from pathlib import Path

    from frsnet.train.config import load_config

    tiny = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"
    with pytest.raises(ValueError, match="loss.beta"):
        load_config(tiny, [f"out_dir={tmp_path}", bad])
    assert load_config(tiny, [f"out_dir={tmp_path}", "loss.beta=0.25"])["loss"]["beta"] == 0.25


def _ref_edge_weights(gt, mask, extra, radius, jump=2.0):
    """Explicit loops: a pixel is an edge pixel if it and its right or lower (or left or upper)
    neighbour are valid and differ by more than ``jump``; weights 1 + extra within ``radius`` (square)."""
    b, _, h, w = gt.shape
    edge = torch.zeros(b, 1, h, w, dtype=torch.bool)
    for n in range(b):
        for y in range(h):
            for x in range(w):
                for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                    yy, xx = y + dy, x + dx
                    if 0 <= yy < h and 0 <= xx < w and mask[n, 0, y, x] and mask[n, 0, yy, xx] \
                            and abs(float(gt[n, 0, y, x] - gt[n, 0, yy, xx])) > jump:
                        edge[n, 0, y, x] = True
    out = torch.ones(b, 1, h, w)
    for n in range(b):
        for y in range(h):
            for x in range(w):
                ys, xs = slice(max(0, y - radius), y + radius + 1), slice(max(0, x - radius), x + radius + 1)
                if edge[n, 0, ys, xs].any():
                    out[n, 0, y, x] = 1 + extra
    return out


@pytest.mark.parametrize("radius", [0, 1, 3])
def test_edge_weights_match_loop_reference(radius):
    from frsnet.train.loss import edge_weights

    torch.manual_seed(radius)
    gt = torch.randint(0, 4, (2, 1, 9, 11)).float() * 3  # steps of 3 px: many edges
    mask = torch.rand(2, 1, 9, 11) > 0.2
    got = edge_weights(gt, mask, 2.5, radius)
    assert torch.equal(got, _ref_edge_weights(gt, mask, 2.5, radius))


def test_edge_weighted_loss_is_a_weighted_mean_per_prediction():
    """Loop reference: each prediction's term is sum(w l) / sum(w) over its valid cells, a cell weighing
    as its most-weighted pixel; edge_weight 0 is exactly the plain loss."""
    torch.manual_seed(0)
    gt = torch.zeros(1, 1, 8, 12)
    gt[..., 6:] = 20.0  # one vertical depth edge between columns 5 and 6
    gt += torch.rand_like(gt)
    preds = [Prediction(torch.rand(1, 1, 8, 12) * 20, 1, "refine", "refine@1"),
             Prediction(torch.rand(1, 1, 4, 6) * 10, 2, "refine", "refine@2"),
             Prediction(torch.rand(1, 1, 3, 4) * 7, 3, "head_final", "head@3")]
    plain_total, plain = MultiScaleLoss(gt_resize="area")(preds, gt)
    zero_total, zero = MultiScaleLoss(gt_resize="area", edge_weight=0.0)(preds, gt)
    assert zero == plain and float(zero_total) == float(plain_total)
    total, parts = MultiScaleLoss(gt_resize="area", edge_weight=3.0, edge_radius=2)(preds, gt)
    wfull = _ref_edge_weights(gt, torch.ones_like(gt, dtype=torch.bool), 3.0, 2)
    assert wfull[0, 0, 0, 3] == wfull[0, 0, 0, 8] == 4.0 and wfull[0, 0, 0, 2] == wfull[0, 0, 0, 9] == 1.0
    for p in preds:
        f = p.factor
        g, m = resize_ground_truth(gt, torch.ones_like(gt, dtype=torch.bool), f, "area")
        num = den = 0.0
        for i in range(g.shape[-2]):
            for j in range(g.shape[-1]):
                if m[0, 0, i, j]:
                    wc = float(wfull[0, 0, i * f:(i + 1) * f, j * f:(j + 1) * f].max())
                    num += wc * float(smooth_l1(p.disp[0, 0, i, j] - g[0, 0, i, j]))
                    den += wc
        assert parts[p.tag] == pytest.approx(num / den, rel=1e-5)
        assert parts[p.tag] != pytest.approx(plain[p.tag], rel=1e-3)  # the weighting does something


@pytest.mark.parametrize("bad", ["loss.edge_weight=-1", "loss.edge_weight=yes", "loss.edge_radius=1.5",
                                 "loss.edge_radius=-2"])
def test_config_refuses_bad_edge_weighting(tmp_path, bad):
    from pathlib import Path

    from frsnet.train.config import load_config

    tiny = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"
    with pytest.raises(ValueError, match=bad.split("=")[0]):
        load_config(tiny, [f"out_dir={tmp_path}", bad])
    cfg = load_config(tiny, [f"out_dir={tmp_path}", "loss.edge_weight=2", "loss.edge_radius=4"])
    assert cfg["loss"]["edge_weight"] == 2 and cfg["loss"]["edge_radius"] == 4
