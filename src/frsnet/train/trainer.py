"""The training loop: data, optimiser, mixed precision, checkpoints, resume, validation, export.

Entry point :func:`train(cfg)` takes a resolved config (:mod:`frsnet.train.config`). Everything a run
produces lives in ``cfg["out_dir"]`` (the logs and weight exports are written by :mod:`frsnet.train.outputs`)::

    checkpoints/last.pt, checkpoints/step_00001000.pt   resumable state (rank 0 writes)
    train.csv, val.csv                                   logs (one row per log step / validation)
    val_real.csv                                         real pairs (``val_real``), one row per group
    tb/                                                  TensorBoard events (if installed)
    <model>.safetensors                                  fp16 weights + metadata, latest export
    best.safetensors                                     the weights with the lowest validation EPE
    <model>_step<N>.safetensors                          one per validation (export.snapshots)
    <model>_ema[_step<N>].safetensors                    the weight EMA's, the same way (train.ema > 0)
    config.yaml                                          the resolved config

Resume is exact: a checkpoint holds the model, the optimiser, the grad scaler, the weight EMA, the RNG states of
torch / numpy / python, the step, the epoch and the position inside the epoch; the sampler
(:class:`~frsnet.train.distributed.ResumableSampler`) restarts at that sample, and augmentation is
seeded per ``(seed, epoch, index)`` so a resumed run sees the very same batches.
Checkpoints are ``torch.save`` files read back with ``torch.load(weights_only=True)`` — only ever
files this program wrote; weights for users are safetensors.
"""
from __future__ import annotations

import contextlib
import json
import math
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..cpu import cpu_has_bf16  # noqa: F401 (API: trainer.cpu_has_bf16; resolve_precision looks it up here)
from . import distributed as D
from .batchnorm import freeze_batchnorm, recalibrated_copy, recalibration_loader
from .checkpoint import (CKPT_FORMAT, _rng_state, _set_rng_state, load_checkpoint,  # noqa: F401 (API)
                         param_checksum, save_checkpoint)
from .data import Augmented, batch_crop, build_data, collate, describe_data, synthetic_sources  # noqa: F401 (API)
from .ema import WeightEMA
from .loss import MultiScaleLoss, valid_mask
from .outputs import RunLogs, WeightExporter, write_config
from .schedule import lr_at  # noqa: F401 (API: trainer.lr_at)
from .signals import GracefulStop, ignore_sigterm
from .trainable import param_groups, select_trainable
from . import seeding as S
from .validation import RealValidation, build_real_validation, validate  # noqa: F401 (API)
from .validation import autocast as _autocast


class TrainingError(RuntimeError):
    """The run cannot continue (too many non-finite losses, bad resume state)."""


# ---------------------------------------------------------------------------------------- helpers
def resolve_precision(precision: str, device: torch.device) -> torch.dtype | None:
    """``train.precision`` as an autocast dtype (``None``: fp32). ``auto``: fp16 on CUDA; on a CPU bf16
    where it has bf16 arithmetic (:func:`frsnet.cpu.cpu_has_bf16`: 1.35-1.38x the steps of fp32 for
    ``frsnet_aa_fast`` on an AMD EPYC with avx512_bf16, docs/training.md), else fp32 (emulated bf16 is
    1.2x slower on the AVX2 hosts)."""
    if precision == "auto":
        if device.type == "cuda":
            return torch.float16
        return torch.bfloat16 if cpu_has_bf16() else None
    if precision == "fp16" and device.type != "cuda":
        raise ValueError("train.precision=fp16 needs CUDA; use bf16 on the CPU")
    return {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[precision]


def adam_impl(choice: str, device: torch.device) -> dict:
    """Keyword arguments for ``torch.optim.Adam`` from ``train.adam``: ``"auto"`` asks for the fused
    implementation (every parameter tensor in one kernel; on the CPU 26 -> 6 ms a step for the 1,495
    tensors of ``frsnet_aa_fast``, docs/training.md, session 33) on a device that torch fuses for,
    ``"loop"`` for the per-tensor loop (torch's CPU default). Both are deterministic, so a resumed run
    stays bit-exact with either; they differ from each other by rounding (~2e-8)."""
    if choice not in ("auto", "loop"):
        raise ValueError(f"train.adam must be 'auto' or 'loop', got {choice!r}")
    if choice == "loop":
        return {"foreach": False}
    try:  # torch refuses fused=True at construction on a device it has no fused kernel for
        torch.optim.Adam([torch.zeros(1, device=device, requires_grad=True)], fused=True)
    except (RuntimeError, ValueError, TypeError):
        return {}
    return {"fused": True}


def optimiser_step(model: torch.nn.Module, opt, scaler, grad_clip: float, ema=None) -> tuple[float, bool]:
    """Unscale, clip (``grad_clip`` <= 0: measure only), step and update the EMA.

    Returns ``(grad_norm, bad)``: the global gradient norm before clipping, and whether the step was
    dropped because it was not finite (with a grad scaler, ``scaler.step`` skips such an update itself).
    """
    scaler.unscale_(opt)
    limit = grad_clip if grad_clip > 0 else float("inf")
    grad_norm = float(torch.nn.utils.clip_grad_norm_(model.parameters(), limit))
    bad = False
    if scaler.is_enabled():
        scaler.step(opt)  # skips the update itself on inf/NaN gradients
    elif math.isfinite(grad_norm):
        opt.step()
    else:
        bad = True
    scaler.update()
    if ema is not None and not bad:
        ema.update(model)
    return grad_norm, bad


# ---------------------------------------------------------------------------------------- main loop
def train(cfg: dict) -> dict:
    """Run (or resume) training as configured; returns a summary dict (rank 0's view)."""
    from frsnet.registry import create_model
    from frsnet.weights_io import save_weights

    t = cfg["train"]
    if t["device"] == "cuda" and not torch.cuda.is_available():
        raise ValueError("train.device=cuda but no CUDA device is available")
    dev_type = "cuda" if t["device"] == "cuda" or (t["device"] == "auto" and torch.cuda.is_available()) else "cpu"
    info = D.init_distributed(dev_type)
    device = torch.device(dev_type, info.local_rank) if dev_type == "cuda" else torch.device("cpu")
    term = GracefulStop()  # SIGTERM: finish the step, checkpoint and export, then die of it (signals.py)
    try:
        with term:
            summary = _train(cfg, info, device, create_model, save_weights, term)
    finally:
        D.cleanup()
    term.resignal()
    return summary


def _train(cfg, info, device, create_model, save_weights, term: GracefulStop) -> dict:
    t = cfg["train"]
    out = Path(cfg["out_dir"])
    ck_dir = out / "checkpoints"
    if t.get("num_threads"):
        torch.set_num_threads(int(t["num_threads"]))
    if t.get("tune_malloc", True):
        from frsnet.allocator import tune_malloc

        tune_malloc()  # freed activations stay in the process: no page faults per step (allocator.py)
    amp_dtype = resolve_precision(t["precision"], device)
    seed = int(t["seed"])

    # the same initial weights everywhere (DDP also broadcasts rank 0's)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    m = cfg["model"]
    init = cfg.get("init_weights")
    # warm start: modules the file lacks that start as the identity (e.g. guided up-samplers) keep their init
    model = create_model(m["name"], weights=None if init in (None, "none") else init, warm_start=True,
                         **(m.get("overrides") or {}))
    model.to(device).train()
    memory_format = torch.channels_last if t["channels_last"] else torch.contiguous_format
    if t["channels_last"]:  # every 4-D weight NHWC; the images below too, so oneDNN needs no reorders
        model.to(memory_format=memory_format)
    if t["freeze_bn"]:  # before DDP wraps it; the statistics are the initial weights' (or the resumed ones)
        freeze_batchnorm(model)
    if t.get("trainable"):  # before DDP wraps it: DDP only reduces the gradients of trainable parameters
        n = select_trainable(model, t["trainable"])
        if info.is_main:
            print(f"frsnet train: training {n} parameter tensors ({', '.join(t['trainable'])}), the rest fixed",
                  file=sys.stderr)
    if info.is_main and t["precision"] == "auto":
        name = {None: "fp32", torch.bfloat16: "bf16 autocast", torch.float16: "fp16 autocast"}[amp_dtype]
        why = "CUDA" if device.type == "cuda" else (
            "this CPU has bf16 arithmetic" if amp_dtype is not None else "this CPU has no bf16 arithmetic")
        print(f"frsnet train: precision {name} (train.precision auto: {why})", file=sys.stderr)
    max_disp = cfg["loss"]["max_disp"] or float(model.max_disparity)
    loss_fn = MultiScaleLoss(cfg["loss"]["weights"], max_disp=max_disp, gt_resize=cfg["loss"]["gt_resize"],
                            beta=float(cfg["loss"]["beta"]), edge_weight=float(cfg["loss"]["edge_weight"]),
                            edge_radius=int(cfg["loss"]["edge_radius"]),
                            ce_weight=float(cfg["loss"]["ce_weight"]))
    seeding = dict(cfg["seeding"])
    seed_prob = float(seeding.pop("prob"))
    seed_scale = seeding.pop("init_scale")
    source = seeding.pop("source")
    n_passes = int(seeding.pop("passes"))  # multi_pass only: two_pass always runs 2
    if source == "two_pass":
        n_passes = 2
    two_pass = source in ("two_pass", "multi_pass")  # else corrupted-GT seeds drawn with `seeding`
    pass1_weight = float(seeding.pop("pass1_weight"))
    if seed_prob > 0:
        if not hasattr(model, "reach"):
            raise ValueError(f"seeding.prob > 0 needs an FRSNet (seeded iCFR); {m['name']} is not one")
        if info.world_size > 1:
            raise ValueError("seeding.prob > 0 is not supported with several processes yet (DDP needs every "
                             "head in every step); train seeded runs on one process")
        from frsnet.models.passes import resolve_init_scale

        try:  # the default is where two passes start: the second-coarsest scale
            seed_scale = resolve_init_scale(model, seed_scale, 1)
        except ValueError as exc:
            raise ValueError(f"seeding.{exc}") from None

    train_set = build_data(cfg["data"], train=True)
    sources = synthetic_sources(train_set)
    if sources and info.is_main:  # "auto" falls back quietly when a cache is missing: say what is used
        print(f"frsnet train: synthetic {sources}", file=sys.stderr)
    crops = cfg["data"].get("crops")  # [[H, W], ...] or None: one of them per batch (data.batch_crop)
    batch_size = int(t["batch_size"])
    accum = int(t["accumulate"])  # micro-batches of batch_size per optimiser step
    sampler = D.ResumableSampler(len(train_set), info.rank, info.world_size, seed=seed, shuffle=True)
    steps_per_epoch = sampler.per_rank // (batch_size * accum)
    if steps_per_epoch < 1:
        raise ValueError(f"the training set has {len(train_set)} pairs, fewer than world_size x batch_size x "
                         f"accumulate = {info.world_size} x {batch_size} x {accum}")
    total_steps = int(t["steps"]) if t["steps"] is not None else int(t["epochs"]) * steps_per_epoch
    milestones = sorted([int(s) for s in t["milestones"] or []]
                        + [int(e) * steps_per_epoch for e in t["milestone_epochs"] or []])

    opt = torch.optim.Adam(param_groups(model, float(t["lr"]), t.get("lr_mult")), lr=float(t["lr"]),
                           betas=tuple(t["betas"]), weight_decay=float(t["weight_decay"]),
                           **adam_impl(t.get("adam", "auto"), device))
    scaler = torch.amp.GradScaler("cuda", enabled=amp_dtype == torch.float16)

    state = {"step": 0, "epoch": 0, "pos": 0, "best_epe": math.inf, "nonfinite": 0, "skipped": 0,
             "world_size": info.world_size, "last_val": None}
    ema_decay = float(t.get("ema") or 0.0)
    resume_path = _resume_path(cfg, ck_dir)
    if resume_path is not None:
        ck = load_checkpoint(resume_path)
        saved_cfg = json.loads(ck["config_json"])
        if saved_cfg["model"] != cfg["model"]:
            raise ValueError(f"cannot resume {resume_path}: it trains model {saved_cfg['model']}, "
                             f"this config {cfg['model']}")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        scaler.load_state_dict(ck["scaler"])
        state.update(ck["state"])
        ema_state = ck.get("ema")
        if state["world_size"] != info.world_size:  # positions mean something else now: next epoch
            print(f"frsnet train: resuming with {info.world_size} processes instead of {state['world_size']}; "
                  "continuing at the start of the next epoch", file=sys.stderr)
            state.update(epoch=state["epoch"] + 1, pos=0, world_size=info.world_size)
        if info.is_main:
            _set_rng_state(ck["rng"])
        else:
            torch.manual_seed(seed + info.rank + 7919 * state["step"])
        del ck
    else:
        ema_state = None
        torch.manual_seed(seed + info.rank)  # per-rank randomness from here on
    resumed_at = state["step"] if resume_path is not None else None
    ema = WeightEMA(model, ema_decay) if ema_decay > 0 else None  # starts at the (resumed) weights
    if ema is not None and ema_state is not None:
        ema.load_state_dict(ema_state)
    elif ema is not None and resume_path is not None and info.is_main:
        print(f"frsnet train: {resume_path} holds no weight EMA; the average starts from its weights",
              file=sys.stderr)

    ddp_model = D.wrap_model(model, info, device, sync_bn=bool(t["sync_bn"]))
    val_loader = None
    v = cfg.get("val") or {}
    val_enabled = v.get("name") not in (None, "none")
    if info.is_main and val_enabled:
        val_loader = DataLoader(build_data(v, train=False), batch_size=int(v.get("batch_size") or 1), shuffle=False,
                                num_workers=0, collate_fn=collate)
    # real pairs of an index manifest, validation only (never in train_set); rank 0 scores them
    real_enabled = bool((cfg.get("val_real") or {}).get("root"))
    real_val = build_real_validation(cfg["val_real"]) if info.is_main and real_enabled else None

    logs = None
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        write_config(out / "config.yaml", cfg)
        logs = RunLogs(cfg, out, resumed_at, with_real=real_val is not None)

    # train.recalibrate_bn: fixed training pairs, evenly spaced over the set, the same at every validation
    n_recal = int(t.get("recalibrate_bn") or 0)
    recal_loader = recalibration_loader(train_set, n_recal, batch_size, collate) if n_recal and info.is_main else None

    def eval_net() -> torch.nn.Module:
        """What validation scores and the exports write: the model, or its BN-recalibrated copy."""
        if recal_loader is None:
            return model
        return recalibrated_copy(model, recal_loader, len(recal_loader))

    exporter = WeightExporter(cfg, out, model, state, save_weights, ema=ema,
                              val_data=v if val_loader is not None else None, real_val=real_val,
                              world_size=info.world_size,
                              recal_batches=len(recal_loader) if recal_loader is not None else 0,
                              recal_batch_size=batch_size)

    def checkpoint() -> None:
        payload = {"format": CKPT_FORMAT, "config_json": json.dumps(cfg), "model": model.state_dict(),
                   "optimizer": opt.state_dict(), "scaler": scaler.state_dict(), "rng": _rng_state(),
                   "state": dict(state), "ema": ema.state_dict() if ema is not None else None}
        save_checkpoint(ck_dir / "last.pt", payload)
        keep = int(t.get("keep_checkpoints") or 0)
        if keep > 0:
            save_checkpoint(ck_dir / f"step_{state['step']:08d}.pt", payload)
            old = sorted(ck_dir.glob("step_*.pt"))[:-keep]
            for p in old:
                p.unlink(missing_ok=True)

    def run_validation() -> dict | None:
        metrics = real = None
        net = eval_net() if info.is_main else model
        if info.is_main and val_loader is not None:
            metrics = validate(net, val_loader, device, amp_dtype, max_disp)
            state["last_val"] = metrics
            logs.val(state["step"], metrics)
        if real_val is not None:
            real = real_val.run(net, device, amp_dtype)
            state["last_val_real"] = real
            logs.val_real(state["step"], real)
        if info.is_main and (val_loader is not None or real_val is not None):
            if metrics is not None and metrics["epe"] < state["best_epe"]:
                state["best_epe"] = metrics["epe"]
                exporter.export(out / "best.safetensors", metrics, real, net=net)
            exporter.export_all(metrics, real, net)
        D.barrier()
        return metrics

    bar = None
    if info.is_main and cfg["log"]["progress"]:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=state["step"], desc="train", unit="step", dynamic_ncols=True,
                   file=sys.stderr)
    log_every, ck_every = int(t["log_every"]), int(t["checkpoint_every"])
    val_every = int(v.get("every") or 0) if val_enabled or real_enabled else 0
    grad_clip = float(t["grad_clip"] or 0.0)
    max_nonfinite = int(t["max_nonfinite"])
    run_loss, run_epe, run_n, t_last, samples = 0.0, 0.0, 0, time.time(), 0
    deadline = time.time() + float(t["max_seconds"]) if t.get("max_seconds") else None
    stop = terminated = False  # the wall-clock budget ran out / SIGTERM came (every rank agrees)
    micro = 0  # micro-batches of the current optimiser step seen so far (carried across epochs)

    while state["step"] < total_steps and not stop:
        sampler.set_position(state["epoch"], state["pos"])
        if hasattr(train_set, "epoch"):  # Augmented, RealMix: seeded per (seed, epoch, index)
            train_set.epoch = state["epoch"]
        loader = DataLoader(train_set, batch_size=batch_size, sampler=sampler, drop_last=True,
                            num_workers=int(t["num_workers"]), collate_fn=collate, worker_init_fn=ignore_sigterm,
                            pin_memory=device.type == "cuda", persistent_workers=False)
        for batch in loader:
            if crops:  # one shape of data.crops per micro-batch, from (seed, rank, draw): resumable
                batch = batch_crop(batch, crops, np.random.default_rng(
                    [seed, info.rank, state["step"] * accum + micro, 0xC409]))
            left, right = batch["left"].to(device, non_blocking=True), batch["right"].to(device, non_blocking=True)
            left, right = left.contiguous(memory_format=memory_format), right.contiguous(memory_format=memory_format)
            gt, valid = batch["disp"].to(device), batch["valid"].to(device)
            if micro == 0:  # the first micro-batch of an optimiser step
                step_lr = lr_at(state["step"], float(t["lr"]), milestones, float(t["gamma"]),
                                schedule=t["schedule"], warmup=int(t["warmup"]), total_steps=total_steps,
                                min_lr=float(t["min_lr"]))
                for g in opt.param_groups:
                    g["lr"] = step_lr * g.get("lr_mult", 1.0)
                opt.zero_grad(set_to_none=True)
                bad, acc = False, torch.zeros(2, device=device)
            # from (seed, step, micro-batch): the same after a resume; accumulate=1 draws as before
            gen = S.seeded_draw(seed, state["step"] * accum + micro, seed_prob)
            seeded = gen is not None
            last_micro = micro == accum - 1
            # DDP all-reduces the gradients on the last micro-batch only
            sync = contextlib.nullcontext() if last_micro or not hasattr(ddp_model, "no_sync") else ddp_model.no_sync()
            with sync:
                with _autocast(device, amp_dtype):
                    if seeded and two_pass and n_passes == 2:  # both passes' loss (S.two_pass_loss)
                        loss, preds = S.two_pass_loss(ddp_model, left, right, gt, valid, loss_fn, seed_scale,
                                                      pass1_weight, int(getattr(model, "pad_multiple", 1)))
                    elif seeded and two_pass:  # every pass's loss (S.multi_pass_loss)
                        loss, preds = S.multi_pass_loss(ddp_model, left, right, gt, valid, loss_fn, seed_scale,
                                                        n_passes, pass1_weight, int(getattr(model, "pad_multiple", 1)))
                    elif seeded:
                        init = S.corrupt_seed(gt, valid, gen, max_disp, **seeding)
                        preds = ddp_model(left, right, init_disp=init, init_scale=seed_scale)
                    else:
                        preds = ddp_model(left, right)
                if not (seeded and two_pass):
                    loss, _ = loss_fn(preds, gt, valid, allow_missing=seeded)
                micro_bad = D.all_reduce_max(0.0 if torch.isfinite(loss).item() else 1.0, device) > 0
                if micro_bad:  # keeps DDP's reducer in step on every rank; the step's grads are dropped below
                    (loss * 0.0).backward()
                    bad = True
                else:
                    scaler.scale(loss / accum).backward()  # the step's gradient: the mean over micro-batches
            with torch.no_grad():
                final = preds[-1].disp.float()
                mask = valid_mask(gt, valid, max_disp)
                epe = (final - gt).abs()[mask].mean() if mask.any() else torch.zeros((), device=device)
                acc += torch.stack([loss.detach().float(), epe.float()]) / accum
            del preds, loss
            state["pos"] += batch_size
            samples += batch_size * info.world_size
            micro = (micro + 1) % accum
            if not last_micro:
                continue
            if bad:
                opt.zero_grad(set_to_none=True)
                grad_norm = math.nan
            else:
                grad_norm, bad = optimiser_step(model, opt, scaler, grad_clip, ema)
            if bad:
                state["nonfinite"] += 1
                state["skipped"] += 1
                if state["nonfinite"] >= max_nonfinite:
                    raise TrainingError(f"{state['nonfinite']} consecutive non-finite losses/gradients at step "
                                        f"{state['step']}; lower train.lr or use train.precision=fp32")
            else:
                state["nonfinite"] = 0
            state["step"] += 1
            stats = D.all_reduce_mean(acc)
            if not bad:
                run_loss += float(stats[0])
                run_epe += float(stats[1])
                run_n += 1
            if bar is not None:
                bar.update(1)
                rate = samples / max(time.time() - t_last, 1e-9)  # pairs/s since the last log row
                bar.set_postfix(loss=f"{float(stats[0]):.3f}", epe=f"{float(stats[1]):.2f}",
                                pairs_s=f"{rate:.2f}")
            if state["step"] % log_every == 0 or state["step"] == total_steps:
                now = time.time()
                row = {"step": state["step"], "epoch": state["epoch"],
                       "loss": run_loss / max(run_n, 1), "epe": run_epe / max(run_n, 1),
                       "lr": opt.param_groups[0]["lr"], "grad_norm": grad_norm,
                       "samples_per_s": samples / max(now - t_last, 1e-9), "skipped": state["skipped"]}
                if info.is_main:
                    logs.train(row)
                run_loss, run_epe, run_n, t_last, samples = 0.0, 0.0, 0, now, 0
            if val_every and state["step"] % val_every == 0 and state["step"] < total_steps:
                run_validation()
            if deadline is not None or term.armed:  # one collective: 2 = SIGTERM, 1 = out of time
                why = 2.0 if term.requested else float(deadline is not None and time.time() >= deadline)
                why = D.all_reduce_max(why, device)
                stop, terminated = why > 0, why >= 2
            if state["step"] % ck_every == 0 or state["step"] == total_steps or stop:
                if info.is_main:
                    checkpoint()
            if state["step"] >= total_steps or stop:
                break
        else:
            state["epoch"] += 1
            state["pos"] = 0
    if bar is not None:
        bar.close()
    if terminated and info.is_main:  # a scheduler's grace period is short: no validation
        print(f"frsnet train: SIGTERM at step {state['step']}: checkpoint and weights written, stopping "
              "(the same command resumes)", file=sys.stderr)
    elif stop and info.is_main:
        print(f"frsnet train: train.max_seconds={t['max_seconds']} reached at step {state['step']}: "
              "validating, exporting and stopping (the same command resumes)", file=sys.stderr)

    metrics = run_validation() if (val_enabled or real_enabled) and not terminated else None
    if info.is_main:
        if terminated or not (val_enabled or real_enabled):
            exporter.export_all(None, None, None if terminated else eval_net())  # SIGTERM: no time to recalibrate
        if ck_dir.joinpath("last.pt").is_file():
            checkpoint()  # records best_epe / last_val of the final validation
        logs.close()
    dbg = (cfg.get("debug") or {}).get("checksum_file")
    if dbg:
        Path(str(dbg).format(rank=info.rank)).write_text(param_checksum(model) + "\n")
    D.barrier()
    return {"step": state["step"], "epoch": state["epoch"], "weights": str(exporter.path),
            "val": metrics or state.get("last_val"), "val_real": state.get("last_val_real"),
            "best_epe": state["best_epe"], "skipped": state["skipped"], "stopped_early": stop}


def _resume_path(cfg: dict, ck_dir: Path) -> Path | None:
    r = cfg.get("resume")
    if r in (False, None):
        return None
    if r == "auto":
        p = ck_dir / "last.pt"
        return p if p.is_file() else None
    if r is True:
        p = ck_dir / "last.pt"
        if not p.is_file():
            raise FileNotFoundError(f"--resume: no checkpoint at {p}")
        return p
    return Path(r)
