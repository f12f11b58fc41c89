"""Where does a model's time go? Per-module wall time and the top operators (torch.profiler).

Usage: PYTHONPATH=src python scripts/profile_layers.py [--models frsnet_aa,aanet] [--size 384x1248]
                                                      [--precision fp32|bf16] [--threads N] [--top 12]
One warm-up forward, then one profiled forward (random weights, eval, no_grad) per model. Prints the
wall time of the extractor, each head and the refinement (forward hooks), then the operators with
the most self CPU time. Used for the notes in docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import time

import torch

import frsnet
from frsnet.bench.profile import parse_list, parse_resolution
from frsnet.cli.common import autocast_dtype


def module_times(model, left, right, dtype) -> dict[str, float]:
    """Wall seconds of each direct child of the extractor/heads/refinement containers."""
    times: dict[str, float] = {}
    starts: dict[str, float] = {}
    hooks = []
    for name, mod in model.named_modules():
        if name in ("extractor", "refinement") or (name.startswith("heads.") and name.count(".") == 1):
            hooks.append(mod.register_forward_pre_hook(lambda m, i, n=name: starts.__setitem__(n, time.perf_counter())))
            hooks.append(mod.register_forward_hook(
                lambda m, i, o, n=name: times.__setitem__(n, times.get(n, 0.0) + time.perf_counter() - starts[n])))
    with torch.no_grad(), torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
        t0 = time.perf_counter()
        model(left, right)
        times["total"] = time.perf_counter() - t0
    for h in hooks:
        h.remove()
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="frsnet_aa,aanet")
    ap.add_argument("--size", default="kitti")
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"])
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    _, h, w = parse_resolution(args.size)
    dtype = autocast_dtype(args.precision)
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    for name in parse_list(args.models):
        model = frsnet.create_model(name).eval()
        with torch.no_grad(), torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
            model(left, right)  # warm-up (oneDNN primitive creation)
        times = module_times(model, left, right, dtype)
        print(f"== {name} @ {h}x{w} {args.precision} threads={torch.get_num_threads()}")
        for k, v in times.items():
            print(f"   {k:12s} {v * 1e3:8.0f} ms")
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            with torch.no_grad(), torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
                model(left, right)
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.top, max_name_column_width=40))


if __name__ == "__main__":
    main()
