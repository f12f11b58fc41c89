"""``frsnet export``: write a model as ONNX (dynamic height and width), ready for onnxruntime,
OpenVINO or TensorRT (docs/deploy.md)."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import CLIError, add_model_options, graph_passes


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a model to ONNX (docs/deploy.md)")
    p.add_argument("-o", "--output", required=True, metavar="FILE.onnx", help="the ONNX file to write")
    add_model_options(p)
    p.add_argument("--passes", type=int, default=None, choices=[1, 2],
                   help="1, or 2 (a half-size pass seeds the full one; the predict default)")
    p.add_argument("--fixed", nargs=2, type=int, default=None, metavar=("H", "W"),
                   help="a graph fixed to H x W (multiples of the size multiple) instead of dynamic sizes")
    p.add_argument("--edges", action="store_true",
                   help="put the final edge propagation that frsnet predict runs into the graph (off by "
                        "default: traced with every pixel scored, it costs ~3x the network, docs/deploy.md)")
    p.add_argument("--no-search", action="store_false", dest="search",
                   help="leave the final local search out of the graph (in by default, as frsnet predict runs "
                        "it: 13 warps and box filters at full resolution, docs/deploy.md)")
    p.set_defaults(func=run)


def run(args) -> int:
    out = Path(args.output)
    if out.suffix.lower() != ".onnx":
        raise CLIError(f"-o {out}: the output must end in .onnx")
    if not out.parent.is_dir():
        raise CLIError(f"-o {out}: the folder {out.parent} does not exist")
    import os

    if not os.access(out.parent, os.W_OK):  # before the tracing, which takes a while
        raise CLIError(f"-o {out}: the folder {out.parent} is not writable")
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise CLIError("export needs the onnx package: pip install frsnet[onnx]") from None
    from frsnet.deploy.onnx_export import export_onnx, size_multiple

    from .predict_models import load_torch_model

    model = load_torch_model(args, "cpu")
    if not hasattr(model, "pad_multiple"):
        raise CLIError(f"--model {args.model}: only FRSNet models can be exported (seeded iCFR, padding contract)")
    passes = graph_passes(args.passes)
    m = size_multiple(model, passes)
    if args.fixed and (args.fixed[0] % m or args.fixed[1] % m or min(args.fixed) < 1):
        raise CLIError(f"--fixed {args.fixed[0]} {args.fixed[1]}: both must be positive multiples of {m}")
    meta = {"frsnet.weights": args.weights}
    wpath = Path(str(args.weights))
    if wpath.suffix == ".safetensors" and wpath.is_file():
        from frsnet.weights_io import read_metadata

        meta["frsnet.weights_metadata"] = read_metadata(wpath)
    elif args.weights == "default":
        from frsnet.weights_io import bundled_weights_path, read_metadata

        bundled = bundled_weights_path(args.model)
        if bundled is not None:
            meta["frsnet.weights_metadata"] = read_metadata(bundled)
    print(f"frsnet export: tracing {args.model} ({passes} pass{'es' if passes == 2 else ''}) ...", file=sys.stderr)
    try:
        export_onnx(model, out, passes=passes, size=tuple(args.fixed) if args.fixed else None,
                    dynamic=args.fixed is None, metadata=meta)
    except OSError as exc:
        raise CLIError(f"-o {out}: cannot write ({exc.strerror or exc})") from None
    size = f"fixed {args.fixed[1]}x{args.fixed[0]}" if args.fixed else f"any size (padded to multiples of {m})"
    print(f"frsnet export: {out} ({out.stat().st_size / 2**20:.1f} MiB), {size}; checked with onnx.checker")
    return 0
