"""Time and accuracy of the default gated SGBM hybrid against the network alone, on Motorcycle.

scikit-image's Middlebury 2014 Motorcycle (not in devval), full size, ``frsnet.predict`` with the bundled
weights, ``hybrid=None`` and ``hybrid="gated"`` alternating for ``--repeats`` rounds (the first round
includes warm-up). Pause other work on the machine first.

    OMP_NUM_THREADS=1 python scripts/hybrid_default_cost.py --repeats 2
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import frsnet


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    from skimage import data

    torch.set_num_threads(args.threads)
    left, right, gt = data.stereo_motorcycle()
    valid = np.isfinite(gt)
    for rep in range(args.repeats):
        for hybrid in (None, "gated"):
            t0 = time.perf_counter()
            disp = frsnet.predict(left, right, device="cpu", hybrid=hybrid)
            dt = time.perf_counter() - t0
            err = np.abs(disp - gt)[valid]
            print(f"round {rep}  hybrid={hybrid!s:5}  {dt:.2f} s  EPE {err.mean():.2f} px  "
                  f"bad-2 {100 * (err > 2).mean():.1f} %  ({left.shape[1]}x{left.shape[0]})", flush=True)


if __name__ == "__main__":
    main()
