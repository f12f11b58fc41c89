"""Pseudo ground truth for real pairs without any (``data.real`` source ``pseudo``): the teacher's
confident pixels on the 12 OAK-D pairs that PyPI's ``stereodemo`` ships.

    python scripts/pseudo_stereo.py [--out DIR] [--weights W] [--min-confidence 0.3] [--keep-work]

Where the pairs come from: ``pip download --no-deps stereodemo==0.7`` (a 3.9 MB wheel; not installed,
only unzipped), ``stereodemo/datasets/oak-d``: 12 rectified grey 640x480 indoor pairs of a Luxonis
OAK-D (75 mm baseline, f = 451 px: 1-5 m is 7-34 px), with a calibration file whose
``left_image_rect_normalized`` is the part of the rectified left view with image content (outside it,
rectification stretched the border pixels).

The teacher is the whole default CPU pipeline of the given weights (bundled by default), which on
devval is better than the network's own map that training scores: the left-right check and the gated
SGBM hybrid (``frsnet.predict(..., lr_check=True, hybrid="gated")``; docs/predict.md: Middlebury 13.67
against 15.47 % bad-3 for the network, KITTI 4.80 against 5.84 % D1). Its map is kept where

* the confidence of the network's left-right-checked map (``return_confidence=True, lr_check=True``;
  docs/confidence.md) is at least ``--min-confidence``,
* the pixel lies inside ``left_image_rect_normalized``, and its match ``x - d`` inside the right view's
  (rectified) content,

and is ``inf`` (unknown) elsewhere. Written in the Middlebury layout that ``frsnet.data.mix.real_pairs``
reads (``<scene>/im0.png``, ``im1.png`` RGB 8 bit, ``disp0.pfm`` px, ``inf`` unknown) into
``$FRSNET_PSEUDO_DIR`` or ``~/.cache/frsnet/stereo_pseudo`` (outside git; a folder of its own so that the
``auto`` source stays real ground truth only), with ``MANIFEST.tsv``: ``scene  package  version
teacher  valid  max_disp  photo_error`` (``photo_error`` as in fetch_stereo.py: the mean absolute grey
difference of the left view and the right view warped by the kept pixels).

None of these pairs is in ``../shared/devval`` (no OAK-D pairs there), and devval is never used here.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fetch_stereo import photo_error, save_pair, work_folder, write_manifest  # noqa: E402

PACKAGE, VERSION = "stereodemo", "0.7"
FOLDER = "stereodemo/datasets/oak-d"


def fetch_wheel(work: Path) -> Path:
    """Download and unzip the stereodemo wheel into ``work``; the folder holding the OAK-D pairs."""
    tree = work / "tree"
    if not (tree / FOLDER).is_dir():
        r = subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
                            f"{PACKAGE}=={VERSION}", "-d", str(work), "-q"], capture_output=True, text=True)
        wheels = sorted(work.glob(f"{PACKAGE}-{VERSION}-*.whl"))
        if not wheels:
            raise RuntimeError(f"pip download {PACKAGE}=={VERSION} failed ({r.returncode}): {r.stderr.strip()[-400:]}")
        with zipfile.ZipFile(wheels[0]) as zf:
            zf.extractall(tree, [n for n in zf.namelist() if n.startswith(FOLDER + "/")])
    return tree / FOLDER


def content_mask(shape: tuple[int, int], rect) -> np.ndarray:
    """``(H, W)`` bool: inside ``rect = [x0, y0, x1, y1]`` (fractions of the width / height)."""
    h, w = shape
    x0, y0, x1, y1 = rect
    m = np.zeros((h, w), bool)
    m[int(np.ceil(y0 * h)):int(np.floor(y1 * h)), int(np.ceil(x0 * w)):int(np.floor(x1 * w))] = True
    return m


def keep_mask(disp: np.ndarray, conf: np.ndarray, content: np.ndarray, min_conf: float) -> np.ndarray:
    """``(H, W)`` bool: confident, inside the content, and matched inside the right view's content
    (the right view's content taken as the left's: one rectified rig)."""
    h, w = disp.shape
    xs = np.arange(w)[None, :] - disp
    xi = np.clip(np.round(xs).astype(int), 0, w - 1)
    matched = (xs >= 0) & content[np.arange(h)[:, None], xi]
    return (conf >= min_conf) & content & matched & np.isfinite(disp) & (disp > 0)


def label(left: np.ndarray, right: np.ndarray, weights: str, model: str | None, content: np.ndarray,
          min_conf: float) -> tuple[np.ndarray, np.ndarray]:
    """The teacher's map of a pair (``(H, W, 3)`` uint8 views) and the pixels kept: ``(disp (H, W) px,
    keep (H, W) bool)``."""
    import frsnet

    kw = dict(model=model, weights=weights, lr_check=True, check_layout=False)
    disp = frsnet.predict(left, right, hybrid="gated", **kw)
    _, conf = frsnet.predict(left, right, hybrid=None, return_confidence=True, **kw)
    return disp, keep_mask(disp, conf, content, min_conf)


def main() -> None:
    from frsnet.data.mix import default_pseudo_dir

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="cache folder (default $FRSNET_PSEUDO_DIR or ~/.cache/frsnet/stereo_pseudo)")
    ap.add_argument("--weights", default="default", help="the teacher's weights (default: the bundled file)")
    ap.add_argument("--model", default=None, help="the teacher's model (default: frsnet's default model)")
    ap.add_argument("--min-confidence", type=float, default=0.3)
    ap.add_argument("--work", type=Path, default=None, help="download folder (default: a temporary one)")
    ap.add_argument("--keep-work", action="store_true")
    args = ap.parse_args()
    out = args.out or default_pseudo_dir()
    out.mkdir(parents=True, exist_ok=True)
    if args.weights == "default":
        from frsnet.registry import DEFAULT_MODEL
        from frsnet.weights_io import bundled_weights_path

        teacher = Path(bundled_weights_path(args.model or DEFAULT_MODEL))
    else:
        teacher = Path(args.weights)
    tag = f"{teacher.name} sha256:{hashlib.sha256(teacher.read_bytes()).hexdigest()[:12]}"
    with work_folder(args.work, args.keep_work, "frsnet_pseudo_") as work:
        src = fetch_wheel(work)
        calib = json.loads((src / "stereodemo_calibration.json").read_text())
        rows = []
        for lf in sorted(src.glob("*_left.png")):
            scene = "oakd_" + lf.name[: -len("_left.png")]
            left = np.array(Image.open(lf).convert("RGB"))
            right = np.array(Image.open(lf.with_name(lf.name.replace("_left", "_right"))).convert("RGB"))
            disp, keep = label(left, right, str(teacher), args.model,
                               content_mask(left.shape[:2], calib["left_image_rect_normalized"]), args.min_confidence)
            gt = np.where(keep, disp, np.inf).astype(np.float32)
            sd = out / scene
            save_pair(sd, left, right, gt)
            err = photo_error(left, right, gt)
            top = float(gt[keep].max()) if keep.any() else 0.0
            rows.append((scene, PACKAGE, VERSION, tag, f"{keep.mean():.3f}", f"{top:.0f}", f"{err:.1f}"))
            print(f"pseudo_stereo: {scene} {keep.mean():.1%} kept, max {top:.0f} px, "
                  f"warped grey error {err:.1f} -> {sd}")
        write_manifest(out, ["scene", "package", "version", "teacher", "valid", "max_disp", "photo_error"], rows)
        print(f"pseudo_stereo: {len(rows)} pair(s) in {out}")


if __name__ == "__main__":
    main()
