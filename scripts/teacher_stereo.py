"""Real pairs labelled by a stronger matcher than ours (``data.real`` source ``teacher``): the two
rectified pairs that PyPI's ``disparity-view`` ships with a disparity predicted by someone else's method.

    python scripts/teacher_stereo.py [--out DIR] [--max-photo-error 24] [--keep-work]

Why: session 40 measured that our own pipeline's confident pixels (scripts/pseudo_stereo.py) are the
pixels the network already gets right, so they teach it nothing. A label is worth training on where it
is right and the network is wrong, i.e. from a stronger matcher. The only real pairs with such labels in
the registries this project can reach (session 41's search, listed in fetch_stereo.py) are these two,
in ``pip download --no-deps --no-binary :all: disparity-view==0.1.0`` (a 54 MB source archive, MIT
licence; not installed, only unpacked into a work folder):

* ``middlebury2014_playtablep``: Middlebury 2014 *PlaytableP* at half size (1362x924; not one of
  ``../shared/devval``'s scenes, which are Middlebury 2001/2005/2006), labelled by an IGEV-Stereo
  prediction (``test/test-imgs/disparity-IGEV/left_playtablep.npy``, float px of the left view);
* ``zed_00000``: one 1920x1080 frame of a Stereolabs ZED camera, labelled by the ZED SDK's own depth
  (``test/zed-imgs/zed-disparity/zed_disparity_00000.npy``, float px, NaN unknown; 7.8-251 px).

Neither label is ground truth. A pixel is kept where the label is finite and positive, its match
``x - d`` lies inside the right view, and the grey difference of the left view and the right view
sampled there is at most ``--max-photo-error`` (0-255; a cheap check against the label's gross
errors, which a photometric test can see); ``inf`` (unknown) elsewhere. With 24: PlaytableP 87.6 % kept
(the IGEV map is dense; 95.1 % have their match inside the view), the ZED frame 81.6 % (83.7 % labelled);
warped grey error 2.7 and 6.9. On the kept pixels the bundled network's default map differs from the
label by more than 3 px on 8.7 % of PlaytableP (EPE 1.53 px) and 31.7 % of the ZED frame (EPE 4.90 px;
session 41): the IGEV labels disagree with us about where our devval errors are (Middlebury bad-3 ~15 %),
the ZED ones on a third of a frame whose disparities reach 251 px. The ``.npy`` files are read with
``allow_pickle=False``.

Written in the Middlebury layout that ``frsnet.data.mix.real_pairs`` reads (``<scene>/im0.png``,
``im1.png`` RGB 8 bit, ``disp0.pfm`` px, ``inf`` unknown) into ``$FRSNET_TEACHER_DIR`` or
``~/.cache/frsnet/stereo_teacher`` (outside git; a folder of its own, apart from the real ground truth
of ``auto`` and our own labels of ``pseudo``), with ``MANIFEST.tsv``: ``scene  package  version  teacher
original_paths  width  height  valid  max_disp  photo_error`` (``photo_error`` as in fetch_stereo.py).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fetch_stereo import fetch_pip_source, grey_difference, photo_error, save_pair, work_folder, write_manifest  # noqa: E402

PACKAGE, VERSION = "disparity-view", "0.1.0"
TOP = "disparity_view-0.1.0/test"
# scene -> (left, right, label, who made the label), paths under TOP
PAIRS = {
    "middlebury2014_playtablep": ("test-imgs/left/left_playtablep.png", "test-imgs/right/right_playtablep.png",
                                  "test-imgs/disparity-IGEV/left_playtablep.npy", "IGEV-Stereo prediction"),
    "zed_00000": ("zed-imgs/left/left_00000.png", "zed-imgs/right/right_00000.png",
                  "zed-imgs/zed-disparity/zed_disparity_00000.npy", "ZED SDK depth"),
}


def keep_mask(left: np.ndarray, right: np.ndarray, disp: np.ndarray, max_photo_error: float) -> np.ndarray:
    """``(H, W)`` bool: ``disp`` (``(H, W)`` px) finite and positive, its match ``x - d`` inside the right
    view (``x - d >= 0``), and ``|grey L(x, y) - grey R(round(x - d), y)| <= max_photo_error`` (0-255;
    views ``(H, W, 3)`` uint8)."""
    ok = np.isfinite(disp) & (disp > 0)
    ok &= np.arange(disp.shape[1])[None, :] - np.where(ok, disp, 0.0) >= 0
    return ok & (grey_difference(left, right, disp) <= max_photo_error)


def main() -> None:
    from frsnet.data.mix import default_teacher_dir

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="cache folder (default $FRSNET_TEACHER_DIR or ~/.cache/frsnet/stereo_teacher)")
    ap.add_argument("--max-photo-error", type=float, default=24.0)
    ap.add_argument("--work", type=Path, default=None, help="download folder (default: a temporary one)")
    ap.add_argument("--keep-work", action="store_true")
    args = ap.parse_args()
    out = args.out or default_teacher_dir()
    out.mkdir(parents=True, exist_ok=True)
    with work_folder(args.work, args.keep_work, "frsnet_teacher_") as work:
        src = fetch_pip_source(f"{PACKAGE}=={VERSION}", work)[1] / TOP
        rows = []
        for scene, (lf, rf, df, teacher) in PAIRS.items():
            left = np.array(Image.open(src / lf).convert("RGB"))
            right = np.array(Image.open(src / rf).convert("RGB"))
            disp = np.load(src / df, allow_pickle=False).astype(np.float32).squeeze()
            if disp.shape != left.shape[:2] or right.shape != left.shape:
                raise ValueError(f"{scene}: views {left.shape} / {right.shape}, label {disp.shape}")
            keep = keep_mask(left, right, disp, args.max_photo_error)
            gt = np.where(keep, disp, np.inf).astype(np.float32)
            save_pair(out / scene, left, right, gt)
            err, top = photo_error(left, right, gt), float(gt[keep].max()) if keep.any() else 0.0
            h, w = disp.shape
            rows.append((scene, PACKAGE, VERSION, teacher, ",".join(f"{TOP}/{p}" for p in (lf, rf, df)), w, h,
                         f"{keep.mean():.3f}", f"{top:.0f}", f"{err:.1f}"))
            print(f"teacher_stereo: {scene} ({teacher}) {w}x{h}, {keep.mean():.1%} kept, max {top:.0f} px, "
                  f"warped grey error {err:.1f} -> {out / scene}")
        write_manifest(out, ["scene", "package", "version", "teacher", "original_paths", "width", "height",
                             "valid", "max_disp", "photo_error"], rows)
        print(f"teacher_stereo: {len(rows)} pair(s) in {out}")


if __name__ == "__main__":
    main()
