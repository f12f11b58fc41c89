"""Seeded training: corrupted ground-truth seeds, and the trainer starting batches from them."""
import pytest
import torch

from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.loss import MultiScaleLoss
from frsnet.train.seeding import corrupt_seed

from test_trainer import TINY, _rows


def _gt(b=2, h=48, w=64):
    x = torch.linspace(0, 30, w).view(1, 1, 1, w).expand(b, 1, h, w).clone()
    x[:, :, 10:30, 20:40] = 50.0  # a box with sharp edges
    return x


def test_no_corruption_gives_the_ground_truth_with_holes_filled():
    gt = _gt()
    valid = torch.ones_like(gt, dtype=torch.bool)
    valid[0, 0, :5] = False
    g = torch.Generator().manual_seed(0)
    out = corrupt_seed(gt, valid, g, 192.0, max_down=1, scale_error=0.0, noise_px=0.0, outliers=0.0, holes=0)
    assert torch.allclose(out[valid], gt[valid])
    mean = gt[0][valid[0]].mean()
    assert torch.allclose(out[0, 0, :5], mean.expand(5, 64))  # no GT: the sample's mean valid disparity
    assert torch.equal(out[1], gt[1])


def test_corruption_is_bounded_reproducible_and_spoils():
    gt = _gt(b=4)
    kw = dict(max_down=4, scale_error=0.1, noise_px=3.0, outliers=0.2, holes=3)
    a = corrupt_seed(gt, None, torch.Generator().manual_seed(7), 60.0, **kw)
    b = corrupt_seed(gt, None, torch.Generator().manual_seed(7), 60.0, **kw)
    c = corrupt_seed(gt, None, torch.Generator().manual_seed(8), 60.0, **kw)
    assert a.shape == gt.shape and torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.min()) >= 0.0 and float(a.max()) <= 60.0
    err = (a - gt).abs()
    assert float(err.mean()) > 0.5  # spoiled
    assert float((err < 5).float().mean()) > 0.4  # but still a prior: most pixels near the truth


def test_outlier_fraction_is_bounded():
    gt = torch.full((8, 1, 64, 64), 20.0)
    out = corrupt_seed(gt, None, torch.Generator().manual_seed(1), 100.0, max_down=1, scale_error=0.0,
                       noise_px=0.0, outliers=0.1, holes=0)
    changed = (out != 20.0).float().flatten(1).mean(1)
    assert float(changed.max()) <= 0.13 and float(changed.mean()) > 0.01


def test_loss_ignores_overrides_of_skipped_heads_only_when_allowed():
    from frsnet.models.frsnet import Prediction

    preds = [Prediction(torch.zeros(1, 1, 8, 8), 1, "refine", "refine@1")]
    loss = MultiScaleLoss({"head@24": 0.5})
    with pytest.raises(ValueError, match="unknown prediction 'head@24'"):
        loss(preds, torch.ones(1, 1, 8, 8))
    total, parts = loss(preds, torch.ones(1, 1, 8, 8), allow_missing=True)
    assert set(parts) == {"refine@1"} and float(total) > 0


def test_trainer_runs_seeded_batches(tmp_path, monkeypatch):
    import frsnet.train.seeding as S

    calls = []
    real = S.corrupt_seed

    def spy(*a, **k):
        out = real(*a, **k)
        calls.append(tuple(out.shape))
        return out

    monkeypatch.setattr(S, "corrupt_seed", spy)
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=6", "train.checkpoint_every=100", "data.length=8",
                             "val.every=0", "seeding.prob=0.5", "loss.weights.head@24=0.5"])
    summary = T.train(cfg)
    assert summary["step"] == 6
    losses = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(losses) == 6 and all(torch.isfinite(torch.tensor(losses)))
    assert 0 < len(calls) < 6  # about half the batches were seeded


@pytest.mark.parametrize("bad", ["seeding.prob=1.5", "seeding.prob=-0.1", "seeding.max_down=0",
                                 "seeding.noise_px=-1", "seeding.outliers=2", "seeding.init_scale=0",
                                 "seeding.colour=1"])
def test_bad_seeding_config_is_refused(tmp_path, bad):
    with pytest.raises(ValueError, match="seeding"):
        load_config(TINY, [f"out_dir={tmp_path}", bad])


def test_seeding_at_a_scale_the_model_lacks_is_refused(tmp_path):
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=1", "val.every=0", "seeding.prob=1",
                             "seeding.init_scale=5"])
    with pytest.raises(ValueError, match="seeding.init_scale must be one of the iCFR scales"):
        T.train(cfg)
