"""Would a plane per colour segment fix the shipped map's low-texture errors? A probe on saved maps.

Low-texture visible pixels hold 5.7 of the 13.8 points of the shipped pipeline's Middlebury bad-3
(docs/model-card.md, session 28). Classical stereo post-processing fits a plane to each colour
segment of the left image and replaces the pixels far from it. This probe does that on the maps an
``frsnet evaluate --save-predictions`` run wrote (the shipped final steps included):

    segments  = skimage.segmentation.felzenszwalb(left, scale, sigma=0.8, min_size)
    per segment with ≥ min_px pixels: d ≈ a·x + b·y + c, least squares, then 3 refits on the pixels
              within max(2.5·1.4826·MAD, 1 px) of the plane
    replace   pixels with |d − plane| > tau by the plane, where ≥ share of the segment is within tau

and pools bad-3 (KITTI D1) per family over every devval pair. One setting for every pair; validation
only (nothing trains, nothing is chosen per image).

    python scripts/plane_fit_probe.py --run runs/eval/net28 --json out.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from skimage.segmentation import felzenszwalb

from frsnet.data.index import IndexDataset
from frsnet.eval.metrics import ErrorCounts, error_counts
from frsnet.io.pfm import read_pfm

FAMILIES = {"Middlebury 2005/2006 half": "Middlebury", "KITTI 2015 training": "KITTI",
            "KITTI 2012 training": "KITTI", "ETH3D two-view training": "ETH3D", "Middlebury 2001": "map"}


def plane_fill(disp: np.ndarray, seg: np.ndarray, tau: float, share: float, min_px: int) -> tuple[np.ndarray, float]:
    """``disp (H, W)`` px, ``seg (H, W)`` int labels → the map with each segment's outliers on its plane, and
    the fraction of pixels replaced."""
    h, w = disp.shape
    yy, xx = np.mgrid[0:h, 0:w]
    out = disp.copy()
    order = np.argsort(seg, axis=None, kind="stable")
    labels, starts = np.unique(seg.ravel()[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    changed = 0
    for s0, s1 in zip(starts, ends):
        if s1 - s0 < min_px:
            continue
        idx = order[s0:s1]
        d = disp.ravel()[idx].astype(np.float64)
        a = np.stack([xx.ravel()[idx], yy.ravel()[idx], np.ones(idx.size)], 1).astype(np.float64)
        keep = np.ones(idx.size, bool)
        for _ in range(4):
            p, *_ = np.linalg.lstsq(a[keep], d[keep], rcond=None)
            r = d - a @ p
            mad = 1.4826 * np.median(np.abs(r[keep]))
            keep = np.abs(r) <= max(2.5 * mad, 1.0)
            if keep.sum() < 3:
                break
        if keep.sum() < 3:
            continue
        off = np.abs(r) > tau
        if 1.0 - off.mean() < share:
            continue
        out.ravel()[idx[off]] = (a @ p)[off]
        changed += int(off.sum())
    return out, changed / disp.size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--settings", nargs="+", default=["100,200,3,0.6", "300,400,3,0.6", "100,200,3,0.8"],
                    metavar="SCALE,MIN_SIZE,TAU,SHARE")
    ap.add_argument("--per-pair", action="store_true", help="also each pair's bad-3 (KITTI: D1) per setting")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    ds = IndexDataset(args.root)
    variants = {"shipped": None} | {s: tuple(float(v) for v in s.split(",")) for s in args.settings}
    fam: dict[str, dict[str, ErrorCounts]] = {v: {} for v in variants}
    replaced: dict[str, list[float]] = {v: [] for v in variants}
    per_pair: dict[str, dict[str, float]] = {v: {} for v in variants}
    for i in range(len(ds)):
        item = ds[i]
        name = item["name"].replace("/", "_")
        d = read_pfm(str(args.run / "predictions" / f"{name}_disp.pfm"))
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        d = np.asarray(d[0] if isinstance(d, tuple) else d, np.float32).reshape(gt.shape)
        left = item["left"].permute(1, 2, 0).numpy()
        f = FAMILIES.get(item["group"], item["group"])
        segs = {}
        for v, p in variants.items():
            if p is None:
                m, frac = d, 0.0
            else:
                scale, min_size, tau, share = p
                key = (scale, min_size)
                if key not in segs:
                    segs[key] = felzenszwalb(left, scale=scale, sigma=0.8, min_size=int(min_size))
                m, frac = plane_fill(d, segs[key], tau, share, int(min_size))
            fam[v].setdefault(f, ErrorCounts())
            counts = error_counts(m, gt, valid)
            fam[v][f] += counts
            per_pair[v][item["name"]] = counts.metrics()["d1" if f == "KITTI" else "bad3"]
            replaced[v].append(frac)
    rows = {}
    print("| fill | Middlebury bad-3 | KITTI D1 | ETH3D bad-3 | map bad-3 | Midd. bad-1 | replaced |\n|---|---|---|---|---|---|---|")
    for v in variants:
        r = {k: c.metrics() for k, c in fam[v].items()}
        rows[v] = r | {"replaced": float(np.mean(replaced[v]))}
        print(f"| {v} | {r['Middlebury']['bad3']:.2f} | {r['KITTI']['d1']:.2f} | {r['ETH3D']['bad3']:.2f} | "
              f"{r['map']['bad3']:.2f} | {r['Middlebury']['bad1']:.2f} | {100 * np.mean(replaced[v]):.1f} % |")
    if args.per_pair:
        for v in list(variants)[1:]:
            deltas = {k: per_pair[v][k] - per_pair["shipped"][k] for k in per_pair[v]}
            print(f"\n{v}: better on {sum(d < -0.05 for d in deltas.values())} pairs, worse on "
                  f"{sum(d > 0.05 for d in deltas.values())} (by more than 0.05 points)")
            for k, d in deltas.items():
                print(f"  {k}: {per_pair['shipped'][k]:.2f} -> {per_pair[v][k]:.2f} ({d:+.2f})")
    if args.json:
        args.json.write_text(json.dumps(rows | {"per_pair": per_pair}, indent=1) + "\n")


if __name__ == "__main__":
    main()
