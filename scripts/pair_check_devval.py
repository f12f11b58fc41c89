"""How often does the pair-layout check (frsnet/pair_check.py) speak, on real pairs laid out right and wrong?

    python scripts/pair_check_devval.py [--root ../shared/devval] [--json out.json]

For every pair of the validation manifest (read only; nothing is trained or tuned per image), four
layouts: as given (a warning there is a false alarm), the views swapped, the right view moved down by
``--shift`` px (cropped differently), and the right view rotated by ``--angle`` degrees about its
centre (not rectified). Prints, per layout, how many pairs got which verdict, and the time per check.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from frsnet.data.index import IndexDataset
from frsnet.pair_check import check_pair


def as_uint8(t) -> np.ndarray:
    return np.ascontiguousarray((t.permute(1, 2, 0).numpy() * 255.0 + 0.5).clip(0, 255).astype(np.uint8))


def layouts(left: np.ndarray, right: np.ndarray, shift: float, angle: float) -> dict:
    h, w = right.shape[:2]
    moved = cv2.warpAffine(right, np.float32([[1, 0, 0], [0, 1, shift]]), (w, h), borderMode=cv2.BORDER_REPLICATE)
    rot = cv2.getRotationMatrix2D((w / 2, h / 2), angle, 1.0)
    rotated = cv2.warpAffine(right, rot, (w, h), borderMode=cv2.BORDER_REPLICATE)
    return {"as given": (left, right), "swapped": (right, left), f"right {shift:g} px lower": (left, moved),
            f"right rotated {angle:g} deg": (left, rotated)}


def layout_parser(doc: str, shift: float, angle: float) -> argparse.ArgumentParser:
    """The options of the devval layout probes (this script, scripts/row_align_devval.py)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--shift", type=float, default=shift, help="px the right view is moved down")
    ap.add_argument("--angle", type=float, default=angle, help="degrees the right view is turned")
    ap.add_argument("--json", type=Path)
    return ap


def main() -> None:
    args = layout_parser(__doc__, 3.0, 1.0).parse_args()
    ds = IndexDataset(args.root)
    counts: dict[str, dict[str, int]] = {}
    rows, times = [], []
    for i in range(len(ds)):
        item = ds[i]
        left, right = as_uint8(item["left"]), as_uint8(item["right"])
        for name, (a, b) in layouts(left, right, args.shift, args.angle).items():
            t0 = time.perf_counter()
            c = check_pair(a, b)
            times.append(time.perf_counter() - t0)
            verdict = "swapped" if c.swapped else "not rectified" if c.unrectified else \
                "inconclusive" if c.inconclusive else "ok"
            counts.setdefault(name, {}).setdefault(verdict, 0)
            counts[name][verdict] += 1
            rows.append({"pair": item.get("name", str(i)), "layout": name, "verdict": verdict, "matches": c.matches,
                         "rows": c.rows, "dy_median": c.dy_median, "dy_tilt": c.dy_tilt, "dx_median": c.dx_median,
                         "negative_share": c.negative_share})
    print(f"{len(ds)} pairs; check time median {1000 * np.median(times):.0f} ms, max {1000 * max(times):.0f} ms\n")
    verdicts = ["ok", "swapped", "not rectified", "inconclusive"]
    print("| layout | " + " | ".join(verdicts) + " |\n|---|" + "---|" * len(verdicts))
    for name, c in counts.items():
        print(f"| {name} | " + " | ".join(str(c.get(v, 0)) for v in verdicts) + " |")
    if args.json:
        args.json.write_text(json.dumps({"counts": counts, "pairs": rows,
                                         "median_ms": 1000 * float(np.median(times))}, indent=1) + "\n")


if __name__ == "__main__":
    main()
