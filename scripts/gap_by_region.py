"""Where on Middlebury is the network worse than SGBM? Bad-3 by kind of pixel, two runs side by side.

Reads the disparities two ``frsnet evaluate --save-predictions`` runs wrote (any methods) and the
Middlebury 2005/06 half-size ground truth of ``../shared/devval`` (both views' maps: ``disp1``/``disp5``),
and pools bad-3 (|d - gt| > 3 px, valid pixels) over the 23 scenes by region:

* ``visible`` / ``occluded`` / ``outside``: the left pixel is seen in the right view (the right view's
  ground truth at ``x - d`` agrees within 1 px), hidden behind something there, or its match falls
  left of the right image (``x - d < 0``);
* ``visible, low texture`` / ``visible, textured``: mean horizontal grey gradient over 9 x 9 below /
  above 2 grey levels;
* ``edge 0-3 / 3-8 / 8-20 / 20+ px``: visible pixels by distance to the nearest ground-truth depth edge
  (a jump of more than 2 px to the right or lower neighbour).

Validation only (nothing is tuned here). Example (docs/model-card.md, "Where the gap to SGBM is"):

    frsnet evaluate --dataset index --data-root ../shared/devval --save-predictions -o runs/eval/net
    frsnet evaluate --dataset index --data-root ../shared/devval --method sgbm --max-disp gt \\
        --save-predictions -o runs/eval/sgbm
    python scripts/gap_by_region.py --run net=runs/eval/net --run SGBM=runs/eval/sgbm
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from PIL import Image
from scipy.ndimage import distance_transform_edt, uniform_filter

from frsnet.io.pfm import read_pfm

SOURCE = "opencp_middlebury2005_2006_half"
EDGE_BINS = ((0, 3), (3, 8), (8, 20), (20, np.inf))


def regions(scene_dir: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(gt (H, W) px, valid (H, W) bool, {region: mask})`` of one Middlebury scene."""
    gt = np.asarray(Image.open(scene_dir / "disp1.png"), np.float32) / 2
    gt_right = np.asarray(Image.open(scene_dir / "disp5.png"), np.float32) / 2
    valid = gt > 0
    h, w = gt.shape
    xr = np.round(np.arange(w)[None, :] - gt).astype(int)
    inside = xr >= 0
    seen = gt_right[np.arange(h)[:, None], np.clip(xr, 0, w - 1)]
    visible = inside & (seen > 0) & (np.abs(seen - gt) <= 1) & valid
    grey = np.asarray(Image.open(scene_dir / "view1.png").convert("L"), np.float32)
    texture = uniform_filter(np.abs(np.diff(grey, axis=1, append=grey[:, -1:])), 9)
    jump = np.maximum(np.abs(np.diff(gt, axis=1, append=gt[:, -1:])), np.abs(np.diff(gt, axis=0, append=gt[-1:])))
    dist = distance_transform_edt(~((jump > 2) & valid))
    out = {"all": valid, "visible": visible, "occluded": valid & inside & ~visible, "outside": valid & ~inside,
           "visible, low texture": visible & (texture < 2), "visible, textured": visible & (texture >= 2)}
    for lo, hi in EDGE_BINS:
        out[f"edge {lo}-{hi if np.isfinite(hi) else ''}{'+' if not np.isfinite(hi) else ''} px".replace("-+", "+")] = \
            visible & (dist >= lo) & (dist < hi)
    return gt, valid, out


def load(run: Path, scene: str, shape: tuple[int, int]) -> np.ndarray:
    d = read_pfm(str(run / "predictions" / f"{SOURCE}_{scene}_disp.pfm"))
    return np.asarray(d[0] if isinstance(d, tuple) else d, np.float32).reshape(shape)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/devval"))
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR",
                    help="an evaluate output folder written with --save-predictions (give two or more)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    runs = [(s.split("=", 1)[0], Path(s.split("=", 1)[1])) for s in args.run]
    with open(args.root / "INDEX.tsv") as fh:
        scenes = [r["scene"] for r in csv.DictReader(fh, delimiter="\t") if r["source_dir"] == SOURCE]
    counts: dict[tuple[str, str], list[int]] = {}
    for scene in scenes:
        gt, valid, masks = regions(args.root / SOURCE / scene)
        for label, run in runs:
            bad = (np.abs(load(run, scene, gt.shape) - gt) > 3) & valid
            for name, m in masks.items():
                c = counts.setdefault((name, label), [0, 0])
                c[0] += int(bad[m].sum())
                c[1] += int(m.sum())
    names = list(dict.fromkeys(n for n, _ in counts))
    total = counts[("all", runs[0][0])][1]
    print(f"Middlebury 2005/06 half size, {len(scenes)} scenes: bad-3 % by region\n")
    print("| region | share of valid px | " + " | ".join(label for label, _ in runs) + " |")
    print("|---|---|" + "---|" * len(runs))
    table = {}
    for n in names:
        cells = [100.0 * counts[(n, label)][0] / max(counts[(n, label)][1], 1) for label, _ in runs]
        share = 100.0 * counts[(n, runs[0][0])][1] / total
        table[n] = {"share": share, **{label: c for (label, _), c in zip(runs, cells)}}
        print(f"| {n} | {share:.1f} % | " + " | ".join(f"{c:.1f}" for c in cells) + " |")
    if args.json:
        args.json.write_text(json.dumps(table, indent=1) + "\n")


if __name__ == "__main__":
    main()
