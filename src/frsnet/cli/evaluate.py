"""``frsnet evaluate``: score a network, OpenCV SGBM, or saved disparity files on a stereo dataset.

Writes ``per_image.csv``, ``summary.json``, ``summary.md`` into ``-o OUT_DIR`` and prints the table.
For ``--dataset index`` (an ``INDEX.tsv`` manifest of mixed real pairs, :mod:`frsnet.data.index`) it also
prints one line per pair and, as the **last lines** of stdout, the figures pooled per value of the
manifest's ``dataset`` column (``summary.json`` key ``groups``).
Exit status: 0 all pairs scored; 1 some pairs failed under ``--keep-going`` (they are listed);
2 bad input (message names the file).
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from .common import (
    CLIError,
    add_device_options,
    add_model_options,
    add_pass_options,
    add_resize_options,
    autocast_dtype,
    check_model_name,
    check_pass_options,
    load_options,
    resolve_device,
    resolve_hybrid_arg,
    resolve_weights,
    wrap_passes,
)
from .guards import check_number, check_output_dir, dataset_files, refuse_overwriting_inputs

DATASETS = ("sceneflow", "kitti2012", "kitti2015", "middlebury", "folder", "index", "motorcycle")
KITTI = ("kitti2012", "kitti2015")
# Default SGBM search range (px at the pair's resolution) when neither --max-disp nor the pair's
# calibration (``calib["ndisp"]``) gives one. Motorcycle: Middlebury's calib ndisp = 280 px for the
# 2964 px wide original; scikit-image ships it at 1/4 width (741 px), hence 70.
DEFAULT_MAX_DISP = {"motorcycle": 70}
FALLBACK_MAX_DISP = 192  # the paper's D (and our networks' max_disparity)
# Datasets whose SGBM range comes from each pair's ground truth by default (``--max-disp gt``): a mixed
# manifest has no one range (devval: ETH3D <= 20 px, Middlebury half size up to 116 px).
GT_RANGE_DATASETS = ("index",)
from frsnet.io.png16 import MAX_DISPARITY as KITTI_MAX_PX  # noqa: E402  (255.996 px)


def _max_disp_arg(text: str):
    """``--max-disp``: a positive number of px, or ``gt`` (from each pair's ground-truth maximum)."""
    import argparse

    if text.strip().lower() == "gt":
        return "gt"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of px or 'gt', got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 or 'gt', got {text!r}")
    return v


def gt_search_range(max_gt: float | None) -> float:
    """SGBM range from a pair's largest valid GT disparity: ``floor(max) + 1`` px, so the maximum
    itself lies inside OpenCV's ``[0, numDisparities - 1]`` once rounded up to 16 (a GT maximum of
    exactly 112 px searches 0-127, not 0-111); no valid GT -> ``FALLBACK_MAX_DISP``."""
    return FALLBACK_MAX_DISP if max_gt is None else math.floor(max_gt) + 1.0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score a model, SGBM or saved predictions on a dataset (EPE, >1/2/3px, D1)",
        description=(
            "Score disparity against ground truth: EPE, >1px/>2px/>3px (bad-2.0 = >2px), KITTI D1, "
            "on all valid pixels and the non-occluded ones where the dataset has both. Metrics are "
            "reported pooled over all valid pixels of the set (KITTI benchmark style) and as the mean "
            "over images."
        ),
    )
    p.add_argument("--dataset", required=True, choices=DATASETS)
    p.add_argument("--data-root", default=None, metavar="DIR", help="dataset root (not needed for motorcycle)")
    p.add_argument("--split", default=None, help="dataset split (default: the dataset's own default)")
    fo = p.add_argument_group("folder dataset (glob patterns relative to --data-root, paired in sorted order)")
    fo.add_argument("--left-pattern", default="left/*.png")
    fo.add_argument("--right-pattern", default="right/*.png")
    fo.add_argument("--disp-pattern", default="disp/*",
                    help="ground-truth disparities (.pfm, KITTI 16-bit .png, .npy)")
    ix = p.add_argument_group("index dataset (a manifest of mixed pairs, see docs/data.md)")
    ix.add_argument("--manifest", default="INDEX.tsv", metavar="FILE",
                    help="manifest file, relative to --data-root (default INDEX.tsv)")
    src = p.add_argument_group("what to score (default: a network, --model/--weights)")
    src.add_argument("--method", default="network", choices=["network", "sgbm"],
                     help="'network' (our models) or 'sgbm' (OpenCV StereoSGBM baseline)")
    src.add_argument("--predictions", default=None, metavar="DIR",
                     help="score saved disparities (<stem>_disp.pfm|<stem>_disp.png|<stem>.pfm|<stem>.png; "
                          "PNG = KITTI 16-bit, value/256 px, 0 = none)")
    add_model_options(p, default_weights="default")
    add_device_options(p)
    add_resize_options(p)
    add_pass_options(p)
    sg = p.add_argument_group("SGBM")
    sg.add_argument("--max-disp", type=_max_disp_arg, default=None, metavar="PX|gt",
                    help="SGBM search range in px at full resolution (rounded up to 16), or 'gt': from each "
                         "pair's largest valid GT disparity (floor + 1, then rounded up to 16); default: gt "
                         "for index, else the pair's calib ndisp, else 70 for motorcycle, else 192. Given "
                         "explicitly for a network without --passes, it also picks the passes per pair: one "
                         "up to 64 px (at the prediction resolution), two above")
    sg.add_argument("--block-size", type=int, default=5, help="SGBM blockSize (odd)")
    sg.add_argument("--uniqueness", type=int, default=10, help="SGBM uniquenessRatio (%%)")
    sg.add_argument("--speckle-window", type=int, default=100, help="SGBM speckleWindowSize (0 = off)")
    sg.add_argument("--speckle-range", type=int, default=2, help="SGBM speckleRange")
    sg.add_argument("--sgbm-mode", default="sgbm_3way", choices=["sgbm_3way", "sgbm", "hh", "hh4"])
    cf = p.add_argument_group("confidence (docs/confidence.md)")
    cf.add_argument("--confidence", action="store_true",
                    help="also score the per-pixel confidence: sparsification of bad-3 (AUC beside the oracle "
                         "and random order, bad-3 of the 50 %% most confident); for --method sgbm its own "
                         "validity mask (uniqueness, left-right check) is the confidence")
    cf.add_argument("--lr-check", action="store_true",
                    help="network: the left-right consistency check (a second prediction on the mirrored pair, "
                         "twice the time) for the disparity and, with --confidence, the confidence")
    cf.add_argument("--sgbm-check", action="store_true",
                    help="network, with --confidence: rank the confidence first by OpenCV SGBM's verdict "
                         "(agrees within 3 px, rejected the pixel, contradicts), then by the cues")
    o = p.add_argument_group("output")
    o.add_argument("-o", "--out", required=True, metavar="OUT_DIR", help="output directory")
    o.add_argument("--limit", type=int, default=None, metavar="N", help="score only the first N pairs")
    o.add_argument("--keep-going", action="store_true",
                   help="record pairs that cannot be scored as failed (listed in the summary) and go on")
    o.add_argument("--save-errors", type=int, default=0, metavar="N",
                   help="write KITTI-style colour error maps of the N worst pairs to OUT_DIR/errors")
    o.add_argument("--rank-by", default=None, choices=["epe", "bad1", "bad2", "bad3", "d1"],
                   help="metric that picks the worst pairs (default: d1 for KITTI, epe otherwise)")
    o.add_argument("--save-predictions", action="store_true",
                   help="write each disparity to OUT_DIR/predictions as <stem>_disp.png (KITTI 16-bit) and .pfm")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _load_dataset(args):
    from frsnet.data.datasets import build_dataset

    if args.dataset == "motorcycle":
        kw = {}
        root = args.data_root
    else:
        if not args.data_root:
            raise CLIError(f"--data-root DIR is required for --dataset {args.dataset}")
        root = Path(args.data_root)
        if not root.is_dir():
            raise CLIError(f"dataset root {root} does not exist or is not a directory")
        kw = {}
        if args.dataset == "folder":
            kw = {"left_pattern": args.left_pattern, "right_pattern": args.right_pattern,
                  "disp_pattern": args.disp_pattern}
        elif args.dataset == "index":
            kw = {"manifest": args.manifest}
    if args.split is not None:
        kw["split"] = args.split
    try:
        ds = build_dataset(args.dataset, root, **kw)
    except (OSError, ValueError, KeyError) as exc:
        raise CLIError(f"cannot open {args.dataset} dataset at {root}: {exc}") from None
    if len(ds) == 0:
        raise CLIError(f"no stereo pairs with ground truth found in {args.dataset} dataset at {root}")
    return ds


def _max_disp_setting(args):
    """The effective ``--max-disp``: a number, ``"gt"``, or ``None`` (calib ndisp, else a default)."""
    if args.max_disp is None and args.dataset in GT_RANGE_DATASETS:
        return "gt"
    return args.max_disp


def _max_disp_for(args):
    from frsnet.eval.evaluate import gt_max_disparity

    fixed = _max_disp_setting(args)
    default = DEFAULT_MAX_DISP.get(args.dataset, FALLBACK_MAX_DISP)

    def per_item(item: dict) -> float:
        if fixed == "gt":
            return gt_search_range(gt_max_disparity(item))
        if fixed is not None:
            return fixed
        calib = item.get("calib") or {}
        return float(calib.get("ndisp", default))

    return per_item


def _build_predictor(args):
    """Returns (predictor, info dict describing the method)."""
    from frsnet.eval.evaluate import FilePredictor, NetworkPredictor, PairError, SGBMPredictor

    if args.predictions is not None:
        if args.method != "network":
            raise CLIError("--predictions and --method sgbm are exclusive: score one source at a time")
        try:
            pred = FilePredictor(args.predictions)
        except PairError as exc:
            raise CLIError(str(exc)) from None
        return pred, {"method": f"predictions:{args.predictions}", "timed": "reading the prediction file"}
    if args.method == "sgbm":
        try:
            import cv2  # noqa: F401
        except ImportError:
            raise CLIError("--method sgbm needs OpenCV: pip install opencv-python-headless") from None
        if args.block_size < 1 or args.block_size % 2 == 0:
            raise CLIError(f"--block-size must be odd and >= 1, got {args.block_size}")
        pred = SGBMPredictor(
            _max_disp_for(args), max_side=args.max_side, confidence=args.confidence, block_size=args.block_size,
            uniqueness_ratio=args.uniqueness, speckle_window=args.speckle_window,
            speckle_range=args.speckle_range, mode=args.sgbm_mode,
        )
        return pred, {"method": "sgbm", "timed": "cv2 StereoSGBM.compute + hole filling (+ resizing)"}
    from frsnet import weights_io
    from frsnet.api import load_model

    check_model_name(args.model)
    weights = resolve_weights(args.weights)
    if weights == "default" and weights_io.bundled_weights_path(args.model) is None:
        raise CLIError(
            f"model {args.model!r} has no bundled weights yet: pass --weights PATH.safetensors "
            "(trained with `frsnet train`), or --weights none to score a randomly initialised network"
        )
    if weights not in (None, "default") and not Path(weights).is_file():
        raise CLIError(f"weights file {weights} does not exist")
    try:
        device = resolve_device(args.device)
        model = load_model(args.model, weights, device, **load_options(args))
        from frsnet.precision import as_precision

        model = as_precision(model, args.precision)  # bf16 / fp16: channels_last; bf16-native: converted
    except (OSError, ValueError, KeyError) as exc:
        raise CLIError(f"cannot create model {args.model!r}: {exc}") from None
    from frsnet.api import resolve_passes

    net = wrap_passes(model, args)
    args.hybrid = resolve_hybrid_arg(args, device, model, excluded=args.confidence)
    if args.hybrid != "none" and (args.confidence or (args.lr_check and args.hybrid == "sgbm")):
        raise CLIError(f"--hybrid {args.hybrid} has no confidence"
                       + (" or left-right check" if args.hybrid == "sgbm" else "")
                       + " yet: drop --confidence" + (" / --lr-check" if args.hybrid == "sgbm" else ""))

    def predictor(n):
        """``n`` (the network with its passes) with the hybrid, the confidence or the left-right check."""
        if args.hybrid != "none":  # a gated hybrid has its left-right check inside
            from frsnet.api import with_hybrid

            try:
                n = with_hybrid(n, args.hybrid, args.seed_max_disp, lr_check=args.lr_check,
                                max_pixels=args.hybrid_max_pixels)
            except (ValueError, ImportError) as exc:
                raise CLIError(f"--hybrid {args.hybrid}: {exc}") from None
        elif args.confidence:
            from frsnet.models.confidence import WithConfidence

            try:
                n = WithConfidence(n, lr_check=args.lr_check, sgbm_check=args.sgbm_check)
            except ImportError as exc:
                raise CLIError(f"--sgbm-check: {exc}") from None
        elif args.lr_check:
            from frsnet.models.left_right import LeftRightCheck

            n = LeftRightCheck(n)
        return NetworkPredictor(n, device, autocast_dtype(args.precision), args.max_side)

    passes = 1 if args.seed_method != "none" else resolve_passes(model, args.passes, args.pass_factor)
    hinted = (args.max_disp is not None and args.passes is None and args.seed_method == "none"
              and hasattr(model, "reach"))
    if hinted:  # --max-disp picks one pass or the default passes per pair (frsnet.api.passes_for_max_disp)
        from frsnet.api import passes_for_max_disp, with_passes
        from frsnet.eval.evaluate import HintedPasses

        many = resolve_passes(model, None, args.pass_factor)
        pred = HintedPasses(predictor(model), predictor(with_passes(model, many, args.pass_factor, args.init_scale)),
                            _max_disp_for(args), lambda px: min(passes_for_max_disp(model, px), many))
        passes = f"per pair from --max-disp (1 up to 64 px, else {many})"
    else:
        pred = predictor(net)
    return pred, {
        "confidence": (("cues + left-right check" if args.lr_check else "cues")
                       + (", ranked first by SGBM's verdict" if args.sgbm_check else "")) if args.confidence else None,
        "lr_check": bool(args.lr_check),
        "method": args.model,
        "passes": passes,
        "seed": args.seed_method,
        "hybrid": None if args.hybrid == "none" else (
            f"{args.hybrid} (range {args.seed_max_disp:g} px)" if args.hybrid == "sgbm" else
            "gated (SGBM where sure, > 3 px off and the network's confidence < 1/e; range from the map)"),
        "weights": weights or "none (random init)",
        "device": str(device),
        "precision": args.precision,
        "timed": "model forward incl. resizing and host/device copies (first pair includes warm-up)",
    }


def check_destinations(args, out: Path, dataset) -> None:
    """Before any work: no report, saved prediction or error map may replace an input file."""
    import re

    from frsnet.eval.evaluate import _sample_name, safe_stem

    inputs = dataset_files(dataset)
    if args.predictions is not None:
        inputs += [p for p in Path(args.predictions).rglob("*") if p.is_file()]
    w = resolve_weights(args.weights)
    inputs.append(w if args.method == "network" and w not in (None, "default") else None)
    dests = [out / n for n in ("per_image.csv", "summary.json", "summary.md")]
    if args.save_predictions:
        stems = [safe_stem(_sample_name(dataset, i)) for i in range(len(dataset))]
        dests += [out / "predictions" / f"{s}_disp{ext}" for s in stems for ext in (".png", ".pfm")]
    if args.save_errors:  # <rank>_<stem>_error.png: any input of that form in OUT/errors
        errors = os.path.realpath(out / "errors")
        dests += [p for p in inputs if p is not None and os.path.realpath(Path(p).parent) == errors
                  and re.match(r"^\d{3}_.*_error\.png$", Path(p).name)]
    refuse_overwriting_inputs(dests, inputs, hint="choose another -o folder")


def run(args) -> int:  # CLIError -> exit 2 is handled by frsnet.cli.main
    from frsnet.eval.evaluate import (
        PairError,
        evaluate,
        machine_info,
        save_error_maps,
        save_prediction,
        write_reports,
    )

    if args.limit is not None and args.limit < 1:
        raise CLIError(f"--limit must be >= 1, got {args.limit}")
    if args.max_side is not None and args.max_side < 16:
        raise CLIError(f"--max-side must be >= 16, got {args.max_side}")
    if args.save_errors < 0:
        raise CLIError(f"--save-errors must be >= 0, got {args.save_errors}")
    for opt in ("uniqueness", "speckle_window", "speckle_range"):
        check_number(f"--{opt.replace('_', '-')}", getattr(args, opt), low=0, integer=True)
    check_pass_options(args)
    if args.lr_check and (args.method != "network" or args.predictions is not None):
        raise CLIError("--lr-check checks a network's map (SGBM runs its own left-right check)")
    if args.sgbm_check and (args.method != "network" or args.predictions is not None or not args.confidence):
        raise CLIError("--sgbm-check ranks a network's confidence: it needs --confidence, not --method sgbm "
                       "or --predictions")
    if args.confidence and args.predictions is not None:
        raise CLIError("--confidence scores a network or --method sgbm, not --predictions files")
    out = Path(args.out)
    check_output_dir(out, "-o")
    predictor, info = _build_predictor(args)
    dataset = _load_dataset(args)
    check_destinations(args, out, dataset)
    rank_by = args.rank_by or ("d1" if args.dataset in KITTI else "epe")
    pred_dir = out / "predictions"
    clipped = []

    def on_pred(name, d):
        if (d > KITTI_MAX_PX).any():
            clipped.append(name)
        save_prediction(pred_dir, name, d)
    try:
        acc, worst = evaluate(
            dataset, predictor, limit=args.limit, keep_going=args.keep_going,
            keep_worst=args.save_errors, rank_by=rank_by, on_prediction=on_pred if args.save_predictions else None,
            progress=not args.quiet,
        )
    except PairError as exc:
        raise CLIError(f"{exc} (--keep-going scores the other pairs and reports this one as failed)") from None
    settings = {
        "dataset": args.dataset,
        "data_root": args.data_root,
        "split": args.split,
        "limit": args.limit,
        "max_side": args.max_side,
        "keep_going": args.keep_going,
        "rank_by": rank_by,
    }
    if args.dataset == "folder":
        settings.update(left_pattern=args.left_pattern, right_pattern=args.right_pattern,
                        disp_pattern=args.disp_pattern)
    if args.dataset == "index":
        settings["manifest"] = str(getattr(dataset, "manifest", args.manifest))
    if hasattr(predictor, "params"):
        settings["sgbm"] = predictor.params()
        md = _max_disp_setting(args)
        settings["sgbm_max_disp"] = md if md not in (None, "gt") else (
            "per pair: floor(largest valid GT disparity) + 1 px, rounded up to 16 (per_image.csv sgbm_num_disp)"
            if md == "gt" else f"calib ndisp, else {DEFAULT_MAX_DISP.get(args.dataset, FALLBACK_MAX_DISP)}")
    info = {**info, "dataset": args.dataset, "settings": settings,
            "machine": machine_info(info.get("device")), "pairs_in_dataset": len(dataset)}
    if args.confidence:
        from frsnet.eval.sparsification import summarize

        info["confidence_sparsification"] = summarize(acc.rows)
    summary = write_reports(out, acc, info)
    if worst:
        save_error_maps(out / "errors", worst, rank_by)
    print(summary["markdown"])
    if summary.get("markdown_pairs"):
        print("\n" + summary["markdown_pairs"])
    print(f"\nwrote {out / 'per_image.csv'}, {out / 'summary.json'}, {out / 'summary.md'}"
          + (f", {len(worst)} error maps in {out / 'errors'}" if worst else "")
          + (f", predictions in {pred_dir}" if args.save_predictions else ""))
    if args.confidence and info["confidence_sparsification"]:
        from frsnet.eval.sparsification import markdown as sparsification_markdown

        print("\n" + sparsification_markdown(info["confidence_sparsification"]))
    if summary.get("markdown_groups"):  # the pooled per-dataset figures are the last lines of stdout
        print("\n" + summary["markdown_groups"], flush=True)
    if clipped:
        print(f"frsnet: warning: disparities above {KITTI_MAX_PX:.3f} px saturate in the 16-bit PNG of "
              f"{len(clipped)} saved prediction(s); the .pfm files have the full values", file=sys.stderr)
    if summary["n_ok"] and not any(summary.get("n_valid_pixels", {}).values()):
        print("frsnet: warning: no pair has any valid ground-truth pixel: nothing was measured",
              file=sys.stderr)
    if summary["n_failed"]:
        print(f"frsnet: warning: {summary['n_failed']} pair(s) failed and are NOT in the averages "
              f"(see {out / 'summary.json'} 'failed')", file=sys.stderr)
        return 1
    return 0

