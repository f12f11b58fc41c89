"""``frsnet bench``: parameters, FLOPs, peak memory and latency per model and input size (Table 3)."""
from __future__ import annotations

from .common import CLIError, add_device_options, fail, resolve_device
from .guards import check_number, check_output_dir


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="efficiency benchmark: params, FLOPs, peak memory, latency per model and size",
        description="Benchmark registered models (random weights, batch 1, eval, no_grad) at several input "
        "sizes; each case runs in its own process and an out-of-memory case is recorded as OOM. Writes "
        "bench-<device>-<precision>.{json,md,png} into -o.",
    )
    p.add_argument("--models", default="frsnet_aa,aanet",
                   help="comma-separated registered model names (see `frsnet models`); default frsnet_aa,aanet")
    p.add_argument("--resolutions", default="kitti,hd,4k,6k",
                   help="comma-separated sizes: kitti (384x1248), hd (720x1280), 4k (2160x3840), "
                   "6k (3240x6144) or HxW; default all four")
    add_device_options(p)
    p.add_argument("--runs", type=int, default=5, help="timed runs per case (median reported); default 5")
    p.add_argument("--warmup", type=int, default=1, help="untimed warm-up runs per case; default 1")
    p.add_argument("--runs-large", type=int, default=None, metavar="N",
                   help="timed runs for sizes of at least --large-mp megapixels (e.g. 1 for 4K/6K on a CPU)")
    p.add_argument("--warmup-large", type=int, default=None, metavar="N",
                   help="warm-up runs for sizes of at least --large-mp megapixels (default: --warmup)")
    p.add_argument("--large-mp", type=float, default=4.0, help="threshold for --runs-large; default 4.0 MP")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads per case (default: torch's)")
    p.add_argument("--mem-limit", type=float, default=None, metavar="GIB",
                   help="CPU: cap each case's extra address space at GIB (default: available RAM − 1 GiB)")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="give up on a case after S seconds")
    p.add_argument("--fuse-bn", action="store_true",
                   help="fold eval BatchNorm into the preceding convolutions (same results up to rounding)")
    p.add_argument("--backends", default="torch", metavar="LIST",
                   help="comma-separated: torch, onnxruntime, openvino (the ONNX graph of each model, exported "
                        "once, one pass; extras [onnx] / [openvino]); default torch")
    p.add_argument("--in-process", action="store_true",
                   help="run cases in this process (faster start; CPU memory is then not per case)")
    p.add_argument("-o", "--output", default="bench_out", metavar="OUT_DIR",
                   help="folder for the JSON, Markdown table and PNG plot; default ./bench_out")
    p.set_defaults(func=run)


def run(args) -> int:
    import frsnet
    from frsnet.bench.profile import parse_list, parse_resolution, run_benchmark
    from frsnet.bench.report import write_outputs

    try:
        check_number("--large-mp", args.large_mp, low=0, low_open=True, allow_none=False)
        check_number("--mem-limit", args.mem_limit, low=0, low_open=True)
        check_number("--timeout", args.timeout, low=0, low_open=True)
        check_number("--threads", args.threads, low=1, integer=True)
        check_output_dir(args.output, "-o")
        device = resolve_device(args.device)
        models = parse_list(args.models)
        if not models:
            raise CLIError("--models is empty")
        known = set(frsnet.list_models(include_test=True))
        unknown = [m for m in models if m not in known]
        if unknown:
            raise CLIError(f"unknown model(s) {', '.join(unknown)}; registered: {', '.join(frsnet.list_models())}")
        try:
            sizes = [parse_resolution(r) for r in parse_list(args.resolutions)]
        except ValueError as exc:
            raise CLIError(str(exc)) from None
        if not sizes:
            raise CLIError("--resolutions is empty")
        if args.runs < 1 or args.warmup < 0 or (args.runs_large is not None and args.runs_large < 1) \
                or (args.warmup_large is not None and args.warmup_large < 0):
            raise CLIError("--runs/--runs-large must be >= 1 and --warmup >= 0")
        from frsnet.bench.profile import check_backends

        try:
            backends = check_backends(parse_list(args.backends), args.precision, device.type)
        except ValueError as exc:
            raise CLIError(str(exc)) from None
        _check_extras(backends)
        if args.precision == "fp16" and device.type == "cpu":
            print("frsnet bench: note: fp16 autocast on a CPU is usually slower than bf16", flush=True)
    except CLIError as exc:
        return fail(str(exc))
    limit = "auto" if args.mem_limit is None else int(args.mem_limit * 2**30)
    report = run_benchmark(
        models, sizes, device=device.type, precision=args.precision, runs=args.runs, warmup=args.warmup,
        runs_large=args.runs_large, warmup_large=args.warmup_large, large_megapixels=args.large_mp, threads=args.threads,
        isolate=not args.in_process, mem_limit_bytes=limit, timeout=args.timeout, fuse_bn=args.fuse_bn,
        log=lambda s: print(s, flush=True), backends=backends,
    )
    import shlex
    import sys

    report["meta"]["command"] = "frsnet " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    paths = write_outputs(report, args.output)
    from frsnet.bench.report import format_markdown

    print()
    print(format_markdown(report))
    for kind, path in paths.items():
        print(f"wrote {kind}: {path}")
    return 0


def _check_extras(backends) -> None:
    """A one-line error (not a traceback in every case) when a backend's package is missing."""
    import importlib.util

    from frsnet.deploy.runtimes import EXTRA

    for b in backends:
        if b in EXTRA:
            for module in ("onnx", b):  # the exporter, then the runtime
                if importlib.util.find_spec(module) is None:
                    raise CLIError(f"--backends {b} needs the {module!r} package: pip install 'frsnet[{EXTRA[b]}]'")
