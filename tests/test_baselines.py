"""AANet baseline built from FRSNet parts (models/baselines.py)."""
import pytest
import torch

import frsnet
from frsnet.models.baselines import build_aanet
from frsnet.models.frsnet import FRSNet
from frsnet.ops.deform_conv import ModulatedDeformConv2d


def _count(module):
    return sum(p.numel() for p in module.parameters())


def test_aanet_structure_matches_the_paper_baseline():
    model = frsnet.create_model("aanet")
    assert isinstance(model, FRSNet)
    assert model.scales == (3,)
    head = model.heads["3"]
    assert head.num_disp == 64 and head.dims == (64, 32, 16) and head.level_factors == (4, 2, 1)
    assert head.symmetric is False
    # 0 … 63 hypotheses at 1/3: (64 − 1) · 3 px by FRSNet's formula.
    assert model.max_disparity == pytest.approx(189.0)
    assert len(head.aggregation) == 6
    deformable = [any(isinstance(m, ModulatedDeformConv2d) for m in agg.modules()) for agg in head.aggregation]
    assert deformable == [False, False, False, True, True, True]
    # Same extractor and refinement as FRSNet-AA: only the matching part differs.
    ref = frsnet.create_model("frsnet_aa")
    assert _count(model.extractor) == _count(ref.extractor)
    assert _count(model.refinement) == _count(ref.refinement)
    assert type(model.refinement) is type(ref.refinement)


def test_aanet_bad_num_disp():
    with pytest.raises(ValueError, match="multiple of 4"):
        build_aanet(num_disp=30)


def test_aanet_train_outputs_and_tags():
    torch.manual_seed(0)
    model = frsnet.create_model("aanet_tiny").train()
    preds = model(torch.rand(1, 3, 40, 70), torch.rand(1, 3, 40, 70))
    assert [p.tag for p in preds] == ["head@3/l4", "head@3/l2", "head@3", "refine@2", "refine@1"]
    assert [p.factor for p in preds] == [12, 6, 3, 2, 1]
    assert preds[2].kind == "head_final"


def test_single_scale_is_plain_aanet_no_warp():
    """With one scale the loop is extractor → head on *unwarped* right features → refinement."""
    torch.manual_seed(0)
    model = frsnet.create_model("aanet_tiny").eval()
    left, right = torch.rand(1, 3, 96, 96), torch.rand(1, 3, 96, 96)  # already a multiple of pad_multiple
    assert 96 % model.pad_multiple == 0
    with torch.no_grad():
        out = model(left, right)
        lp, rp = (left - model.mean) / model.std, (right - model.mean) / model.std
        feats = model.extractor(torch.cat([lp, rp]))[3]
        disp = model.heads["3"](feats[:1], feats[1:], image=lp)[-1]
        expected = model.refinement(disp.float(), lp, rp)[-1]
    torch.testing.assert_close(out, expected)
    # The head's regression covers 0 … D−1 (non-negative, absolute disparity).
    assert (disp >= 0).all() and (disp <= model.heads["3"].num_disp - 1).all()
