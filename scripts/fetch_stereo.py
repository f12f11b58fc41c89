"""Fetch real stereo pairs with ground truth for training (``data.real``) from Debian's ``opencv-doc``.

    python scripts/fetch_stereo.py [--out DIR] [--keep-work]

``apt-get download opencv-doc`` (nothing is installed; ~96 MB), ``dpkg-deb -x``, and each pair of
``PAIRS`` found under ``/usr/share/doc/opencv-doc/examples/data`` is written in the Middlebury
layout that ``frsnet.data.datasets.MiddleburyDataset`` reads: ``<scene>/im0.png``, ``im1.png``
(the shipped JPEGs decoded, RGB), ``disp0.pfm`` (px of the full image, ``inf`` where the ground
truth is 0 = unknown). Output (outside git): ``$FRSNET_STEREO_DIR`` or ``~/.cache/frsnet/stereo``,
with ``MANIFEST.tsv``: ``scene  package  version  original_paths  width  height  valid  max_disp
photo_error``. ``photo_error`` is the mean absolute grey difference (0-255) between the left view
and the right view warped by the ground truth, a check that the disparity units are right (Aloe:
about 9, against about 34 unwarped).

What ships there: Middlebury 2006 *Aloe* at full size (1282x1110, 8-bit disparities in px; Scharstein
and Pal, CVPR 2007). It is not one of ``../shared/devval``'s pairs (devval holds 22 other scenes of
Middlebury 2005/2006). The pictures ``left.jpg``/``right.jpg`` and ``left01..14``/``right01..14``
are unrectified calibration views without ground truth and are not used.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fetch_photos import unpack  # noqa: E402

PACKAGE = "opencv-doc"
DATA = "usr/share/doc/opencv-doc/examples/data"
# scene -> (left, right, ground truth, the ground truth's px per stored unit)
PAIRS = {"middlebury2006_aloe": ("aloeL.jpg", "aloeR.jpg", "aloeGT.png", 1.0)}


def default_out() -> Path:
    return Path(os.environ.get("FRSNET_STEREO_DIR") or Path.home() / ".cache" / "frsnet" / "stereo")


def photo_error(left: np.ndarray, right: np.ndarray, disp: np.ndarray) -> float:
    """Mean ``|L(x, y) - R(x - d, y)|`` of the grey views (0-255) over the finite ``disp`` pixels,
    ``R`` sampled at the nearest column."""
    gl, gr = left.astype(np.float64).mean(2), right.astype(np.float64).mean(2)
    h, w = gl.shape
    ok = np.isfinite(disp)
    xs = np.clip(np.round(np.arange(w)[None, :] - np.where(ok, disp, 0)).astype(int), 0, w - 1)
    return float(np.abs(gl - gr[np.arange(h)[:, None], xs])[ok].mean())


def main() -> None:
    from frsnet.io.pfm import write_pfm

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="cache folder (default $FRSNET_STEREO_DIR or ~/.cache/frsnet/stereo)")
    ap.add_argument("--work", type=Path, default=None, help="download/extract folder (default: a temporary one)")
    ap.add_argument("--keep-work", action="store_true", help="keep the downloaded .deb and the extracted tree")
    args = ap.parse_args()
    out = args.out or default_out()
    out.mkdir(parents=True, exist_ok=True)
    work = args.work or Path(tempfile.mkdtemp(prefix="frsnet_stereo_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        version, tree, _ = unpack(PACKAGE, work)
        rows = []
        for scene, (lf, rf, gf, unit) in PAIRS.items():
            src = tree / DATA
            if not all((src / f).is_file() for f in (lf, rf, gf)):
                print(f"fetch_stereo: {scene}: {lf}/{rf}/{gf} not in {PACKAGE} {version}, skipped", file=sys.stderr)
                continue
            left = np.asarray(Image.open(src / lf).convert("RGB"))
            right = np.asarray(Image.open(src / rf).convert("RGB"))
            gt = np.asarray(Image.open(src / gf).convert("L")).astype(np.float32) * unit
            disp = np.where(gt > 0, gt, np.inf).astype(np.float32)
            sd = out / scene
            sd.mkdir(parents=True, exist_ok=True)
            Image.fromarray(left).save(sd / "im0.png")
            Image.fromarray(right).save(sd / "im1.png")
            write_pfm(sd / "disp0.pfm", disp)
            ok = np.isfinite(disp)
            err = photo_error(left, right, disp)
            rows.append((scene, PACKAGE, version, f"{DATA}/{lf},{rf},{gf}", left.shape[1], left.shape[0],
                         f"{ok.mean():.3f}", f"{disp[ok].max():.0f}", f"{err:.1f}"))
            print(f"fetch_stereo: {scene} {left.shape[1]}x{left.shape[0]}, {ok.mean():.1%} valid, "
                  f"max {disp[ok].max():.0f} px, warped grey error {err:.1f} -> {sd}")
        with open(out / "MANIFEST.tsv", "w") as f:
            f.write("scene\tpackage\tversion\toriginal_paths\twidth\theight\tvalid\tmax_disp\tphoto_error\n")
            for r in rows:
                f.write("\t".join(str(x) for x in r) + "\n")
        print(f"fetch_stereo: {len(rows)} pair(s) in {out}")
    finally:
        if not args.keep_work and args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
