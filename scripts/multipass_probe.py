"""More passes for larger images? Skimage's Motorcycle up-sampled by F, predicted with N passes.

    OMP_NUM_THREADS=1 python scripts/multipass_probe.py --scales 2 3 4 6 --passes 3 4 5 --json out.json

Each pair (741 × 500 px, disparities up to 60 px) is up-sampled bicubically by F, its ground truth
(nearest, values × F) with it, so the scene spans F × its width and F × its disparities — what a
camera with F times the resolution sees, but blurrier (no new detail). The bundled default model runs
``MultiPass(net, N, grow_above=None)`` (exactly N passes, the network's final steps included, no SGBM
hybrid) and is scored over the ground truth's pixels: EPE, bad-3 and bad-3F (3 px at the original
resolution). The row ``default`` says what :func:`frsnet.models.passes.passes_for_size` picks at that size.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from skimage import data

from frsnet import create_model
from frsnet.models.passes import MultiPass, passes_for_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+", default=[2, 3, 4])
    ap.add_argument("--passes", type=int, nargs="+", default=[3, 4, 5])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    net = create_model(args.model, weights="default").eval()
    left, right, gt = data.stereo_motorcycle()
    gt = np.nan_to_num(gt, posinf=0.0).astype(np.float32)
    rows = []
    print("| F | size | GT max | passes | EPE | bad-3 | bad-3F | s |\n|---|---|---|---|---|---|---|---|")
    for f in args.scales:
        lf, rf = (cv2.resize(x, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC) for x in (left, right))
        g = cv2.resize(gt, None, fx=f, fy=f, interpolation=cv2.INTER_NEAREST) * f
        valid = g > 0
        lt, rt = (torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255 for x in (lf, rf))
        h, w = lt.shape[-2:]
        default = passes_for_size(h, w)
        for n in args.passes:
            t0 = time.perf_counter()
            with torch.no_grad():
                d = MultiPass(net, n, grow_above=None)(lt, rt)[0, 0].numpy()
            sec = time.perf_counter() - t0
            e = np.abs(d - g)[valid]
            row = {"scale": f, "width": w, "height": h, "gt_max": float(g.max()), "passes": n, "default": default,
                   "epe": float(e.mean()), "bad3": float(100 * (e > 3).mean()), "bad3f": float(100 * (e > 3 * f).mean()),
                   "seconds": sec}
            rows.append(row)
            mark = " (default)" if n == default else ""
            print(f"| {f:g} | {w}×{h} | {row['gt_max']:.0f} | {n}{mark} | {row['epe']:.2f} | {row['bad3']:.2f} | "
                  f"{row['bad3f']:.2f} | {sec:.0f} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
