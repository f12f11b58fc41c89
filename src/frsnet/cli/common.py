"""Options shared by ``predict``, ``train``, ``evaluate`` and ``bench`` (defined once, here)."""
from __future__ import annotations

import argparse
import math
import sys

import torch


class CLIError(Exception):
    """A user-facing error: printed as one line on stderr, exit status 2."""


def fail(message: str, code: int = 2) -> int:
    print(f"frsnet: error: {message}", file=sys.stderr)
    return code


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line on stderr (exit 2), like every other error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_model_options(parser: argparse.ArgumentParser, default_weights: str | None = "default") -> None:
    g = parser.add_argument_group("model")
    from frsnet.registry import DEFAULT_MODEL

    g.add_argument("--model", default=DEFAULT_MODEL, help=f"registered model name (default {DEFAULT_MODEL}; see `frsnet models`)")
    g.add_argument(
        "--weights",
        default=default_weights,
        help="'default' (bundled), 'none' (random init) or a .safetensors path",
    )


def add_device_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("device")
    g.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to run")
    g.add_argument(
        "--precision",
        default="fp32",
        choices=["fp32", "bf16", "fp16", "bf16-native"],
        help="fp32; bf16 / fp16 under autocast (bf16 on CPU uses AMX/AVX-512 matrix units where present); "
             "bf16-native: weights and activations in bf16, no autocast casts",
    )


def add_resize_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--max-side",
        type=int,
        default=None,
        metavar="N",
        help="downscale inputs whose longer side exceeds N, predict, scale disparity back",
    )


def passes_arg(value: str) -> int | str:
    """``--passes`` values: ``1`` ... :data:`~frsnet.registry.MAX_PASSES` or ``auto`` (argparse type)."""
    from frsnet.registry import MAX_PASSES

    v = str(value).strip().lower()
    if v in tuple(str(i) for i in range(1, MAX_PASSES + 1)):
        return int(v)
    if v == "auto":
        return "auto"
    raise argparse.ArgumentTypeError(f"invalid choice: {value!r} (choose 1 ... {MAX_PASSES} or auto)")


def graph_passes(passes: int | str | None) -> int:
    """The fixed passes of an exported graph (ONNX) for a ``--passes`` value (``None``: the default;
    a default of ``auto`` would become 2). ``auto`` itself is a CLIError: a traced graph cannot
    branch on the first pass's result."""
    from frsnet.registry import DEFAULT_PASSES

    if passes == "auto":
        raise CLIError("--passes auto decides per pair and needs --backend torch; an exported graph "
                       "runs a fixed 1 or 2")
    if isinstance(passes, int) and passes >= 3:
        raise CLIError(f"--passes {passes} needs --backend torch; an exported graph runs a fixed 1 or 2")
    if passes is None:  # a graph runs at most two: a default of 3 or auto becomes 2
        return 2 if DEFAULT_PASSES in ("auto", 3) else int(DEFAULT_PASSES)
    return int(passes)


def add_pass_options(parser: argparse.ArgumentParser) -> None:
    from frsnet.registry import DEFAULT_PASSES

    g = parser.add_argument_group("passes and seeds (seeded iCFR)")
    g.add_argument("--passes", type=passes_arg, default=None, metavar="{1..8,auto}",
                   help="2: a pass at 1/--pass-factor resolution seeds the full-resolution pass, for "
                        "disparities beyond what one pass reaches; 3: two passes at half size seed it "
                        "(disparities beyond ~128 px), one more per doubling of a side beyond 1536 px; "
                        "4-8: at least that many; auto: that first pass decides, one "
                        "full-size pass from zero where it finds nothing beyond 64 px, else the seeded "
                        f"one (default {DEFAULT_PASSES} for FRSNet models, 1 for the single-scale baselines)")
    g.add_argument("--pass-factor", type=float, default=2.0, metavar="F",
                   help="down-scaling of the first of two passes (default 2)")
    g.add_argument("--init-scale", type=int, default=None, metavar="S",
                   help="iCFR scale where the seeded pass starts (default: the second-coarsest for "
                        "--passes 2, the second-finest for --seed sgbm)")
    g.add_argument("--seed", default="none", choices=["none", "sgbm"], dest="seed_method",
                   help="sgbm: start the network from an OpenCV SGBM map (holes filled) and let it "
                        "correct it; implies one network pass")
    g.add_argument("--hybrid", default="auto", choices=["auto", "none", "sgbm", "gated"],
                   help="gated: keep the network's map, SGBM's only where SGBM passes its checks, differs by "
                        "more than 3 px and the network's confidence is below 1/e (the most accurate map on "
                        "real pairs, at most ~7%% more time on a CPU); auto (default): gated for FRSNet models "
                        "on a CPU with OpenCV installed, pairs up to 4 M pixels and nothing that excludes it "
                        "(--seed, --confidence, --sequence, another --backend), else none; none: the network's "
                        "own map; sgbm: keep "
                        "OpenCV SGBM's disparity where SGBM passes its own uniqueness and left-right checks, "
                        "the network's everywhere else (docs/predict.md)")
    g.add_argument("--propagate", action="store_true",
                   help="candidate propagation instead of bilinear up-sampling at 1/6 and 1/3 (FRSNet-AA "
                        "models): sharper depth edges, about 1.15x the time (docs/foundation.md)")
    g.add_argument("--no-edges", action="store_false", dest="edges",
                   help="skip the final edge propagation on the full-resolution images (FRSNet models; on "
                        "by default: sharper depth edges, docs/predict.md) and return the network's own map")
    g.add_argument("--no-search", action="store_false", dest="search",
                   help="skip the final local search (FRSNet models; on by default: each pixel moves by up to "
                        "3 px where full-resolution patches match better, docs/predict.md)")
    g.add_argument("--no-occlusion-fill", action="store_false", dest="occlusions",
                   help="leave the left border band and the occluded pixels as the network predicts them "
                        "(FRSNet models; by default they take the background's disparity, docs/predict.md)")
    g.add_argument("--no-median", action="store_false", dest="median",
                   help="skip the final image-weighted median filter (FRSNet models; on by default: "
                        "disparity edges follow colour edges, docs/predict.md; about 1.35x faster without)")
    g.add_argument("--seed-max-disp", type=float, default=192.0, metavar="PX",
                   help="SGBM search range for --seed sgbm and --hybrid sgbm (px at the prediction "
                        "resolution; default 192)")


def load_options(args) -> dict:
    """``load_model`` keywords for ``--propagate`` (``{"propagate": (6, 3)}``, else the weights' own) and
    ``--no-edges`` (``{"edges": False}``), ``--no-search`` (``{"search": False}``),
    ``--no-occlusion-fill`` (``{"occlusions": False}``) and
    ``--no-median`` (``{"median": False}``)."""
    kw = {"propagate": (6, 3)} if getattr(args, "propagate", False) else {}
    if not getattr(args, "edges", True):
        kw["edges"] = False
    if not getattr(args, "search", True):
        kw["search"] = False
    if not getattr(args, "occlusions", True):
        kw["occlusions"] = False
    if not getattr(args, "median", True):
        kw["median"] = False
    return kw


def check_pass_options(args) -> None:
    """CLIError for bad ``--passes`` / ``--seed`` values, before any work."""
    if not (math.isfinite(args.pass_factor) and args.pass_factor > 1):
        raise CLIError(f"--pass-factor must be a number > 1, got {args.pass_factor}")
    if isinstance(args.passes, int) and args.passes >= 3 and args.pass_factor != 2.0:
        raise CLIError(f"--passes {args.passes} halves the pair {args.passes - 1} times: --pass-factor must stay 2")
    if args.seed_method != "none" and args.passes not in (None, 1):
        raise CLIError(f"--seed sgbm and --passes {args.passes} exclude each other (the seed replaces the first pass)")
    if args.hybrid not in ("none", "auto") and args.seed_method != "none":
        raise CLIError(f"--hybrid {args.hybrid} and --seed sgbm exclude each other (choose one way to use SGBM)")
    if args.init_scale is not None and args.passes == 1 and args.seed_method == "none":
        raise CLIError("--init-scale needs --passes 2 or --seed sgbm")
    if not (math.isfinite(args.seed_max_disp) and 1 <= args.seed_max_disp <= 4096):
        raise CLIError(f"--seed-max-disp must be a number in [1, 4096], got {args.seed_max_disp}")


def resolve_hybrid_arg(args, device, model, excluded: bool = False) -> str:
    """``args.hybrid`` with ``auto`` resolved (:func:`frsnet.models.hybrid.resolve_hybrid`): ``"none"``,
    ``"sgbm"`` or ``"gated"``; ``excluded``: the run asked for something a hybrid does not combine with."""
    from frsnet.models.hybrid import AUTO_MAX_PIXELS, resolve_hybrid

    excluded = excluded or getattr(args, "seed_method", "none") != "none"
    args.hybrid_max_pixels = AUTO_MAX_PIXELS if args.hybrid == "auto" else None  # larger pairs: the network
    return resolve_hybrid(args.hybrid, device, model, excluded=excluded) or "none"


def wrap_passes(model, args):
    """The model with the ``--passes`` / ``--seed`` options applied (CLIError for bad values)."""
    from frsnet.api import with_options

    check_pass_options(args)
    seed = None if args.seed_method == "none" else args.seed_method
    try:
        return with_options(model, args.passes, seed, args.pass_factor, args.init_scale, args.seed_max_disp)
    except (ValueError, ImportError) as exc:
        opt = f"--seed {seed}" if seed else f"--passes {args.passes}"
        raise CLIError(f"{opt}: {exc}") from None


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise CLIError("--device cuda requested but no CUDA device is available")
    return torch.device(name)


def autocast_dtype(precision: str) -> torch.dtype | None:
    """The autocast dtype of ``--precision`` (``None``: none; bf16-native converts the model instead,
    :func:`frsnet.api.as_precision`)."""
    from frsnet.precision import AUTOCAST_DTYPES

    return AUTOCAST_DTYPES[precision]


def check_model_name(name: str) -> None:
    """A one-line :class:`CLIError` for a ``--model`` that is not registered."""
    from frsnet.registry import list_models

    if name not in list_models(include_test=True):
        raise CLIError(f"unknown model {name!r}; see `frsnet models`")


def resolve_weights(value: str | None) -> str | None:
    if value is None or str(value).lower() in ("none", "random", ""):
        return None
    return value
