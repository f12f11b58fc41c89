"""What ``--rectify auto`` (frsnet/row_align.py) is worth on real pairs whose right view is turned and shifted.

    OMP_NUM_THREADS=1 python scripts/row_align_devval.py [--root ../shared/devval] [--shift 2 --angle 0.5]
        [--json scripts/results/session30/row_align_devval.json]

For every pair of the validation manifest (read only; nothing is trained or tuned per image): the
bundled model's default prediction of the pair as given, of the pair with its right view rotated by
``--angle`` degrees about its centre and moved down by ``--shift`` px (a rig that is not quite
parallel), and of both after :func:`frsnet.row_align.align_rows`. The left view is never changed, so
every prediction is scored against the pair's own ground truth: bad-3 (%), and KITTI's D1.
"""
from __future__ import annotations

import json
import time

import cv2
import numpy as np
from pair_check_devval import as_uint8, layout_parser  # the script beside this one

import frsnet
from frsnet.data.index import IndexDataset
from frsnet.row_align import align_rows


def errors(disp: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> tuple[int, int, int]:
    """(bad-3 pixels, D1 pixels, valid pixels)."""
    e = np.abs(disp - gt)[valid]
    g = gt[valid]
    return int((e > 3).sum()), int(((e > 3) & (e > 0.05 * g)).sum()), int(valid.sum())


def main() -> None:
    args = layout_parser(__doc__, 2.0, 0.5).parse_args()
    ds = IndexDataset(args.root)
    cases = ["as given", "as given, aligned", "turned + shifted", "turned + shifted, aligned"]
    sums: dict = {}
    rows = []
    t_align = []
    for i in range(len(ds)):
        item = ds[i]
        left, right = as_uint8(item["left"]), as_uint8(item["right"])
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy().astype(bool)
        h, w = right.shape[:2]
        m = cv2.getRotationMatrix2D((w / 2, h / 2), args.angle, 1.0)
        m[1, 2] += args.shift
        bent = cv2.warpAffine(right, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        row = {"pair": item["name"], "group": item["group"]}
        for case in cases:
            r = bent if case.startswith("turned") else right
            if case.endswith("aligned"):
                t0 = time.perf_counter()
                r, fit = align_rows(left, r)
                t_align.append(time.perf_counter() - t0)
                row[case + " fit"] = fit.__dict__
            disp = np.asarray(frsnet.predict(left, r, check_layout=False), np.float32)
            b3, d1, n = errors(disp, gt, valid)
            acc = sums.setdefault(item["group"], {}).setdefault(case, [0, 0, 0])
            acc[0] += b3
            acc[1] += d1
            acc[2] += n
            row[case] = 100.0 * (d1 if "KITTI" in item["group"] else b3) / max(n, 1)
        rows.append(row)
        print(f"{item['name']:45s} " + "  ".join(f"{row[c]:6.2f}" for c in cases), flush=True)
    print(f"\nalign_rows: median {1000 * np.median(t_align):.0f} ms a pair\n")
    print("| set (metric) | " + " | ".join(cases) + " |\n|---|" + "---|" * len(cases))
    table = {}
    for group, acc in sums.items():
        metric = "D1" if "KITTI" in group else "bad-3"
        k = 1 if metric == "D1" else 0
        table[group] = {c: 100.0 * acc[c][k] / max(acc[c][2], 1) for c in cases}
        print(f"| {group} ({metric}) | " + " | ".join(f"{table[group][c]:.2f} %" for c in cases) + " |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"shift": args.shift, "angle": args.angle, "table": table, "pairs": rows,
                                         "align_median_ms": 1000 * float(np.median(t_align))}, indent=1) + "\n")


if __name__ == "__main__":
    main()
