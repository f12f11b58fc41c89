"""Learning-rate schedules (frsnet.train.schedule) against explicit formulas, and the trainer using them."""
import csv
import math
from pathlib import Path

import pytest

from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.schedule import lr_at

TINY = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"


def _reference(step, lr, milestones, gamma, schedule, warmup, total, floor):
    """The schedules written out case by case."""
    if step < warmup:
        ramp = (step + 1) / warmup
    else:
        ramp = 1.0
    if schedule == "step":
        f = 1.0
        for m in milestones:
            if step >= m:
                f *= gamma
        return lr * ramp * f
    if step < warmup:
        return lr * ramp
    frac = (step - warmup) / (total - warmup)
    return lr * floor + lr * (1 - floor) * (1 + math.cos(math.pi * frac)) / 2


@pytest.mark.parametrize("schedule,warmup,floor", [("step", 0, 0.0), ("step", 4, 0.0), ("cosine", 0, 0.0),
                                                   ("cosine", 5, 0.0), ("cosine", 3, 0.1)])
def test_lr_at_matches_the_written_out_schedule(schedule, warmup, floor):
    total, milestones = 40, [10, 25]
    for step in range(total):
        want = _reference(step, 2e-3, milestones, 0.5, schedule, warmup, total, floor)
        got = lr_at(step, 2e-3, milestones, 0.5, schedule=schedule, warmup=warmup, total_steps=total, min_lr=floor)
        assert got == pytest.approx(want, rel=1e-12), step


def test_cosine_shape():
    lrs = [lr_at(s, 1.0, schedule="cosine", warmup=10, total_steps=100) for s in range(100)]
    assert lrs[0] == pytest.approx(0.1) and lrs[9] == 1.0 and lrs[10] == 1.0  # ramp reaches lr, then decays
    assert all(a > b for a, b in zip(lrs[10:], lrs[11:]))                   # strictly falling after warm-up
    assert 0 < lrs[-1] < 1e-3                                                # the last step is small, not zero
    assert lrs[55] == pytest.approx(0.5)                                     # half-way down at the midpoint
    assert lr_at(100, 1.0, schedule="cosine", total_steps=100, min_lr=0.2) == pytest.approx(0.2)


def test_bad_schedule_arguments():
    with pytest.raises(ValueError, match="unknown schedule"):
        lr_at(0, 1e-3, schedule="linear")
    with pytest.raises(ValueError, match="total_steps"):
        lr_at(0, 1e-3, schedule="cosine")


@pytest.mark.parametrize("key,value,match", [("schedule", "exp", "train.schedule"), ("warmup", -1, "train.warmup"),
                                             ("min_lr", 1.5, "train.min_lr")])
def test_config_refuses_bad_values(tmp_path, key, value, match):
    with pytest.raises(ValueError, match=match):
        load_config(TINY, [f"out_dir={tmp_path}", f"train.{key}={value}"])


def test_trainer_follows_the_cosine_schedule(tmp_path):
    cfg = load_config(TINY, [f"out_dir={tmp_path}", "train.steps=5", "train.schedule=cosine", "train.warmup=2",
                             "train.min_lr=0.1", "train.checkpoint_every=100", "val.name=null"])
    T.train(cfg)
    with open(tmp_path / "train.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    got = [float(r["lr"]) for r in rows]
    want = [_reference(s, 1e-3, [], 0.5, "cosine", 2, 5, 0.1) for s in range(5)]
    assert got == pytest.approx(want, rel=1e-6)
