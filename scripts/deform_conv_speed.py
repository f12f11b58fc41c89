"""Modulated deformable conv (ours) vs a plain 3×3 conv of the same shape, fp32 and bf16, side by side.

    PYTHONPATH=src python scripts/deform_conv_speed.py [--runs 5]

Prints a Markdown table: median ms per call and the ratio deformable / plain.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

import torch
import torch.nn.functional as F

from frsnet.ops.deform_conv import deform_conv2d

SHAPES = [  # (C_in, C_out, H, W, dilation, groups): where FRSNet-AA uses the layer
    (8, 8, 128, 416, 2, 2),     # AAHead ISA at 1/3 of 384x1248 (D_cv = 8)
    (96, 128, 8, 26, 1, 1),     # extractor conv4a at 1/48
    (32, 32, 128, 416, 1, 2),   # a 32-channel layer at 1/3 (AANet+ refinement start at 1/3)
    (32, 16, 384, 1248, 1, 2),  # refinement conv_start at full KITTI size (off by default)
]


def _time(fn, runs):
    fn()
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, {platform.processor() or platform.machine()}")
    print("| C_in→C_out | H×W | dtype | plain 3×3 ms | deformable ms | ratio |")
    print("|---|---|---|---|---|---|")
    for cin, cout, h, w, dil, g in SHAPES:
        for dtype in (torch.float32, torch.bfloat16):
            x = torch.randn(1, cin, h, w, dtype=dtype)
            wgt = torch.randn(cout, cin, 3, 3, dtype=dtype)
            off = torch.randn(1, 2 * g * 9, h, w, dtype=dtype)
            mask = torch.rand(1, g * 9, h, w, dtype=dtype)
            with torch.no_grad():
                plain = _time(lambda: F.conv2d(x, wgt, None, 1, dil, dil), args.runs)
                deform = _time(lambda: deform_conv2d(x, off, wgt, None, mask, 1, dil, dil), args.runs)
            name = "fp32" if dtype == torch.float32 else "bf16"
            print(f"| {cin}→{cout} | {h}×{w} | {name} | {plain:.1f} | {deform:.1f} | {deform / plain:.1f}× |")


if __name__ == "__main__":
    main()
