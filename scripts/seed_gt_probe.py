"""Which stage smears depth edges? Seed the iCFR loop with the ground truth at scale s and see what is left.

For every Middlebury 2005/06 half-size scene of ../shared/devval, the left ground truth (holes filled
along each row from the nearest valid pixel) seeds ``model(left, right, init_disp=gt, init_scale=s)``:
the heads coarser than ``s`` are skipped, the heads at ``s`` and finer and the refinement run on top
of a perfect prior. The maps are written as ``frsnet evaluate --save-predictions`` does, so
scripts/gap_by_region.py scores them by distance to the nearest depth edge: if a perfect seed at 1/3
comes out as bad near edges as the unseeded map, the 1/3 head and the refinement smear it; if it stays
sharp, the coarse scales are to blame. Validation only: the ground truth is used as an oracle input to
locate the error, never to train or tune.

    OMP_NUM_THREADS=1 python scripts/seed_gt_probe.py --scales 12 6 3 -o runs/eval/seedgt
    python scripts/gap_by_region.py --run net=runs/eval/bundle --run gt@3=runs/eval/seedgt_s3 ...
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
from PIL import Image

import frsnet
from frsnet.io.pfm import write_pfm

SOURCE = "opencp_middlebury2005_2006_half"


def fill_rows(gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Holes (``~valid``) filled from the nearest valid pixel of the same row (the row mean if none)."""
    out = gt.copy()
    cols = np.arange(gt.shape[1])
    for y in range(gt.shape[0]):
        ok = valid[y]
        if not ok.any():
            out[y] = gt[valid].mean() if valid.any() else 0.0
            continue
        idx = cols[ok]
        pos = np.clip(np.searchsorted(idx, cols), 1, len(idx) - 1) if len(idx) > 1 else np.zeros_like(cols)
        left, right = idx[np.maximum(pos - 1, 0)], idx[pos]
        nearest = np.where(np.abs(cols - left) <= np.abs(right - cols), left, right)
        out[y] = gt[y, nearest]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/devval"))
    ap.add_argument("--weights", default="default", help="'default' (bundled frsnet_aa_fast) or a .safetensors file")
    ap.add_argument("--scales", type=int, nargs="+", default=[12, 6, 3])
    ap.add_argument("-o", "--out", type=Path, required=True, help="prefix: writes OUT_s<scale>/predictions/")
    args = ap.parse_args()
    model = frsnet.create_model("frsnet_aa_fast" if args.weights == "default" else None, weights=args.weights).eval()
    with open(args.root / "INDEX.tsv") as fh:
        scenes = [r["scene"] for r in csv.DictReader(fh, delimiter="\t") if r["source_dir"] == SOURCE]
    for s in args.scales:
        (Path(f"{args.out}_s{s}") / "predictions").mkdir(parents=True, exist_ok=True)
    for scene in scenes:
        d = args.root / SOURCE / scene
        gt = np.asarray(Image.open(d / "disp1.png"), np.float32) / 2
        seed = torch.from_numpy(fill_rows(gt, gt > 0))[None, None]
        left = torch.from_numpy(np.asarray(Image.open(d / "view1.png").convert("RGB"))).permute(2, 0, 1)[None]
        right = torch.from_numpy(np.asarray(Image.open(d / "view5.png").convert("RGB"))).permute(2, 0, 1)[None]
        for s in args.scales:
            with torch.no_grad():
                pred = model(left, right, init_disp=seed, init_scale=s)[0, 0].numpy()
            write_pfm(str(Path(f"{args.out}_s{s}") / "predictions" / f"{SOURCE}_{scene}_disp.pfm"), pred)
        print(scene, flush=True)


if __name__ == "__main__":
    main()
