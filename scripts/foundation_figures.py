"""Figures for docs/foundation.md: parameters, FLOPs and CPU time of one forward.

    PYTHONPATH=src python scripts/foundation_figures.py --model frsnet_aa --size 384x1248 --runs 3

FLOPs come from torch.utils.flop_counter (2 × multiply-accumulates of convolutions and matrix
products; grid_sample, softmax, BN and element-wise ops are not counted).
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

import frsnet


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="frsnet_aa")
    ap.add_argument("--size", default="384x1248")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    model = frsnet.create_model(args.model).eval()
    params = sum(p.numel() for p in model.parameters())
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    with torch.no_grad():
        counter = FlopCounterMode(display=False)
        with counter:
            model(left, right)
        flops = counter.get_total_flops()
        by_module = {k: v for k, v in counter.get_flop_counts().items() if k.count(".") <= 1}
        times = {}
        for prec in ("fp32", "bf16"):
            ts = []
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=prec == "bf16"):
                model(left, right)  # warm-up
                for _ in range(args.runs):
                    t = time.perf_counter()
                    model(left, right)
                    ts.append(time.perf_counter() - t)
            times[prec] = statistics.median(ts)
    print(f"model {args.model}  size {h}x{w}  torch {torch.__version__}  threads {torch.get_num_threads()}  "
          f"{platform.machine()}")
    print(f"params {params / 1e6:.3f} M")
    print(f"FLOPs {flops / 1e9:.1f} G")
    for k, v in sorted(by_module.items()):
        if k and k != "Global":
            print(f"  {k:40s} {sum(v.values()) / 1e9:8.1f} G")
    for prec, t in times.items():
        print(f"CPU time {prec}: {t:.3f} s (median of {args.runs})")


if __name__ == "__main__":
    main()
