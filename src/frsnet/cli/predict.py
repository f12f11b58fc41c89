"""``frsnet predict``: disparity (and optionally depth and a point cloud) for rectified stereo pairs.

Inputs: ``LEFT RIGHT`` image files (one pair), two directories (paired by sorted file name), or a
single text file of ``left right`` lines (relative paths are relative to that file; ``#`` starts a
comment; quote paths containing spaces); with ``--side-by-side`` one image (or a folder of images)
holding both views side by side. Raw camera pairs are rectified first with ``--rectify``
(:mod:`frsnet.rectify`). Outputs per pair, named after the left image ``NAME``:

    NAME_disp.png        16-bit PNG, KITTI convention (value = disparity * 256, 0 = invalid)
    NAME_disp.pfm        float32 PFM disparity in px
    NAME_disp_color.png  the "ember" colour map over [0, vmax] px (vmax printed, or --vmax)
    NAME_disp.npy        float32 (H, W) disparity (with --npy)
    NAME_depth.pfm       float32 depth in metres, 0 = no depth (with --focal/--baseline or --calib)
    NAME_depth.png       16-bit depth in millimetres, 0 = no depth or beyond 65.535 m
    NAME_cloud.ply       coloured binary PLY point cloud in metres (with --ply)
    NAME_conf.png        16-bit PNG confidence (value = confidence * 65535; with --confidence)
    NAME_conf.pfm        float32 PFM confidence in [0, 1] (with --confidence)
    NAME_left_rect.png   the rectified left view the disparity belongs to (with --rectify)

``--min-confidence T`` sets the disparity of pixels whose confidence is below ``T`` to 0 (= invalid) in
every output (disparity, colour preview, depth, point cloud); docs/confidence.md says what the
confidence is made of and how well it ranks errors.

``--sequence``: the pairs are the frames of a video in order (two folders sorted by name, or a pair
list); each frame's disparity goes through a temporal filter with the previous frame's, moved by the
frames' estimated pan (``frsnet.models.temporal``); ``--sequence-seed`` also seeds each frame's iCFR
loop from it (one pass a frame); nothing is carried over the first frame, a scene change or a failed
frame (``frsnet.models.sequence``); ``--no-temporal-filter`` turns the filter off.

Before the first pair (every pair with ``--pair-check all``, none with ``none``) a feature-match check
(:mod:`frsnet.pair_check`) warns when the views look swapped or not rectified; it never changes the
output.

``--skip-existing`` leaves out the pairs whose outputs all exist already, so a stopped batch resumes.
Launched by ``torchrun --nproc_per_node N -m frsnet.cli.main predict ...`` (one or several nodes, the
standard rendezvous), the pairs are split across the ranks (pair ``i`` goes to rank ``i mod N``, one
device per rank: ``cuda:LOCAL_RANK`` or the CPU), every pair is written exactly once, and rank 0 prints
the summary of all ranks. A pair that fails there never stops the other ranks: it is reported in the
summary and the exit status is 1 (as with ``--keep-going``).

Every pair's files are written to temporary names and renamed together (rolled back if a rename
fails), so a failure never leaves half-written output; no output may be the same file as an input
(checked, like the numbers and the destinations, before any work). Disparities above 255.996 px
saturate in the 16-bit PNG (a warning says so); the PFM keeps them. Errors: one line on stderr, exit
status 2; with ``--keep-going`` a batch skips bad pairs, lists them in the summary and exits with
status 1.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from .common import (
    CLIError,
    add_device_options,
    add_model_options,
    add_pass_options,
    add_resize_options,
    check_pass_options,
    graph_passes,
    resolve_device,
    resolve_hybrid_arg,
    wrap_passes,
)
from .guards import check_number
from .predict_models import apply_max_disp_hint, load_onnx_model, load_torch_model


def add_parser(sub) -> None:
    p = sub.add_parser(
        "predict",
        help="disparity / depth / point cloud for stereo pairs",
        description="Predict disparity for rectified stereo pairs (or raw ones with --rectify): LEFT RIGHT "
        "image files, two directories paired by sorted file name, or one text file of 'left right' lines.",
    )
    p.add_argument("left", metavar="LEFT", help="left image, directory of left images, or a pair-list file")
    p.add_argument("right", metavar="RIGHT", nargs="?", help="right image or directory (omit for a pair list)")
    p.add_argument("-o", "--output", required=True, metavar="OUT_DIR", help="output directory (created)")
    p.add_argument("--npy", action="store_true", help="also write NAME_disp.npy (float32)")
    p.add_argument("--vmax", type=float, default=None, metavar="PX",
                   help="disparity at the top of the colour map (default: each image's maximum)")
    g = p.add_argument_group("depth (needs --focal and --baseline, --calib, or a --rectify calibration)")
    g.add_argument("--focal", type=float, default=None, metavar="PIX", help="focal length in px (full resolution)")
    g.add_argument("--baseline", type=float, default=None, metavar="M", help="stereo baseline in metres")
    g.add_argument("--doffs", type=float, default=0.0, metavar="PIX",
                   help="x-difference of the principal points, cx_right - cx_left (default 0)")
    g.add_argument("--calib", default=None, metavar="FILE",
                   help="Middlebury calib.txt, KITTI calibration file, the right camera's ROS camera_info YAML, or "
                        "an OpenCV FileStorage file with P1/P2 or Q (instead of --focal/--baseline)")
    g.add_argument("--calib-unit", default=None, choices=["m", "cm", "mm"],
                   help="the baseline's unit in an OpenCV --calib or --rectify file (that of the calibration "
                        "target; required there for depth, the other formats state theirs)")
    g.add_argument("--ply", action="store_true", help="also write a coloured point cloud NAME_cloud.ply")
    rg = p.add_argument_group("raw camera images (docs/cameras.md)")
    rg.add_argument("--rectify", nargs="+", default=None, metavar="FILE",
                   help="the pairs are raw camera images: rectify them first with the rig's calibration, an OpenCV "
                        "file of frsnet calibrate or cv2.stereoCalibrate (M1 D1 M2 D2 R T; stereo_calib's intrinsics.yml and "
                        "extrinsics.yml), or the left and the right camera's ROS camera_info YAML; writes "
                        "NAME_left_rect.png, the view the disparity belongs to, and depth from the rectified "
                        "cameras (frsnet/rectify.py). 'auto': no calibration, the right view's rows aligned to "
                        "the left's from feature matches (vertical shift and roll; frsnet/row_align.py)")
    c = p.add_argument_group("confidence (docs/confidence.md)")
    c.add_argument("--confidence", action="store_true",
                   help="also write NAME_conf.png (16-bit) and NAME_conf.pfm: per-pixel confidence in [0, 1]")
    c.add_argument("--lr-check", action="store_true",
                   help="left-right consistency check: a second prediction on the mirrored pair (about twice "
                        "the time); pixels whose views disagree are refilled, the final median trusts agreeing "
                        "neighbours more, and the confidence uses it (docs/predict.md)")
    c.add_argument("--sgbm-check", action="store_true",
                   help="rank the confidence first by OpenCV SGBM's verdict (agrees within 3 px, rejected the "
                        "pixel, contradicts), then by the cues; with --confidence or --min-confidence "
                        "(docs/confidence.md)")
    c.add_argument("--min-confidence", type=float, default=None, metavar="T",
                   help="mark pixels with confidence below T (in [0, 1]) invalid (0) in every output")
    p.add_argument("--side-by-side", action="store_true",
                   help="each image holds both views, the left one in its left half (USB stereo cameras, ZED): "
                        "LEFT is one such image or a folder of them, no RIGHT")
    p.add_argument("--pair-check", default="first", choices=["first", "all", "none"],
                   help="warn when a pair looks swapped or not rectified (feature matches, tenths of a second a "
                        "pair; frsnet/pair_check.py): for the first pair (default), every pair, or none")
    p.add_argument("--keep-going", action="store_true",
                   help="in a batch, skip pairs that fail, report them at the end, exit 1")
    p.add_argument("--skip-existing", action="store_true",
                   help="leave out pairs whose output files all exist (resume a stopped batch)")
    p.add_argument("--sequence", action="store_true",
                   help="the pairs are the frames of a video, in order: each frame's disparity is filtered with "
                        "the previous frame's, moved by the estimated pan (nothing is carried over a scene change)")
    p.add_argument("--sequence-seed", action="store_true",
                   help="with --sequence: also seed each frame's iCFR loop from the previous frame (one pass a "
                        "frame: about 1.3x faster, can drift on long videos)")
    p.add_argument("--no-temporal-filter", action="store_true",
                   help="with --sequence: no temporal filter (each frame as predicted)")
    add_model_options(p)
    add_device_options(p)
    add_resize_options(p)
    p.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="memory the prediction may use on its device, e.g. 8G or 512M (the host's RAM, images "
                        "included, on a CPU; default: what is free). A pair that needs more is predicted in "
                        "overlapping tiles (docs/scaling.md)")
    p.add_argument("--halo", type=int, default=None, metavar="PX",
                   help="rows/columns each tile adds around its core when tiling (default 256; more is "
                        "closer to the whole-image result, slower)")
    add_pass_options(p)
    p.add_argument("--max-disp", type=float, default=None, metavar="PX",
                   help="the largest disparity you expect (px at the prediction resolution, after "
                        "--max-side): without --passes it picks them, one pass up to 64 px (more accurate "
                        "on such scenes), two above (docs/predict.md); a graph given with --onnx keeps its own")
    b = p.add_argument_group("backend (docs/deploy.md)")
    b.add_argument("--backend", default="torch", choices=["torch", "onnxruntime", "openvino"],
                   help="run the network in PyTorch (default) or as an ONNX graph (extras [onnx] / [openvino])")
    b.add_argument("--onnx", default=None, metavar="FILE.onnx",
                   help="the graph for --backend onnxruntime/openvino, from `frsnet export` (default: export "
                        "--model/--weights to a temporary file first)")
    p.set_defaults(func=run)


from .predict_io import (  # noqa: E402  (the pieces the command is made of)
    KITTI_MAX_PX,
    PairError,
    _depth_source,
    _remove_if_empty,
    check_destinations,
    collect_pairs,
    output_names,
    output_paths,
    prepare_output_dir,
    prepare_output_dir_no_clean,
    rectifier_for,
    split_side_by_side,
    view_size,
    write_outputs,
)


# ------------------------------------------------------------------------------------ sharding
def shard(items: list, rank: int, world_size: int) -> list:
    """The items rank ``rank`` of ``world_size`` handles: every ``world_size``-th from ``rank`` (disjoint
    across ranks, together exactly ``items``, in order)."""
    if world_size < 1 or not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} is not in a world of {world_size}")
    return items[rank::world_size]


# ------------------------------------------------------------------------------------ run
def _precheck(left: Path, right: Path, max_side, device, max_memory=None, side_by_side=False) -> int:
    """Cheap checks from the headers only: readable, same size, fits in memory (tiled if need be).
    Returns the network's memory budget for the pair (bytes)."""
    from frsnet.api import InsufficientMemoryError, check_memory
    from frsnet.io.images import ImageReadError

    try:
        lsize, rsize = view_size(left, side_by_side), view_size(right, side_by_side)
    except ImageReadError as exc:
        raise PairError(str(exc)) from None
    if lsize != rsize:
        raise PairError(
            f"{right}: size {rsize[1]}x{rsize[0]} differs from the left image {left} ({lsize[1]}x{lsize[0]})"
        )
    try:
        return check_memory(lsize[0], lsize[1], max_side, device, str(left), max_memory)
    except InsufficientMemoryError as exc:
        raise PairError(str(exc)) from None


def _warn_layout(lim, rim, left: Path) -> None:
    """A warning on stderr when the pair looks swapped or not rectified (:func:`frsnet.pair_check.check_pair`)."""
    from frsnet.pair_check import check_pair

    message = check_pair(lim, rim).message()
    if message:
        print(f"frsnet: warning: {left}: {message}", file=sys.stderr)


def _process(model, left: Path, right: Path, out: Path, name: str, args, device, depth_src):
    import torch

    from frsnet.api import predict_arrays
    from frsnet.io.images import ImageReadError, read_image

    sbs = getattr(args, "side_by_side", False)
    budget = _precheck(left, right, args.max_side, device, args.max_memory_bytes, sbs)
    if args.budgeted is not None:
        args.budgeted.budget = budget
    else:  # baselines and --sequence run whole
        from frsnet.api import InsufficientMemoryError, check_whole

        try:
            check_whole(*view_size(left, sbs), args.max_side, budget, str(left))
        except InsufficientMemoryError as exc:
            raise PairError(str(exc)) from None
    # FRSNet takes images as decoded (uint8 for 8-bit files: a quarter of float32, the same values)
    compact = args.budgeted is not None
    try:
        if sbs:
            lim, rim = split_side_by_side(read_image(left, compact))
        else:
            lim, rim = read_image(left, compact), read_image(right, compact)
    except ImageReadError as exc:
        raise PairError(str(exc)) from None
    except ValueError as exc:  # a side-by-side image one column wide
        raise PairError(f"{left}: {exc}") from None
    if lim.shape != rim.shape:
        raise PairError(f"{right}: size differs from the left image {left}")
    if getattr(args, "rectifier", None) is not None:
        from frsnet.rectify import RectifyError

        try:
            lim, rim = args.rectifier(lim, rim)
        except RectifyError as exc:
            raise PairError(f"{left}: {exc}") from None
        fit = getattr(args.rectifier, "last", None)  # --rectify auto: say what it did, for the first pair
        if fit is not None:
            args.aligned = getattr(args, "aligned", 0) + fit.applied
            if not getattr(args, "alignment_reported", False):
                print(f"frsnet: note: {left}: {fit.message()}", file=sys.stderr)
                args.alignment_reported = True
    if args.pair_check == "all" or (args.pair_check == "first" and not getattr(args, "pair_checked", False)):
        _warn_layout(lim, rim, left)
        args.pair_checked = True
    import warnings

    from frsnet.api import DegenerateInputWarning, InsufficientMemoryError
    from frsnet.models.tiling import TiledPredictionNotice

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DegenerateInputWarning)
            warnings.simplefilter("always", TiledPredictionNotice)
            disp = predict_arrays(model, lim, rim, device, args.precision, args.max_side)
            rim = None  # the outputs need the left image only (PLY colours)
        conf = None
        if isinstance(disp, tuple):
            disp, conf = disp
        for w in caught:
            if issubclass(w.category, DegenerateInputWarning):
                print(f"frsnet: warning: {left}: {w.message}", file=sys.stderr)
            elif issubclass(w.category, TiledPredictionNotice):
                print(f"frsnet: note: {left}: {w.message}", file=sys.stderr)
    except InsufficientMemoryError as exc:
        raise PairError(f"{left}: {exc}") from None
    except (torch.cuda.OutOfMemoryError, MemoryError):
        raise PairError(f"{left}: out of memory while predicting; try a smaller --max-memory or --max-side") from None
    except ValueError as exc:
        raise PairError(f"{left}: {exc}") from None
    try:
        return write_outputs(out, name, disp, lim, args, depth_src, conf)
    except OSError as exc:
        where = exc.filename or out
        raise PairError(f"{where}: cannot write outputs for {left} ({exc.strerror or exc})") from None


def run(args) -> int:  # CLIError -> exit 2 is handled by frsnet.cli.main
    from tqdm import tqdm

    check_number("--vmax", args.vmax, low=0, low_open=True)
    check_number("--focal", args.focal, low=0, low_open=True)
    check_number("--baseline", args.baseline, low=0, low_open=True)
    check_number("--doffs", args.doffs, allow_none=False)
    if args.max_side is not None and args.max_side < 8:
        raise CLIError(f"--max-side must be at least 8, got {args.max_side}")
    check_pass_options(args)
    check_number("--max-disp", args.max_disp, low=0, low_open=True)
    args.max_memory_bytes, args.budgeted = None, None
    if args.max_memory is not None:
        from frsnet.memory import parse_size

        try:
            args.max_memory_bytes = parse_size(args.max_memory)
        except ValueError as exc:
            raise CLIError(f"--max-memory: {exc}") from None
    if args.halo is not None and args.halo < 0:
        raise CLIError(f"--halo must be >= 0, got {args.halo}")
    if args.backend != "torch":
        if args.sequence or args.seed_method != "none":
            raise CLIError(f"--backend {args.backend} runs an exported graph: --sequence and --seed need --backend torch")
        graph_passes(args.passes)  # CLIError for auto, before any work: a graph runs fixed passes
        if args.onnx is not None and not Path(args.onnx).is_file():
            raise CLIError(f"--onnx {args.onnx}: no such file")
    elif args.onnx is not None:
        raise CLIError("--onnx needs --backend onnxruntime or openvino")
    import torch

    from frsnet.train.distributed import all_gather_object, barrier, cleanup, env_info, init_distributed

    info = env_info()
    if args.min_confidence is not None:
        check_number("--min-confidence", args.min_confidence, low=0, high=1)
    # what a hybrid does not combine with: an explicit --hybrid is refused, --hybrid auto steps aside
    hybrid_excluded = (args.sequence or args.confidence or args.min_confidence is not None
                       or args.backend != "torch")
    if args.hybrid not in ("none", "auto") and (hybrid_excluded or (args.lr_check and args.hybrid == "sgbm")):
        raise CLIError(f"--hybrid {args.hybrid} runs with --backend torch, without --sequence"
                       + (", --lr-check" if args.hybrid == "sgbm" else "")
                       + " and a confidence (--confidence / --min-confidence)")
    if args.sgbm_check and not (args.confidence or args.min_confidence is not None):
        raise CLIError("--sgbm-check ranks the confidence: add --confidence or --min-confidence")
    if (args.sequence_seed or args.no_temporal_filter) and not args.sequence:
        raise CLIError("--sequence-seed and --no-temporal-filter need --sequence")
    if args.sequence and (args.seed_method != "none" or args.lr_check):
        raise CLIError("--sequence seeds every frame from the previous one: it excludes --seed and --lr-check")
    if args.sequence and info.enabled:
        raise CLIError("--sequence runs its frames in order in one process; it cannot be sharded over torchrun ranks")
    device = resolve_device(args.device)
    if info.enabled and device.type == "cuda":
        device = torch.device("cuda", info.local_rank)  # one device per rank
    pairs = collect_pairs(args.left, args.right, args.side_by_side)
    args.rectifier, args.rectified_depth = rectifier_for(args, pairs)
    depth_src = _depth_source(args)
    names = output_names([lp for lp, _ in pairs])
    batch = len(pairs) > 1 or info.enabled
    out = Path(args.output)

    # Header-only checks first, so an obvious problem fails before any output directory or model exists.
    failures: list[str] = []
    todo = []
    for (lp, rp), name in zip(pairs, names):
        try:
            _precheck(lp, rp, args.max_side, device, args.max_memory_bytes, args.side_by_side)
            todo.append((lp, rp, name))
        except PairError as exc:
            if not (batch and args.keep_going):
                raise CLIError(str(exc)) from None
            failures.append(str(exc))
            print(f"frsnet: skipping pair: {exc}", file=sys.stderr)
    skipped = 0
    if args.skip_existing:
        kept = [t for t in todo if not all(p.is_file() for p in output_paths(out, t[2], args, depth_src))]
        skipped, todo = len(todo) - len(kept), kept
    check_destinations(out, todo, args, depth_src)
    if info.enabled:  # every rank checked the same pairs above; now each takes its share
        keep_going = True  # one rank's bad pair must not leave the others waiting
        init_distributed(device.type)
        created = prepare_output_dir(out) if info.is_main else False  # rank 0 alone cleans stale temps
        barrier()
        if not info.is_main:
            prepare_output_dir_no_clean(out)
        todo = shard(todo, info.rank, info.world_size)
    else:
        keep_going = args.keep_going
        created = prepare_output_dir(out)
    written = seeded = 0
    t0 = time.perf_counter()
    vmaxes = []
    clipped = 0
    try:
        if todo and args.backend != "torch":
            base, model = None, load_onnx_model(args, device)
        else:
            base = load_torch_model(args, device) if todo else None
            if base is not None:
                apply_max_disp_hint(args, base)
            model = wrap_passes(base, args) if todo else None
        if model is not None and hasattr(base, "pad_multiple") and not args.sequence:
            from frsnet.models.tiling import DEFAULT_HALO, Budgeted

            # tiles when a pair needs more than its budget (set per pair in _process)
            model = args.budgeted = Budgeted(model, 2**62, DEFAULT_HALO if args.halo is None else args.halo)
        args.hybrid = resolve_hybrid_arg(args, device, base, excluded=hybrid_excluded)
        if model is not None and args.hybrid != "none":  # SGBM over the whole pair, around the tiling
            from frsnet.api import with_hybrid

            try:
                model = with_hybrid(model, args.hybrid, args.seed_max_disp, lr_check=args.lr_check,
                                    max_pixels=args.hybrid_max_pixels)
            except (ValueError, ImportError) as exc:
                raise CLIError(f"--hybrid {args.hybrid}: {exc}") from None
        seq = None  # the SequencePredictor with --sequence (WithConfidence may wrap it below)
        if model is not None and args.sequence:
            from frsnet.models.sequence import SequencePredictor

            try:
                model = seq = SequencePredictor(base, fallback=model, seed=args.sequence_seed,
                                                temporal=not args.no_temporal_filter)
            except ValueError as exc:
                raise CLIError(f"--sequence: {exc}") from None
        if model is not None and (args.confidence or args.min_confidence is not None):
            from frsnet.models.confidence import WithConfidence

            try:
                model = WithConfidence(model, lr_check=args.lr_check, sgbm_check=args.sgbm_check)
            except ImportError as exc:
                raise CLIError(f"--sgbm-check: {exc}") from None
        elif model is not None and args.lr_check and args.hybrid == "none":  # a gated hybrid has it inside
            from frsnet.models.left_right import LeftRightCheck

            model = LeftRightCheck(model)
        bar = tqdm(todo, desc="predict" if not info.enabled else f"predict (rank {info.rank})", unit="pair",
                   file=sys.stderr, disable=True if not batch or not info.is_main else None)
        for lp, rp, name in bar:
            try:
                paths, vmax, clip = _process(model, lp, rp, out, name, args, device, depth_src)
            except PairError as exc:
                if not (batch and keep_going):
                    where = f" (pair {written + len(failures) + 1} of {len(pairs)})" if batch else ""
                    raise CLIError(f"{exc}{where}") from None
                failures.append(str(exc))
                tqdm.write(f"frsnet: skipping pair: {exc}", file=sys.stderr)
                if seq is not None:
                    seq.reset()  # the next frame starts unseeded
                continue
            if seq is not None:
                seeded += bool(seq.last_linked)
            written += 1
            clipped += clip
            vmaxes.append(vmax)
            if not batch:
                for p in paths:
                    print(p)
    except CLIError:
        if created and written == 0:
            _remove_if_empty(out)
        raise
    if info.enabled:  # rank 0 reports for everyone
        parts = all_gather_object({"written": written, "failures": failures, "vmaxes": vmaxes, "clipped": clipped})
        written = sum(p["written"] for p in parts)
        failures = [f for p in parts for f in p["failures"]]
        vmaxes = [v for p in parts for v in p["vmaxes"]]
        clipped = sum(p["clipped"] for p in parts)
        cleanup()
        if not info.is_main:
            return 1 if failures else 0
    dt = time.perf_counter() - t0
    if args.vmax is not None:
        crange = f"colour range 0-{args.vmax:g} px"
    elif len(vmaxes) == 1 and vmaxes[0] == 0:
        crange = "no pixel has a positive disparity (all drawn black)"
    elif len(vmaxes) == 1:
        crange = f"colour range 0-{vmaxes[0]:.1f} px (set with --vmax)"
    else:
        crange = "colour range 0-max per image (fix with --vmax)"
    per = f", {dt / written:.2f} s/pair" if written else ""
    summary = f"frsnet predict: {written}/{len(pairs)} pairs -> {out} in {dt:.1f} s{per}; {crange}"
    if skipped:
        summary += f"; {skipped} skipped (outputs exist)"
    if args.sequence:
        how = "seeded by" if args.sequence_seed else ("filtered with" if not args.no_temporal_filter else "after")
        summary += f"; {seeded} of {written} frames {how} the previous one"
    if args.hybrid != "none":
        summary += f"; --hybrid {args.hybrid}"
    if args.rectifier is not None:
        summary += (f"; rows aligned in {getattr(args, 'aligned', 0)} pair(s), the rest left as given"
                    if args.rectify == ["auto"] else f"; rectified ({' + '.join(args.rectify)})")
    if info.enabled:
        summary += f"; {info.world_size} ranks"
    if failures:
        summary += f"; {len(failures)} failed: " + " | ".join(failures)
    print(summary)
    if clipped:
        print(f"frsnet: warning: disparities above {KITTI_MAX_PX:.3f} px saturate in the 16-bit *_disp.png of "
              f"{clipped} pair(s); *_disp.pfm has the full values", file=sys.stderr)
    if failures and created and written == 0:
        _remove_if_empty(out)
    return 1 if failures else 0
