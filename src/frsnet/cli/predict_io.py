"""The inputs and outputs of ``frsnet predict``: pair lists, output names and folders, and writing
every output of a pair all-or-nothing (the command itself: :mod:`frsnet.cli.predict`)."""
from __future__ import annotations

import os
import shlex
import tempfile
from pathlib import Path

from frsnet.io.png16 import MAX_DISPARITY as KITTI_MAX_PX  # 255.996 px

from .common import CLIError, resolve_weights


class PairError(Exception):
    """One pair failed (message names the file and the reason)."""


# ------------------------------------------------------------------------------------ pairs
def _read_pair_list(path: Path) -> list[tuple[Path, Path]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CLIError(f"{path}: cannot read pair list ({getattr(exc, 'strerror', None) or exc})") from None
    pairs = []
    for no, line in enumerate(text.splitlines(), 1):
        try:
            parts = shlex.split(line, comments=True)
        except ValueError as exc:
            raise CLIError(f"{path}:{no}: {exc}") from None
        if not parts:
            continue
        if len(parts) != 2:
            raise CLIError(f"{path}:{no}: expected 'left right', got {len(parts)} fields")
        pairs.append(tuple(p if Path(p).is_absolute() else path.parent / p for p in map(Path, parts)))
    if not pairs:
        raise CLIError(f"{path}: pair list has no 'left right' lines")
    return pairs


def collect_pairs(left: str, right: str | None, side_by_side: bool = False) -> list[tuple[Path, Path]]:
    """The ``(left, right)`` image paths a command line names (see the module doc); with
    ``side_by_side`` each image (LEFT, or every image of the folder LEFT) is a pair: ``(path, path)``."""
    from frsnet.io.images import list_images

    lp = Path(left)
    if side_by_side:
        if right is not None:
            raise CLIError("--side-by-side takes one image or one folder of images (each holds both views)")
        if lp.is_dir():
            images = list_images(lp)
            if not images:
                raise CLIError(f"{lp}: no images found (png, jpg, ppm, pgm, tif, bmp)")
            return [(p, p) for p in images]
        if not lp.exists():
            raise CLIError(f"{lp}: no such file")
        return [(lp, lp)]
    if right is None:
        if lp.is_dir():
            raise CLIError(f"{lp}: is a directory; give the RIGHT directory too")
        if not lp.exists():
            raise CLIError(f"{lp}: no such file")
        from frsnet.io.images import IMAGE_EXTENSIONS

        if lp.suffix.lower() in IMAGE_EXTENSIONS:
            raise CLIError(f"{lp}: one image is not a pair; give LEFT RIGHT images, two folders, "
                           "or a text file of 'left right' lines")
        return _read_pair_list(lp)
    rp = Path(right)
    if lp.is_dir() or rp.is_dir():
        if not (lp.is_dir() and rp.is_dir()):
            d, f = (lp, rp) if lp.is_dir() else (rp, lp)
            raise CLIError(f"{d} is a directory but {f} is not; give two directories or two images")
        lefts, rights = list_images(lp), list_images(rp)
        if not lefts:
            raise CLIError(f"{lp}: no images found (png, jpg, ppm, pgm, tif, bmp)")
        if len(lefts) != len(rights):
            raise CLIError(f"{lp} has {len(lefts)} images but {rp} has {len(rights)}; pairs are matched by sorted name")
        return list(zip(lefts, rights))
    return [(lp, rp)]


def view_size(path: Path, side_by_side: bool = False) -> tuple[int, int]:
    """``(height, width)`` of one view of the image file ``path`` (from its header): the image's, or
    with ``side_by_side`` that of its left half (:func:`split_side_by_side`)."""
    from frsnet.io.images import image_size

    h, w = image_size(path)
    return (h, w // 2) if side_by_side else (h, w)


def split_side_by_side(image):
    """``(H, W[, C])`` holding the left view in its left half and the right view in its right half →
    ``(left, right)``, each ``(H, W // 2[, C])`` (an odd width's middle column belongs to neither)."""
    w = image.shape[1]
    if w < 2:
        raise ValueError(f"a side-by-side image needs at least 2 columns, got {w}")
    return image[:, : w // 2].copy(), image[:, w - w // 2 :].copy()


def output_names(lefts: list[Path]) -> list[str]:
    """Output base names: the left image's stem, made unique with its parent folders where needed."""
    stems = [p.stem for p in lefts]
    if len(set(stems)) == len(stems):
        return stems
    names = []
    for p, s in zip(lefts, stems):
        if stems.count(s) == 1:
            names.append(s)
            continue
        # e.g. Middlebury lists: many scenes/im0.png -> Motorcycle_im0, Piano_im0
        rest = [q for q, t in zip(lefts, stems) if t == s]
        common = Path(os.path.commonpath([str(q.resolve().parent) for q in rest]))
        rel = p.resolve().with_suffix("").relative_to(common)
        names.append("_".join(rel.parts))
    if len(set(names)) != len(names):  # same path listed twice: number them
        names = [f"{i:05d}_{n}" for i, n in enumerate(names)]
    return names


# ------------------------------------------------------------------------------------ output
def prepare_output_dir(out: Path) -> bool:
    """Create ``out`` if needed and check that it is writable; returns whether it was created.

    Temporary files a killed run left there are removed.
    """
    from frsnet.io.atomic import clean_stale_temps

    if out.exists() and not out.is_dir():
        raise CLIError(f"{out}: output path exists and is not a directory")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        clean_stale_temps(out)
        fd, probe = tempfile.mkstemp(prefix=".frsnet-write-test.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CLIError(f"{out}: output directory is not writable ({exc.strerror or exc})") from None
    return created


def prepare_output_dir_no_clean(out: Path) -> None:
    """:func:`prepare_output_dir` for the other ranks of a sharded run: the folder exists and is
    writable; temporary files are left alone (they may be another rank's work in progress)."""
    if not out.is_dir():
        raise CLIError(f"{out}: output directory is missing")


def _remove_if_empty(path: Path) -> None:
    try:
        path.rmdir()
    except OSError:
        pass


def rectifier_for(args, pairs):
    """``(rectifier, depth)``: the :class:`~frsnet.rectify.Rectifier` of ``--rectify`` and the depth
    calibration of the rectified cameras (``None``, ``None`` without it; depth ``None`` for an OpenCV
    file without ``--calib-unit``). Both are worked out here for the first pair's size, so a
    calibration that does not fit fails before any work."""
    if getattr(args, "rectify", None) is None:
        return None, None
    if args.rectify == ["auto"]:  # no calibration: the right view's rows aligned to the left's
        from frsnet.row_align import RowAligner

        return RowAligner(reuse=bool(getattr(args, "sequence", False))), None  # a video: one fit, every frame
    from frsnet.io.images import ImageReadError
    from frsnet.rectify import Rectifier, RectifyError

    if len(args.rectify) > 2:
        raise CLIError(f"--rectify takes one or two calibration files, got {len(args.rectify)}")
    if args.calib is not None or args.focal is not None or args.baseline is not None:
        raise CLIError("--rectify gives depth from the rectified cameras: leave out --calib / --focal / --baseline")
    depth = None
    try:
        rect = Rectifier(args.rectify, getattr(args, "calib_unit", None))
        if pairs:
            h, w = view_size(pairs[0][0], getattr(args, "side_by_side", False))
            depth = rect.depth_calibration(w, h)
    except RectifyError as exc:
        raise CLIError(f"--rectify: {exc}") from None
    except ImageReadError:  # reported with the pair, as without --rectify
        pass
    return rect, depth


def _depth_source(args):
    """``None`` or a dict with focal, baseline (m), doffs and optional cx, cy, fy."""
    from frsnet.io.calib import CalibError, read_calib

    if getattr(getattr(args, "rectifier", None), "moves_left", False):  # rectifier_for refused --calib / --focal
        if args.rectified_depth is None and args.ply:
            raise CLIError("--ply needs depth: with an OpenCV --rectify file, give --calib-unit")
        return args.rectified_depth
    if args.calib is not None:
        if args.focal is not None or args.baseline is not None:
            raise CLIError("give either --calib or --focal/--baseline, not both")
        try:
            return read_calib(args.calib, getattr(args, "calib_unit", None))
        except CalibError as exc:
            raise CLIError(str(exc)) from None
    if getattr(args, "calib_unit", None) is not None:
        raise CLIError("--calib-unit goes with an OpenCV --calib file")
    if (args.focal is None) != (args.baseline is None):
        raise CLIError("depth needs both --focal and --baseline (or --calib)")
    if args.focal is None:
        if args.ply:
            raise CLIError("--ply needs depth: give --focal and --baseline, or --calib")
        return None
    return {"focal": args.focal, "baseline": args.baseline, "doffs": args.doffs, "cx": None, "cy": None, "fy": None}


def output_paths(out: Path, name: str, args, depth_src) -> list[Path]:
    """Every file one pair writes, in the order :func:`write_outputs` publishes them."""
    suffixes = ["_disp.png", "_disp.pfm", "_disp_color.png"] + (["_disp.npy"] if args.npy else [])
    if getattr(getattr(args, "rectifier", None), "moves_left", False):
        suffixes += ["_left_rect.png"]
    if args.confidence:
        suffixes += ["_conf.png", "_conf.pfm"]
    if depth_src is not None:
        suffixes += ["_depth.pfm", "_depth.png"] + (["_cloud.ply"] if args.ply else [])
    return [out / f"{name}{s}" for s in suffixes]


def check_destinations(out: Path, todo, args, depth_src) -> None:
    """Before any work: no output is an input (by name, symlink or hard link), none is a folder."""
    from .guards import refuse_overwriting_inputs

    dests = [p for _lp, _rp, name in todo for p in output_paths(out, name, args, depth_src)]
    inputs = [p for lp, rp, _name in todo for p in (lp, rp)]
    rect_files = [p for p in (getattr(args, "rectify", None) or []) if p != "auto"]
    inputs += [args.calib, args.left if args.right is None and not getattr(args, "side_by_side", False) else None, *rect_files]
    w = resolve_weights(args.weights)
    inputs.append(w if w not in (None, "default") else None)
    refuse_overwriting_inputs(dests, inputs, hint="choose another -o folder")
    for p in dests:
        if p.is_dir():
            raise CLIError(f"{p}: a directory is in the way of an output file")


def write_outputs(out: Path, name: str, disp, left_rgb, args, depth_src, conf=None) -> tuple[list[Path], float, bool]:
    """Write every output of one pair all-or-nothing; returns ``(paths, vmax, clipped in the PNG)``.

    ``conf``: ``(H, W)`` confidence in [0, 1] or None; with ``--min-confidence`` the disparity below it
    is 0 (invalid) before anything is written."""
    import numpy as np
    from PIL import Image, PngImagePlugin

    from frsnet.io.atomic import StagedOutputs
    from frsnet.io.calib import disparity_to_depth
    from frsnet.io.colormap import colorize
    from frsnet.io.pfm import write_pfm
    from frsnet.io.ply import depth_to_points, encode_ply
    from frsnet.io.png16 import depth_to_uint16, disparity_to_uint16, encode_png16

    if conf is not None and args.min_confidence is not None:
        disp = np.where(conf >= args.min_confidence, disp, 0.0).astype(np.float32)
    color, vmax = colorize(disp, vmax=args.vmax)
    if args.vmax is None and not (disp > 0).any():
        vmax = 0.0  # nothing valid: report an empty range rather than colorize's placeholder
    clipped = bool((disp > KITTI_MAX_PX).any())  # saturates in the PNG, kept in the PFM
    with StagedOutputs() as staged:
        Path(staged.stage(out / f"{name}_disp.png")).write_bytes(encode_png16(disparity_to_uint16(disp)))
        write_pfm(staged.stage(out / f"{name}_disp.pfm"), disp)
        info = PngImagePlugin.PngInfo()
        info.add_text("frsnet.colormap", "ember")
        info.add_text("frsnet.range_px", f"0 {vmax:.6g}")  # 0 0 = no pixel had a disparity
        Image.fromarray(color).save(staged.stage(out / f"{name}_disp_color.png"), format="PNG", pnginfo=info)
        if getattr(getattr(args, "rectifier", None), "moves_left", False):  # the rectified left view (the map's)
            rgb = left_rgb if left_rgb.dtype == np.uint8 else np.round(np.clip(left_rgb, 0, 1) * 255).astype(np.uint8)
            Image.fromarray(rgb).save(staged.stage(out / f"{name}_left_rect.png"), format="PNG")
        if args.npy:
            with open(staged.stage(out / f"{name}_disp.npy"), "wb") as f:
                np.save(f, disp.astype(np.float32, copy=False))
        if conf is not None and args.confidence:
            q = np.round(np.clip(conf, 0.0, 1.0) * 65535.0).astype(np.uint16)
            Path(staged.stage(out / f"{name}_conf.png")).write_bytes(encode_png16(q))
            write_pfm(staged.stage(out / f"{name}_conf.pfm"), conf.astype(np.float32))
        if depth_src is not None:
            depth = disparity_to_depth(disp, depth_src["focal"], depth_src["baseline"], depth_src.get("doffs") or 0.0)
            write_pfm(staged.stage(out / f"{name}_depth.pfm"), depth)
            Path(staged.stage(out / f"{name}_depth.png")).write_bytes(encode_png16(depth_to_uint16(depth)))
            if args.ply:
                pts, cols = depth_to_points(depth, left_rgb, depth_src["focal"], depth_src.get("cx"),
                                            depth_src.get("cy"), depth_src.get("fy"))
                Path(staged.stage(out / f"{name}_cloud.ply")).write_bytes(encode_ply(pts, cols))
    return staged.written, vmax, clipped


