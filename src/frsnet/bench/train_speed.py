"""Training throughput: pairs/s of one optimiser step (forward, loss, backward, Adam), and where it goes.

Measures a model at a crop, batch and precision on CPU or CUDA, with the training loss of
:mod:`frsnet.train.loss` and the loss weights of the bundled recipe, on synthetic pairs made once
(so the figure is the network's, not the data generator's; :func:`data_rate` measures the generator
apart). ``profile=True`` adds a ``torch.profiler`` table of one step by operator (self time) and the
wall-clock split into phases.

    python -m frsnet.bench.train_speed --model frsnet_aa_fast --crop 192x384 --batch 4 --precision fp32
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from frsnet.precision import autocast as _autocast
from frsnet.eval.evaluate import _sync

RECIPE_WEIGHTS = {"head@24": 0.5, "head@12": 0.5, "head@6": 0.5, "head@24/l2": 0.2, "head@12/l2": 0.2,
                  "head@6/l2": 0.2}


def make_batch(crop: tuple[int, int], batch: int, max_disp: float = 64.0, seed: int = 0) -> dict:
    """``batch`` synthetic pairs ``(B, 3, H, W)`` / ``(B, 1, H, W)`` px, generated once."""
    from frsnet.data.synthetic import SyntheticStereoDataset

    ds = SyntheticStereoDataset(crop, length=batch, seed=seed, mode="mixed", max_disp=max_disp)
    items = [ds[i] for i in range(batch)]
    return {k: torch.stack([it[k] for it in items]) for k in ("left", "right", "disp", "valid")}


def data_rate(crop: tuple[int, int], pairs: int = 8, max_disp: float = 64.0) -> float:
    """Pairs/s of the synthetic generator on this process's thread (mixed mode)."""
    from frsnet.data.synthetic import SyntheticStereoDataset

    ds = SyntheticStereoDataset(crop, length=pairs, seed=123, mode="mixed", max_disp=max_disp)
    t = time.perf_counter()
    for i in range(pairs):
        ds[i]
    return pairs / (time.perf_counter() - t)


def measure(model_name: str = "frsnet_aa_fast", crop: tuple[int, int] = (192, 384), batch: int = 4,
            precision: str = "fp32", device: str = "cpu", steps: int = 5, warmup: int = 2,
            channels_last: bool = False, profile: bool = False, threads: int | None = None,
            freeze_bn: bool = False) -> dict:
    """Median pairs/s over ``steps`` timed steps (after ``warmup``), phase times, optional profile; Adam
    as ``frsnet train`` builds it by default (fused where torch has it).
    ``freeze_bn``: every BatchNorm on its fixed statistics, as ``train.freeze_bn`` (the campaign) runs."""
    import frsnet
    from frsnet.train.loss import MultiScaleLoss

    if threads:
        torch.set_num_threads(int(threads))
    dev = torch.device(device)
    torch.manual_seed(0)
    model = frsnet.create_model(model_name).to(dev).train()
    if freeze_bn:
        from frsnet.train.batchnorm import freeze_batchnorm

        freeze_batchnorm(model)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    b = {k: v.to(dev) for k, v in make_batch(tuple(crop), batch).items()}
    if channels_last:
        b["left"] = b["left"].contiguous(memory_format=torch.channels_last)
        b["right"] = b["right"].contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        tags = {p.tag for p in model(b["left"], b["right"])}
    model.train()
    weights = {k: v for k, v in RECIPE_WEIGHTS.items() if k in tags}
    loss_fn = MultiScaleLoss(weights, max_disp=float(model.max_disparity))
    try:  # the optimiser as this tree's frsnet train builds it (train.adam's default)
        from frsnet.train.trainer import adam_impl

        adam_kw = adam_impl("auto", dev)
    except ImportError:  # an older tree (scripts/train_speed_vs_commit.sh): its trainer used torch's default
        adam_kw = {}
    opt = torch.optim.Adam(model.parameters(), lr=1e-4, **adam_kw)

    def step() -> dict:
        t0 = time.perf_counter()
        with _autocast(dev, precision):
            preds = model(b["left"], b["right"])
        _sync(dev)
        t1 = time.perf_counter()
        loss, _ = loss_fn(preds, b["disp"], b["valid"])
        _sync(dev)
        t2 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        _sync(dev)
        t3 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        _sync(dev)
        t4 = time.perf_counter()
        return {"forward": t1 - t0, "loss": t2 - t1, "backward": t3 - t2, "optimizer": t4 - t3, "total": t4 - t0}

    for _ in range(warmup):
        step()
    times = [step() for _ in range(steps)]
    med = {k: statistics.median(t[k] for t in times) for k in times[0]}
    out = {"model": model_name, "crop": list(crop), "batch": batch, "precision": precision, "device": str(dev),
           "channels_last": channels_last, "freeze_bn": freeze_bn, "threads": torch.get_num_threads(), "steps": steps,
           "pairs_per_s": batch / med["total"], "phase_s": med}
    if profile:
        from torch.profiler import ProfilerActivity, profile as tprofile

        acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if dev.type == "cuda" else [])
        with tprofile(activities=acts) as prof:
            step()
        key = "self_cuda_time_total" if dev.type == "cuda" else "self_cpu_time_total"
        out["profile_table"] = prof.key_averages().table(sort_by=key, row_limit=25)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--crop", default="192x384", help="HxW")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--precision", nargs="+", default=["fp32"], choices=["fp32", "bf16", "fp16"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--channels-last", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--freeze-bn", action="store_true", help="BatchNorm on fixed statistics (train.freeze_bn)")
    ap.add_argument("--data", action="store_true", help="also the generator's pairs/s at the crop")
    ap.add_argument("--tune-malloc", action="store_true",
                    help="glibc malloc kept from returning freed memory (frsnet/allocator.py; frsnet train's default)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.tune_malloc:
        from frsnet.allocator import tune_malloc

        print(f"malloc tuned: {tune_malloc()}", flush=True)
    h, w = (int(x) for x in args.crop.lower().split("x"))
    results = []
    for prec in args.precision:  # side by side in one process
        r = measure(args.model, (h, w), args.batch, prec, args.device, args.steps, args.warmup,
                    args.channels_last, args.profile, args.threads, args.freeze_bn)
        ph = ", ".join(f"{k} {v:.2f} s" for k, v in r["phase_s"].items())
        print(f"{args.model} {h}x{w} batch {args.batch} {prec}: {r['pairs_per_s']:.3f} pairs/s ({ph})", flush=True)
        if args.profile:
            print(r["profile_table"])
        results.append(r)
    if args.data:
        rate = data_rate((h, w))
        print(f"synthetic generator at {h}x{w}: {rate:.2f} pairs/s on one thread")
        results.append({"data_pairs_per_s": rate})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
