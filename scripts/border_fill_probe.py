"""Does the left border band want a slanted fill? Constant vs linear extrapolation, on saved maps.

The occlusion fill (frsnet/models/occlusion_fill.py) gives each row's *outside* band (pixels whose match
falls left of the right image, ``x − d < margin``) the disparity of the row's first inside column
``x0``: a constant. Middlebury's surfaces are often slanted, so this probe asks whether extrapolating
the row's own slope into the band does better: a least-squares line through ``d(x0 … x0 + L − 1)``,
slope clipped to ``±smax`` px/px, continued to ``x < x0``. It reads the maps an ``frsnet evaluate
--save-predictions`` run wrote (the shipped final steps included, so the band already holds the
constant fill; the inside pixels the line is fitted to are the shipped ones) and pools bad-3 over the
Middlebury 2005/06 scenes' ground-truth *outside* region (scripts/gap_by_region.py's definition).
Validation only: one setting for every pair, nothing per image.

    frsnet evaluate --dataset index --data-root ../shared/devval --save-predictions -o runs/eval/net
    python scripts/border_fill_probe.py --run runs/eval/net --json out.json
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gap_by_region import SOURCE, load, regions  # noqa: E402


def linear_border(disp: np.ndarray, margin: float, length: int, smax: float) -> np.ndarray:
    """``disp (H, W)`` px → the same with each row's band ``x < x0`` (``x0`` the first column with
    ``x0 − d(x0) ≥ margin``) set to the line fitted to ``d(x0 … x0 + length − 1)`` (slope within ±smax)."""
    out = disp.copy()
    h, w = disp.shape
    x = np.arange(w)
    for r in range(h):
        inside = (x - disp[r]) >= margin
        if not inside.any():
            continue
        x0 = int(np.argmax(inside))
        xs = x[x0:x0 + length]
        if x0 == 0 or len(xs) < 4:
            continue
        slope = float(np.clip(np.polyfit(xs - x0, disp[r, xs], 1)[0], -smax, smax))
        out[r, :x0] = disp[r, x0] + slope * (x[:x0] - x0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/devval"))
    ap.add_argument("--run", type=Path, required=True, help="an evaluate folder written with --save-predictions")
    ap.add_argument("--margin", type=float, default=10.0, help="the occlusion fill's margin (px)")
    ap.add_argument("--lengths", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--slopes", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with open(args.root / "INDEX.tsv", newline="") as fh:
        scenes = [r["scene"] for r in csv.DictReader(fh, delimiter="\t") if r["source_dir"] == SOURCE]
    variants = {"constant (shipped)": None} | {f"linear, L {n}, slope <= {s}": (n, s)
                                               for n in args.lengths for s in args.slopes}
    bad = {v: 0 for v in variants}
    total = 0
    for scene in scenes:
        gt, _, masks = regions(args.root / SOURCE / scene)
        band = masks["outside"]
        disp = load(args.run, scene, gt.shape)
        total += int(band.sum())
        for name, p in variants.items():
            d = disp if p is None else linear_border(disp, args.margin, *p)
            bad[name] += int(((np.abs(d - gt) > 3) & band).sum())
    table = {name: 100.0 * b / max(total, 1) for name, b in bad.items()}
    print(f"Middlebury 2005/06, {len(scenes)} scenes, ground-truth outside band ({total} px): bad-3 %\n")
    print("| fill of the band | bad-3 |\n|---|---|")
    for name, v in table.items():
        print(f"| {name} | {v:.2f} |")
    if args.json:
        args.json.write_text(json.dumps({"pixels": total, "bad3": table}, indent=1) + "\n")


if __name__ == "__main__":
    main()
