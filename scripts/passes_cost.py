"""What the passes cost: frsnet predict's default pipeline (every final step) with one, two and three
passes on Motorcycle and on a KITTI-size random pair, run in turn (drifts of the machine hit all).

    python scripts/passes_cost.py [--threads 2] [--repeats 3]

Prints medians (s) and ratios to two passes; run with nothing else busy.
"""
from __future__ import annotations

import argparse

import torch

from postprocess_cost import interleaved, motorcycle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from frsnet.api import load_model, with_passes

    moto = motorcycle()
    g = torch.Generator().manual_seed(0)
    kl = torch.rand(1, 3, 375, 1242, generator=g)
    kitti = [kl, kl.roll(-20, dims=-1)]
    model = load_model()
    runs = {p: with_passes(model, p) for p in (1, 2, 3)}
    for name, (lt, rt) in (("Motorcycle 741x500", moto), ("KITTI size 1242x375 (random texture)", kitti)):
        with torch.no_grad():
            times = interleaved([lambda p=p: runs[p](lt, rt) for p in (1, 2, 3)], args.repeats)
        print(f"{name}, {args.threads} threads, medians of {args.repeats}:")
        for p, t in zip((1, 2, 3), times):
            print(f"  {p} pass{'es' if p > 1 else ''}  {t:.3f} s  {t / times[1]:.2f}x two passes")


if __name__ == "__main__":
    main()
