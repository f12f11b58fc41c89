"""What rectification is worth: Motorcycle made raw (lens distortion, a ~1 degree tilt of the right
camera), predicted as raw views and after ``frsnet.rectifier``, scored against its ground truth.

The raw pair is Middlebury 2014 Motorcycle (skimage, rectified, 741x500) moved onto the raw grids of
a made-up rig (``Rectifier.to_raw``; the rig of tests/test_rectify.py), so rectifying it gives
Motorcycle back up to two bilinear resamplings and its ground truth applies to both predictions on
the rectified grid; the raw prediction is scored on the raw left grid against the ground truth moved
there (nearest). Bundled default model and inference, one thread.

    OMP_NUM_THREADS=1 python scripts/rectify_motorcycle.py --json scripts/results/session30/rectify_motorcycle.json
"""
from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

import frsnet
from frsnet.rectify import Rectifier, StereoRig

K1 = np.array([[690.0, 0.0, 372.0], [0.0, 688.0, 247.0], [0.0, 0.0, 1.0]])
K2 = np.array([[702.0, 0.0, 366.0], [0.0, 700.0, 255.0], [0.0, 0.0, 1.0]])
D1 = np.array([-0.09, 0.03, 0.0012, -0.0007, 0.0])
D2 = np.array([-0.07, 0.02, -0.0009, 0.0005, 0.0])
R = cv2.Rodrigues(np.array([0.006, -0.015, 0.012]))[0]
T = np.array([-120.0, 2.0, 1.5])


def score(disp: np.ndarray, gt: np.ndarray) -> dict:
    valid = np.isfinite(gt) & (gt > 0)
    err = np.abs(disp - gt)[valid]
    return {"epe": float(err.mean()), "bad2": float((err > 2).mean() * 100), "bad3": float((err > 3).mean() * 100),
            "pixels": int(valid.sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from skimage.data import stereo_motorcycle

    left, right, gt = stereo_motorcycle()
    gt = np.where(np.isfinite(gt), gt, 0).astype(np.float32)
    rect = Rectifier(StereoRig(K1, D1, K2, D2, r=R, t=T, metres=0.001))
    raw = rect.to_raw(left, 0), rect.to_raw(right, 1)
    out = {}
    for name, pair in (("motorcycle as given", (left, right)), ("raw views", raw), ("raw views, rectified", None)):
        t0 = time.perf_counter()
        views = rect(*raw) if pair is None else pair
        disp = frsnet.predict(views[0], views[1], check_layout=False)
        dt = time.perf_counter() - t0
        target = rect.to_raw(gt, 0, nearest=True) if name == "raw views" else gt
        out[name] = {**score(np.asarray(disp, np.float32), target), "seconds": dt}
        print(f"{name:22s} EPE {out[name]['epe']:6.2f} px  bad-2 {out[name]['bad2']:5.1f} %  "
              f"bad-3 {out[name]['bad3']:5.1f} %  ({dt:.1f} s)")
    if args.json:
        import pathlib

        pathlib.Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
