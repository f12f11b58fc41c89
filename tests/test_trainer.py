"""Trainer: the loss goes down, resume after SIGKILL is exact, the guard and the config behave."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from frsnet.train import trainer as T
from frsnet.train.config import load_config

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny_test.yaml"


def _cfg(tmp_path, *overrides):
    return load_config(TINY, [f"out_dir={tmp_path}", *overrides])


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    return env


def test_short_run_lowers_the_loss(tmp_path):
    # a fixed set of 4 pairs seen over and over: the network must fit them
    cfg = _cfg(tmp_path, "train.steps=40", "train.checkpoint_every=100", "data.length=4", "data.mode=layers",
               "val.every=0", "train.lr=2e-3")
    summary = T.train(cfg)
    assert summary["step"] == 40
    losses = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(losses) == 40
    first, last = sum(losses[:8]) / 8, sum(losses[-8:]) / 8
    assert last < 0.8 * first, (first, last)
    # exported weights carry the recipe and the validation metrics
    from frsnet.weights_io import read_metadata
    from frsnet.registry import create_model

    meta = read_metadata(tmp_path / "frsnet_aa_tiny.safetensors")
    assert meta["steps"] == 40 and meta["recipe"]["train"]["steps"] == 40
    assert meta["metrics"]["val"]["epe"] > 0 and meta["data"]["name"] == "synthetic"
    m = create_model("frsnet_aa_tiny", weights=str(tmp_path / "frsnet_aa_tiny.safetensors"))
    assert m.max_disparity > 0
    assert (tmp_path / "best.safetensors").is_file()


def test_sigkill_then_resume_is_exact(tmp_path):
    steps = 10
    # reference: one uninterrupted run
    ref = tmp_path / "ref"
    T.train(_cfg(ref, f"train.steps={steps}", f"debug.checksum_file={ref}/sum.txt"))
    # the same run, killed hard after its first checkpoint appears, then resumed
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "frsnet.cli.main", "train", "--config", str(TINY), f"out_dir={run}",
           f"train.steps={steps}", "train.checkpoint_every=2"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = run / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while not ck.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert ck.exists(), "no checkpoint appeared"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = T.load_checkpoint(ck)["state"]["step"]
    assert 2 <= killed_at < steps
    out = subprocess.run(cmd + ["--resume", f"debug.checksum_file={run}/sum.txt"], env=_env(),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["step"] == steps
    state = T.load_checkpoint(ck)
    assert state["state"]["step"] == steps
    assert not list(ck.parent.glob(".*.tmp"))  # no half-written leftovers
    # bit-identical parameters and the same logged losses as the uninterrupted run
    assert (run / "sum.txt").read_text() == (ref / "sum.txt").read_text()
    r_rows, k_rows = _rows(ref / "train.csv"), _rows(run / "train.csv")
    assert [r["step"] for r in k_rows] == [str(i) for i in range(1, steps + 1)]
    assert [r["loss"] for r in k_rows] == [r["loss"] for r in r_rows]


def test_sigterm_to_the_group_checkpoints_the_step_and_resume_goes_on(tmp_path):
    # a scheduler signals the whole process group (DataLoader worker included): the trainer finishes
    # the step, checkpoints and exports it, exits 143; the same command resumes from that step
    # (bit-exactness of a resume is test_sigkill_then_resume_is_exact's)
    steps = 12
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "frsnet.cli.main", "train", "--config", str(TINY), f"out_dir={run}",
           f"train.steps={steps}", "train.num_workers=1", "train.checkpoint_every=1000"]
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err_file:
        proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=err_file, start_new_session=True)
    log = run / "train.csv"
    deadline = time.time() + 120
    while proc.poll() is None and time.time() < deadline and (not log.exists() or len(_rows(log)) < 3):
        time.sleep(0.05)
    assert proc.poll() is None, f"training ended (rc {proc.returncode}) before it was signalled"
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("training did not stop within 60 s of SIGTERM:\n" + err_path.read_text()[-4000:])
    err = err_path.read_text()
    assert proc.returncode == 143 and err.strip().endswith("frsnet: terminated"), err
    assert "SIGTERM at step" in err and "internal error" not in err, err
    at = T.load_checkpoint(run / "checkpoints" / "last.pt")["state"]["step"]
    assert 3 <= at < steps
    from frsnet.weights_io import read_metadata

    assert read_metadata(run / "frsnet_aa_tiny.safetensors")["steps"] == at  # the weights of that step
    out = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert [int(r["step"]) for r in _rows(log)] == list(range(1, steps + 1))  # no step lost or repeated


def test_nonfinite_guard_skips_then_stops(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = T.MultiScaleLoss.forward

    def flaky(self, preds, gt, valid=None, **kw):
        calls["n"] += 1
        total, parts = real(self, preds, gt, valid, **kw)
        return (total * float("nan") if calls["n"] in (2, 3) or calls["n"] >= 5 else total), parts

    monkeypatch.setattr(T.MultiScaleLoss, "forward", flaky)
    cfg = _cfg(tmp_path, "train.steps=20", "train.max_nonfinite=3", "val.name=null", "train.checkpoint_every=100")
    with pytest.raises(T.TrainingError, match="3 consecutive"):
        T.train(cfg)
    # steps 2, 3 skipped (2 in a row < 3), step 4 fine, then 5, 6, 7 -> stop
    assert calls["n"] == 7


def test_lr_schedule_halves_at_milestones():
    assert [T.lr_at(s, 1e-3, [3, 5], 0.5) for s in (0, 2, 3, 4, 5, 9)] == [1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4, 2.5e-4]


def test_config_yaml_then_overrides(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("base: " + str(TINY) + "\ntrain: {steps: 7, lr: 0.01}\n")
    cfg = load_config(p, ["train.lr=5e-4", "model.overrides.num_disp=4", "loss.weights.refine@1=2.0"])
    assert cfg["train"]["steps"] == 7 and cfg["train"]["lr"] == 5e-4
    assert cfg["model"] == {"name": "frsnet_aa_tiny", "overrides": {"num_disp": 4}}
    assert cfg["loss"]["weights"] == {"refine@1": 2.0}
    with pytest.raises(ValueError, match="unknown config key 'train.stepz'"):
        load_config(p, ["train.stepz=3"])
    with pytest.raises(ValueError, match="positive integer"):
        load_config(p, ["train.batch_size=0"])
    p.write_text("trian: {steps: 3}\n")
    with pytest.raises(ValueError, match="unknown config key 'trian'"):
        load_config(p)


def test_cli_errors(tmp_path, capsys):
    from frsnet.cli.main import main

    assert main(["train", "--config", str(tmp_path / "missing.yaml")]) == 2
    assert "config file not found" in capsys.readouterr().err
    binary = tmp_path / "image.png"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    assert main(["train", "--config", str(binary)]) == 2
    err = capsys.readouterr().err
    assert "image.png: not a text file" in err and err.count("\n") == 1
    assert main(["train", "--config", str(TINY), "train.nope=1"]) == 2
    assert main(["train", "--config", str(TINY), f"out_dir={tmp_path}", "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def test_checkpoint_roundtrip_is_weights_only(tmp_path):
    p = tmp_path / "c.pt"
    T.save_checkpoint(p, {"format": T.CKPT_FORMAT, "rng": T._rng_state(), "x": torch.arange(3)})
    ck = T.load_checkpoint(p)
    assert torch.equal(ck["x"], torch.arange(3))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        T.load_checkpoint(tmp_path / "bad.pt")


def test_pseudo_gt_writes_a_kitti_folder_that_trains(tmp_path):
    import numpy as np
    from PIL import Image

    from frsnet.cli.main import main
    from frsnet.io.png16 import read_disparity_png, write_disparity_png
    from frsnet.registry import create_model
    from frsnet.weights_io import save_weights

    src = tmp_path / "kitti" / "training"
    rng = np.random.default_rng(0)
    for sub in ("image_2", "image_3", "disp_occ_0"):
        (src / sub).mkdir(parents=True)
    for k in range(2):
        name = f"{k:06d}_10.png"
        for sub in ("image_2", "image_3"):
            Image.fromarray(rng.integers(0, 255, (40, 90, 3), dtype=np.uint8)).save(src / sub / name)
        sparse = np.zeros((40, 90), np.float32)
        sparse[30:, ::7] = 5.0
        write_disparity_png(src / "disp_occ_0" / name, sparse)
    w = tmp_path / "teacher.safetensors"
    save_weights(create_model("frsnet_aa_tiny"), w)
    out = tmp_path / "pgt"
    assert main(["pseudo-gt", "--weights", str(w), "--data-root", str(tmp_path / "kitti"), "-o", str(out),
                 "--device", "cpu"]) == 0
    d, valid = read_disparity_png(out / "training" / "disp_occ_0" / "000001_10.png")
    assert d.shape == (40, 90)
    assert (out / "training" / "image_3" / "000001_10.png").is_file()
    from frsnet.data.datasets import KITTIDataset

    item = KITTIDataset(out, year=2015, split="trainval")[0]
    assert item["left"].shape == (3, 40, 90)
    assert main(["pseudo-gt", "--data-root", str(tmp_path / "nope"), "-o", str(out)]) == 2


def test_max_seconds_stops_cleanly_and_resumes(tmp_path, monkeypatch):
    """``train.max_seconds``: checkpoint + export at the budget, then the same command goes on."""
    clock = {"t": 1000.0}

    def fake_time():  # every call advances 1 s: the budget of 5 s runs out after a few steps
        clock["t"] += 1.0
        return clock["t"]

    monkeypatch.setattr(T.time, "time", fake_time)
    cfg = _cfg(tmp_path, "train.steps=50", "train.checkpoint_every=100", "data.length=8", "val.every=0",
               "train.max_seconds=5", "resume=auto")
    summary = T.train(cfg)
    assert summary["stopped_early"] and 0 < summary["step"] < 50
    assert (tmp_path / "checkpoints" / "last.pt").is_file()
    assert (tmp_path / "frsnet_aa_tiny.safetensors").is_file()
    first = summary["step"]
    summary = T.train(_cfg(tmp_path, "train.steps=50", "train.checkpoint_every=100", "data.length=8",
                           "val.every=0", "train.max_seconds=5", "resume=auto"))
    assert summary["step"] > first  # resumed from the checkpoint, not from 0


@pytest.mark.parametrize("bad", ["train.lr=.nan", "train.lr=-1", "train.lr=.inf", "train.gamma=0",
                                 "train.max_seconds=0", "train.max_seconds=.nan"])
def test_non_finite_or_non_positive_numbers_are_refused(tmp_path, bad):
    with pytest.raises(ValueError, match=bad.split("=")[0]):
        _cfg(tmp_path, bad)


def test_a_pickle_checkpoint_is_refused_without_torch_advice(tmp_path):
    import collections
    import pickle

    p = tmp_path / "evil.pt"
    with open(p, "wb") as f:  # an arbitrary class in the pickle: weights_only refuses it
        pickle.dump({"format": T.CKPT_FORMAT, "x": collections.Counter("ab")}, f)
    with pytest.raises(ValueError) as info:
        T.load_checkpoint(p)
    msg = str(info.value)
    assert "not a readable frsnet checkpoint" in msg and "weights_only=False" not in msg


def test_accumulated_micro_batches_step_like_one_large_batch(tmp_path):
    # dense ground truth (every pixel valid) and frozen BatchNorm: the pooled loss over 4 pairs is the mean
    # of the two 2-pair losses, so batch 2 x accumulate 2 must follow batch 4 x accumulate 1 step for step
    from safetensors.torch import load_file

    from frsnet.registry import create_model
    from frsnet.weights_io import save_weights

    torch.manual_seed(11)
    init = tmp_path / "init.safetensors"
    save_weights(create_model("frsnet_aa_tiny"), init, dtype=None)
    common = ["train.steps=3", "train.freeze_bn=true", f"init_weights={init}", "val.name=null", "val.every=0",
              "export.dtype=float32", "train.checkpoint_every=100", "train.grad_clip=0"]
    runs = {"large": ["train.batch_size=4"], "accum": ["train.batch_size=2", "train.accumulate=2"],
            "small": ["train.batch_size=2"]}
    w = {}
    for name, extra in runs.items():
        summary = T.train(_cfg(tmp_path / name, *common, *extra))
        assert summary["step"] == 3
        w[name] = load_file(str(tmp_path / name / "frsnet_aa_tiny.safetensors"))
    w0 = load_file(str(init))
    keys = [k for k in w0 if w0[k].is_floating_point() and "running" not in k]

    def moved(a):  # the parameter change of a run, flattened
        return torch.cat([(w[a][k].float() - w0[k].float()).flatten() for k in keys])

    large, accum, small = moved("large"), moved("accum"), moved("small")
    assert large.norm() > 0
    gap = (accum - large).norm() / large.norm()
    control = (small - large).norm() / large.norm()  # other pairs per step: what a wrong accumulation looks like
    assert gap < 1e-3 and control > 0.1, (gap, control)
    rows = _rows(tmp_path / "accum" / "train.csv")
    assert [r["step"] for r in rows] == ["1", "2", "3"]
    with pytest.raises(ValueError, match="train.accumulate"):
        _cfg(tmp_path, "train.accumulate=0")


def test_trainable_prefixes_train_only_those_parameters(tmp_path):
    from safetensors.torch import load_file

    # start from a few ordinary steps: at random init the heads' maps are all 0, where the refinement's
    # relu(disp + residual) passes no gradient at all
    T.train(_cfg(tmp_path / "warm", "train.steps=3", "val.every=0"))
    start = tmp_path / "warm" / "frsnet_aa_tiny.safetensors"
    T.train(_cfg(tmp_path / "run", "train.steps=3", f"init_weights={start}", "train.trainable=[refinement]",
                 "train.freeze_bn=true", "val.every=0"))
    before, after = load_file(str(start)), load_file(str(tmp_path / "run" / "frsnet_aa_tiny.safetensors"))
    moved = {k for k in before if before[k].is_floating_point()
             and not torch.equal(before[k].to(after[k].dtype), after[k])}
    assert moved and all(k.startswith("refinement.") for k in moved), sorted(moved)[:5]
    assert any(k.startswith("refinement.") and k.endswith("weight") for k in moved)


def test_param_groups_split_by_prefix():
    from frsnet.train.trainable import param_groups

    m = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Linear(2, 3))
    groups = param_groups(m, 1e-4, {"1.weight": 5, "1.": 10})  # the first matching prefix wins
    by_mult = {g["lr_mult"]: g for g in groups}
    assert sorted(by_mult) == [1.0, 5.0, 10.0]
    assert by_mult[10.0]["lr"] == pytest.approx(1e-3)
    assert [id(p) for p in by_mult[5.0]["params"]] == [id(m[1].weight)]
    assert [id(p) for p in by_mult[10.0]["params"]] == [id(m[1].bias)]
    assert {id(p) for p in by_mult[1.0]["params"]} == {id(m[0].weight), id(m[0].bias)}
    assert len(param_groups(m, 1e-4, None)) == 1
    with pytest.raises(ValueError, match="match no parameter"):
        param_groups(m, 1e-4, {"2.": 3})


def test_a_key_with_a_wildcard_is_a_pattern_on_the_whole_name():
    from frsnet.train.trainable import matches, param_groups, select_trainable

    # against an explicit reading of the rule: a key with * ? [ is a shell pattern, any other a prefix
    names = ["heads.0.agg.offset_mask.weight", "heads.0.agg.weight", "refinement.offset_mask.bias", "offset_mask.x"]
    assert [matches(n, "*offset_mask*") for n in names] == [True, False, True, True]
    assert [matches(n, "heads.?.agg.weight") for n in names] == [False, True, False, False]
    assert [matches(n, "heads.") for n in names] == [True, True, False, False]
    assert [matches(n, "offset_mask") for n in names] == [False, False, False, True]  # a prefix, not a part
    m = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Sequential(torch.nn.Linear(2, 2)))
    groups = {g["lr_mult"]: g["params"] for g in param_groups(m, 1e-4, {"*.bias": 3})}
    assert [id(p) for p in groups[3.0]] == [id(m[0].bias), id(m[1][0].bias)]
    assert select_trainable(m, ["*.weight"]) == 2 and not m[0].bias.requires_grad and m[1][0].weight.requires_grad
    with pytest.raises(ValueError, match="match no parameter"):
        param_groups(m, 1e-4, {"*offset*": 3})


def test_lr_mult_scales_the_steps_of_its_prefix(tmp_path):
    """Adam moves each parameter by about its lr: 1000x on the refinement, 1x elsewhere."""
    from safetensors.torch import load_file

    T.train(_cfg(tmp_path / "warm", "train.steps=3", "val.every=0"))
    start = tmp_path / "warm" / "frsnet_aa_tiny.safetensors"
    T.train(_cfg(tmp_path / "run", "train.steps=3", f"init_weights={start}", "train.lr=1.0e-6",
                 "train.lr_mult={refinement.: 1000}", "train.freeze_bn=true", "val.every=0"))
    before, after = load_file(str(start)), load_file(str(tmp_path / "run" / "frsnet_aa_tiny.safetensors"))

    def moved(prefix_is_refinement):
        d = [(after[k].float() - before[k].float()).abs().mean() for k in before
             if before[k].is_floating_point() and k.endswith("weight") and "bn" not in k
             and k.startswith("refinement.") == prefix_is_refinement]
        return float(torch.stack(d).mean())

    assert moved(True) > 50 * moved(False) > 0
    for bad in ("train.lr_mult={refinement.: 0}", "train.lr_mult=[refinement]"):
        with pytest.raises(ValueError, match="train.lr_mult"):
            _cfg(tmp_path, bad)


@pytest.mark.parametrize("bad", ["train.trainable=[]", "train.trainable=refinement", "train.trainable=[nothing]"])
def test_trainable_refuses_what_matches_nothing(tmp_path, bad):
    with pytest.raises(ValueError, match="train.trainable"):
        T.train(_cfg(tmp_path, "train.steps=1", bad, "val.every=0"))


def test_channels_last_gives_the_same_gradients_and_losses_and_resumes_exactly(tmp_path, monkeypatch):
    """``train.channels_last``: one batch's loss as in the plain layout (1e-6 relative) and its gradients
    within 1e-3 of their norm (measured 3e-4: float rounding through train-mode BatchNorm; the same pairs
    rolled by 8 px give gradients 29 % apart); a short run logs the same losses (1e-6 on the first
    step, from the same weights; 1e-3 on the later ones, which Adam's normalised steps make carry the
    rounding on); and a run stopped at its time budget and resumed ends bit-identical to an
    uninterrupted run in that layout."""
    import copy

    from frsnet.data.synthetic import SyntheticStereoDataset
    from frsnet.registry import create_model
    from frsnet.train.loss import MultiScaleLoss
    from frsnet.weights_io import save_weights

    torch.manual_seed(5)
    net = create_model("frsnet_aa_tiny").train()
    items = [SyntheticStereoDataset((48, 96), length=2, seed=3, mode="layers", max_disp=24)[i] for i in range(2)]
    batch = {k: torch.stack([torch.as_tensor(it[k]) for it in items]) for k in ("left", "right", "disp", "valid")}
    loss_fn = MultiScaleLoss({}, max_disp=float(net.max_disparity))
    init = tmp_path / "init.safetensors"
    save_weights(net, init, dtype=None)

    def loss_and_grads(model, fmt, shift=0):
        model.zero_grad(set_to_none=True)
        b = {k: v.roll(shift, dims=-1) for k, v in batch.items()}  # shift > 0: the control, other pixels
        left, right = (b[k].contiguous(memory_format=fmt) for k in ("left", "right"))
        loss, _ = loss_fn(model(left, right), b["disp"], b["valid"])
        loss.backward()
        return loss.item(), {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}

    loss0, g0 = loss_and_grads(net, torch.contiguous_format)
    loss1, g1 = loss_and_grads(copy.deepcopy(net).to(memory_format=torch.channels_last), torch.channels_last)
    _, g2 = loss_and_grads(net, torch.contiguous_format, shift=8)
    assert abs(loss1 - loss0) <= 1e-6 * abs(loss0) and g0.keys() == g1.keys() == g2.keys()
    flat0, flat1, flat2 = (torch.cat([g[k].flatten() for k in g0]) for g in (g0, g1, g2))
    gap, control = ((f - flat0).norm() / flat0.norm() for f in (flat1, flat2))
    assert gap <= 1e-3 and control > 0.1, (gap, control)
    # the trainer's switch
    common = ["train.steps=4", f"init_weights={init}", "val.every=0", "export.dtype=float32",
              "train.checkpoint_every=100"]
    losses = {}
    for name, extra in {"plain": [], "nhwc": ["train.channels_last=true"]}.items():
        T.train(_cfg(tmp_path / name, *common, *extra, f"debug.checksum_file={tmp_path / name}/sum.txt"))
        losses[name] = [float(r["loss"]) for r in _rows(tmp_path / name / "train.csv")]
    assert len(losses["plain"]) == 4
    assert abs(losses["plain"][0] - losses["nhwc"][0]) <= 1e-6 * losses["plain"][0]
    for a, b in zip(losses["plain"], losses["nhwc"]):
        assert abs(a - b) <= 1e-3 * abs(a), (losses["plain"], losses["nhwc"])
    # stopped by the budget after a step or two, then the same command goes on to step 4
    clock = {"t": 1000.0}

    def fake_time():
        clock["t"] += 1.0
        return clock["t"]

    run = tmp_path / "resumed"
    args = [*common, "train.channels_last=true", "resume=auto", f"debug.checksum_file={run}/sum.txt"]
    with monkeypatch.context() as mp:
        mp.setattr(T.time, "time", fake_time)
        first = T.train(_cfg(run, *args, "train.max_seconds=4"))
    assert first["stopped_early"] and first["step"] < 4
    assert T.train(_cfg(run, *args))["step"] == 4
    assert (run / "sum.txt").read_text() == (tmp_path / "nhwc" / "sum.txt").read_text()
    with pytest.raises(ValueError, match="train.channels_last"):
        _cfg(tmp_path, "train.channels_last=1")


def test_auto_precision_is_bf16_only_on_a_cpu_with_bf16_arithmetic(monkeypatch):
    from frsnet.train import trainer as tr

    cpu = torch.device("cpu")
    monkeypatch.setattr(tr, "cpu_has_bf16", lambda: True)
    assert tr.resolve_precision("auto", cpu) is torch.bfloat16
    monkeypatch.setattr(tr, "cpu_has_bf16", lambda: False)
    assert tr.resolve_precision("auto", cpu) is None
    assert tr.resolve_precision("bf16", cpu) is torch.bfloat16 and tr.resolve_precision("fp32", cpu) is None
    assert tr.resolve_precision("auto", torch.device("cuda")) is torch.float16
    with pytest.raises(ValueError, match="CUDA"):
        tr.resolve_precision("fp16", cpu)
    monkeypatch.undo()
    assert isinstance(tr.cpu_has_bf16(), bool)


def test_fused_adam_steps_like_the_loop_and_is_the_cpu_default(tmp_path):
    """train.adam: auto builds torch's fused Adam on the CPU (one kernel for all tensors), which must move
    the weights as the per-tensor loop does, up to float rounding: over several steps on the same gradients,
    and through the trainer for one step. (Through the trainer for three steps the two differ by 0.9 % on an
    AVX2 CPU, most in the deformable convolutions' offset layers: the first update's 2e-7 rounding difference
    is amplified by the next gradients, as any rounding change would be; loop against loop is bit-exact.)"""
    from safetensors.torch import load_file

    from frsnet.registry import create_model
    from frsnet.weights_io import save_weights

    assert T.adam_impl("auto", torch.device("cpu")) == {"fused": True}
    assert T.adam_impl("loop", torch.device("cpu")) == {"foreach": False}
    with pytest.raises(ValueError, match="train.adam"):
        T.adam_impl("fast", torch.device("cpu"))
    g = torch.Generator().manual_seed(11)
    fused = [torch.randn(s, generator=g).requires_grad_() for s in (7, (3, 5), (2, 2, 3))]
    params = {"fused": fused, "loop": [p.detach().clone().requires_grad_() for p in fused]}
    opts = {n: torch.optim.Adam(params[n], lr=1e-2, betas=(0.9, 0.99), weight_decay=1e-4,
                                **T.adam_impl("auto" if n == "fused" else "loop", torch.device("cpu")))
            for n in params}
    for step in range(6):
        grads = [torch.randn(p.shape, generator=g) * 10.0 ** -step for p in params["fused"]]
        for n in params:
            for p, gr in zip(params[n], grads):
                p.grad = gr.clone()
            opts[n].step()
    for a, b in zip(params["fused"], params["loop"]):
        torch.testing.assert_close(a.detach(), b.detach(), atol=1e-6, rtol=1e-6)
    torch.manual_seed(12)
    init = tmp_path / "init.safetensors"
    save_weights(create_model("frsnet_aa_tiny"), init, dtype=None)
    common = ["train.steps=1", f"init_weights={init}", "val.name=null", "val.every=0", "export.dtype=float32",
              "train.checkpoint_every=100", "train.precision=fp32"]
    w = {}
    for name in ("auto", "loop"):
        assert T.train(_cfg(tmp_path / name, *common, f"train.adam={name}"))["step"] == 1
        w[name] = load_file(str(tmp_path / name / "frsnet_aa_tiny.safetensors"))
    w0 = load_file(str(init))
    keys = [k for k in w0 if w0[k].is_floating_point() and "running" not in k]
    moved = {n: torch.cat([(w[n][k] - w0[k]).flatten() for k in keys]) for n in w}
    assert moved["loop"].norm() > 0
    assert float((moved["auto"] - moved["loop"]).norm() / moved["loop"].norm()) < 1e-5
