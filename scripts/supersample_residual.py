"""How well the ground truth explains synthetic photo pairs at each ``supersample`` factor.

Mean |left - right sampled at x - d| over non-occluded pixels (no photometric changes), at the
ground truth and with the disparity 0.5 px off (docs/synthetic.md, "Supersampled photo pairs").

    OMP_NUM_THREADS=1 python scripts/supersample_residual.py --factors 1 2 3
"""
from __future__ import annotations

import argparse

import numpy as np

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.data.synthetic.sample import warp_residual


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factors", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--size", type=int, nargs=2, default=[192, 384])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--photos", default="auto")
    args = ap.parse_args()
    print("| supersample | residual at the ground truth | at +0.5 px | ratio |\n|---|---|---|---|")
    for k in args.factors:
        ds = SyntheticStereoDataset(tuple(args.size), length=args.count, seed=args.seed, mode="photo",
                                    max_disp=[8, 128], photos=args.photos, photometric=False, supersample=k)
        pairs = [ds.sample(i) for i in range(args.count)]
        r0 = np.mean([warp_residual(s) for s in pairs])
        r1 = np.mean([warp_residual(s, 0.5) for s in pairs])
        print(f"| {k} | {r0:.4f} | {r1:.4f} | {r1 / r0:.1f} |")


if __name__ == "__main__":
    main()
