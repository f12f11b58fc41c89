"""Convolution + LeakyReLU fused (frsnet/models/fuse.py: fuse_activations) against the plain layers, in one
process, each case in turn per round so that the machine's drift is shared (docs/deploy.md, session 33).

    OMP_NUM_THREADS=2 PYTHONPATH=src python scripts/fuse_activations_speed.py 2 frsnet_aa_fast 12 [--json OUT]

Arguments: threads, model, rounds. Cases: fp32 (NCHW, as frsnet predict runs it), bf16 autocast (channels_last),
bf16 native, bf16 native fused; the bundled weights, the network only (no final steps), a random KITTI-size
pair. Prints the median of the rounds after the first, every round's time, and the mean |difference| from fp32, px.
"""
from __future__ import annotations

import argparse
import copy
import json
import statistics
import time

import torch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("threads", type=int)
    ap.add_argument("model")
    ap.add_argument("rounds", type=int)
    ap.add_argument("--size", type=int, nargs=2, default=[384, 1248], metavar=("H", "W"))
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from frsnet.api import load_model
    from frsnet.models.fuse import fuse_activations
    from frsnet.models.lowp import to_native

    net = load_model(args.model, edges=False, occlusions=False, median=False, search=False)
    nhwc = copy.deepcopy(net).to(memory_format=torch.channels_last)
    fused = copy.deepcopy(nhwc)
    print("fused layers:", fuse_activations(fused))
    cases = {"fp32": (net, False), "autocast": (nhwc, True), "native": (to_native(copy.deepcopy(nhwc)), False),
             "native fused": (to_native(fused), False)}
    g = torch.Generator().manual_seed(0)
    h, w = args.size
    left, right = torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)
    times = {k: [] for k in cases}
    outs = {}
    with torch.no_grad():
        for _ in range(args.rounds):
            for k, (m, autocast) in cases.items():
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
                    t0 = time.perf_counter()
                    outs[k] = m(left, right)
                    times[k].append(time.perf_counter() - t0)
    rows = {}
    for k in cases:
        med = statistics.median(times[k][1:])
        diff = float((outs[k] - outs["fp32"]).abs().mean())
        rows[k] = {"median_s": med, "times_s": times[k], "mean_abs_px_vs_fp32": diff}
        print(f"{args.model} {k:13s} {med:.3f} s  rounds " + " ".join(f"{t:.3f}" for t in times[k])
              + f"  |d - fp32| {diff:.4f} px", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"model": args.model, "size": args.size, "threads": args.threads, "cases": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
