"""``frsnet calibrate LEFT RIGHT --board 9x6 --square 25 --unit mm -o stereo.yml``: a stereo rig's
calibration from chessboard pairs (:mod:`frsnet.calibrate`), the file ``frsnet predict --rectify`` reads.

LEFT RIGHT: two folders of images paired by sorted name, or a pair list (as ``frsnet predict``); with
``--side-by-side`` one folder of images holding both views. ``--board`` counts the board's *inner*
corners (a board of 10 x 7 squares has 9 x 6). Writes ``FILE`` and ``<stem>_check.png`` (the first pair
rectified, side by side, a green line every 32 rows). Prints the pairs used, the stereo RMS reprojection error,
the focal length and the baseline, and the worst pairs; exit 1 when the RMS is above
:data:`frsnet.calibrate.GOOD_RMS_PX` (the file is written all the same).
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from frsnet.cli.common import CLIError


def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="stereo rig calibration from chessboard pairs (for predict --rectify)",
                       description="Calibrate a stereo rig from pairs of chessboard views: LEFT RIGHT folders "
                                   "paired by sorted file name, or a text file of 'left right' lines.")
    p.add_argument("left", metavar="LEFT", help="folder of left views, or a pair-list file")
    p.add_argument("right", metavar="RIGHT", nargs="?", help="folder of right views (omit for a pair list)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="calibration file to write (.yml or .xml)")
    p.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="inner corners of the chessboard, e.g. 9x6 (a board of 10 x 7 squares)")
    p.add_argument("--square", required=True, type=float, metavar="SIZE", help="side of one square, in --unit")
    p.add_argument("--unit", default="mm", choices=["m", "cm", "mm"], help="unit of --square (default mm)")
    p.add_argument("--side-by-side", action="store_true", help="each image holds both views, left half first")
    p.add_argument("--fit-k3", action="store_true",
                   help="also fit the third radial distortion term (wide-angle lenses; default: fixed at 0)")
    p.set_defaults(func=run)


def _board(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX×,]\s*(\d+)\s*", text)
    if not m:
        raise CLIError(f"--board {text!r}: give the inner corners as COLSxROWS, e.g. 9x6")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2:
        raise CLIError(f"--board {text}: at least 2x2 inner corners")
    return cols, rows


def run(args) -> int:
    from tqdm import tqdm

    from frsnet.calibrate import GOOD_RMS_PX, CalibrationError, calibrate_stereo
    from frsnet.io.images import ImageReadError, read_image

    from .guards import check_number
    from .predict_io import collect_pairs, split_side_by_side

    cols, rows = _board(args.board)
    check_number("--square", args.square, low=0, low_open=True)
    out = Path(args.output)
    if out.suffix.lower() not in (".yml", ".yaml", ".xml"):
        raise CLIError(f"-o {out}: the calibration file must end in .yml, .yaml or .xml")
    if out.is_dir():
        raise CLIError(f"-o {out}: is a directory")
    if not out.parent.is_dir():
        raise CLIError(f"-o {out}: {out.parent} is not a folder")
    pairs = collect_pairs(args.left, args.right, args.side_by_side)
    if any(out.resolve() == Path(p).resolve() for pair in pairs for p in pair):
        raise CLIError(f"-o {out}: is one of the input images")

    def images():
        for lp, rp in pairs:
            try:
                if args.side_by_side:
                    yield split_side_by_side(read_image(lp, compact=True))
                else:
                    yield read_image(lp, compact=True), read_image(rp, compact=True)
            except ImageReadError as exc:
                raise CLIError(str(exc)) from None

    bar = lambda it: tqdm(it, total=len(pairs), desc="corners", unit="pair", file=sys.stderr)  # noqa: E731
    try:
        cal = calibrate_stereo(images(), cols, rows, args.square, args.unit, progress=bar, fit_k3=args.fit_k3,
                               names=[str(lp) for lp, _ in pairs])
    except CalibrationError as exc:
        raise CLIError(str(exc)) from None
    tmp = out.with_name(f".{out.stem}.tmp{os.getpid()}{out.suffix}")
    try:
        cal.write(tmp)
        os.replace(tmp, out)
    except (OSError, CalibrationError) as exc:
        tmp.unlink(missing_ok=True)
        raise CLIError(f"-o {out}: cannot write ({getattr(exc, 'strerror', None) or exc})") from None
    check = out.with_name(f"{out.stem}_check.png")  # the first used pair, rectified, with lines along the rows
    try:
        from PIL import Image

        from frsnet.rectify import Rectifier, rectification_preview, read_rig

        lp, rp = pairs[cal.used[0]]
        views = (split_side_by_side(read_image(lp, compact=True)) if args.side_by_side
                 else (read_image(lp, compact=True), read_image(rp, compact=True)))
        Image.fromarray(rectification_preview(*views, Rectifier(read_rig(out)))).save(check)
    except (OSError, ImageReadError) as exc:
        print(f"frsnet: warning: {check}: not written ({getattr(exc, 'strerror', None) or exc})", file=sys.stderr)
    worst = sorted(zip(cal.pair_rms, cal.used), reverse=True)[:3]
    names = ", ".join(f"{Path(pairs[i][0]).name} {e:.2f} px" for e, i in worst)
    print(f"frsnet calibrate: {len(cal.used)}/{len(pairs)} pairs with the {cols}x{rows} board in both views; "
          f"RMS reprojection error {cal.rms:.3f} px; focal {cal.p1[0, 0]:.1f} px (rectified), baseline "
          f"{cal.baseline:.4g} {cal.unit}, image {cal.size[0]}x{cal.size[1]} -> {out} (and {check.name}: the "
          "first pair rectified, a scene point on one green line in both halves)")
    print(f"worst pairs: {names}")
    if cal.rms > GOOD_RMS_PX:
        print(f"frsnet: warning: RMS {cal.rms:.2f} px is above {GOOD_RMS_PX:g} px: leave out the worst pairs, or "
              "take sharper views of a flat board in more poses", file=sys.stderr)
        return 1
    return 0
