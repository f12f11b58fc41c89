"""Efficiency benchmark: parameters, FLOPs, peak memory and latency per model and input size.

One *case* is one registered model at one input size ``H×W`` (batch 1, a random stereo pair, random
weights, ``eval()`` + ``no_grad``), at one precision (autocast) on one device. For each case:

* ``params``: number of parameters.
* ``flops``: FLOPs of one forward counted by :class:`torch.utils.flop_counter.FlopCounterMode` on the
  ``meta`` device (shapes only: no memory, no time). The counter counts convolutions and matrix
  products as **2 × MACs**; element-wise ops, ``grid_sample``, softmax and pooling are not counted.
* ``peak_mem_bytes``: CUDA: ``torch.cuda.max_memory_allocated`` over warm-up and timed runs (weights,
  inputs and activations). CPU: peak resident memory (``VmHWM``) of the child process that ran the case
  minus its resident memory before the model was built, i.e. the same "weights + inputs + activations"
  quantity; ``peak_rss_bytes`` keeps the raw process peak.
* ``latency_s``: median of ``runs`` timed forwards after ``warmup`` untimed ones (CUDA synchronised).

``backend``: ``"torch"`` (the default), or ``"onnxruntime"`` / ``"openvino"``: the model (BatchNorm
folded when asked) is exported once per model to ONNX with dynamic height and width
(:func:`frsnet.deploy.onnx_export.export_onnx`, one pass, as the torch case runs) and the case times
:class:`frsnet.deploy.runtimes.OnnxStereo` on it, host-side padding included; ``precision`` is then
the runtime's (``bf16``: OpenVINO only). Memory is measured the same way (the export happens in the
parent, before the child starts).

A case runs in its own child process (``isolate=True``, the default) so that CPU peak memory is per
case and an out-of-memory — ``torch.OutOfMemoryError``, ``MemoryError``, an allocator failure, a child
killed by the kernel, or a pre-estimate above the available RAM — is recorded as status ``"OOM"``
instead of crashing the benchmark. On CPU the child's address space is capped near the available RAM
(``mem_limit``) so a too-large case fails inside the child rather than pushing the shared machine into
swap or the OOM killer.
"""
from __future__ import annotations

import json
import os
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from frsnet.deploy.runtimes import BACKENDS  # the inference backends measure_case can time
from frsnet.bench.report import KNOWN_PAIRS, _method, _one_line, compute_ratios  # noqa: F401  (KNOWN_PAIRS: public here too)
from frsnet.models.fuse import fuse_batchnorm  # noqa: F401  (re-exported: --fuse-bn)
from frsnet.bench.host import _load, _now, _proc_status_bytes, available_memory_bytes, environment

#: Named input sizes ``(H, W)`` (paper Table 3 / growth figure).
RESOLUTIONS: dict[str, tuple[int, int]] = {
    "kitti": (384, 1248),
    "hd": (720, 1280),
    "4k": (2160, 3840),
    "6k": (3240, 6144),
}


#: Fields of every case record (also those of an OOM / error record, with ``None`` where unmeasured).
CASE_FIELDS = (
    "model", "backend", "resolution", "height", "width", "megapixels", "device", "precision", "status", "error",
    "params", "flops", "d_cv", "max_disparity", "peak_mem_bytes", "peak_rss_bytes", "latency_s",
    "latencies_s", "runs", "warmup", "threads", "load_before", "load_after",
)

_OOM_MESSAGES = ("out of memory", "can't allocate memory", "cannot allocate memory", "bad_alloc",
                 "not enough memory")


# ---------------------------------------------------------------------------------------------- parsing
def parse_resolution(text: str) -> tuple[str, int, int]:
    """``"kitti"`` / ``"hd"`` / ``"4k"`` / ``"6k"`` or ``"HxW"`` → ``(label, H, W)``."""
    key = text.strip().lower()
    if key in RESOLUTIONS:
        return (key, *RESOLUTIONS[key])
    parts = key.replace("×", "x").split("x")
    if len(parts) == 2 and all(p.isdigit() for p in parts):
        h, w = int(parts[0]), int(parts[1])
        if h >= 1 and w >= 1:
            return (f"{h}x{w}", h, w)
    raise ValueError(f"bad resolution {text!r}: use one of {', '.join(RESOLUTIONS)} or HxW (e.g. 384x1248)")


def parse_list(text: str) -> list[str]:
    """``"a,b, c"`` → ``["a", "b", "c"]`` (empty items dropped)."""
    return [t.strip() for t in str(text).split(",") if t.strip()]


# ---------------------------------------------------------------------------------------------- counting
def count_parameters(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def count_flops(model: torch.nn.Module, inputs: Sequence[torch.Tensor]) -> int:
    """FLOPs (2 × MACs of convolutions / matmuls) of one ``model(*inputs)`` forward, without gradients."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(*inputs)
    return int(counter.get_total_flops())


def count_model_flops(name: str, height: int, width: int, **overrides) -> int:
    """FLOPs of registered model ``name`` on a ``1×3×H×W`` pair, counted on the meta device (no memory)."""
    import frsnet

    model = frsnet.create_model(name, **overrides).eval().to("meta")
    # uint8 input: the model's float-range check needs real values, uint8 is converted unchecked.
    x = torch.empty(1, 3, height, width, dtype=torch.uint8, device="meta")
    return count_flops(model, (x, x))


def model_summary(model: torch.nn.Module) -> dict:
    """``params``, ``d_cv`` (hypotheses per iCFR scale, coarse → fine) and ``max_disparity`` (px)."""
    heads = getattr(model, "heads", None)
    d_cv = None
    if heads is not None:
        d_cv = [int(getattr(h, "num_disp")) for h in heads.values() if hasattr(h, "num_disp")] or None
    dmax = getattr(model, "max_disparity", None)
    return {
        "params": count_parameters(model),
        "d_cv": d_cv,
        "max_disparity": float(dmax) if dmax is not None else None,
    }


def is_oom_error(exc: BaseException) -> bool:
    """True for CUDA/CPU out-of-memory failures (typed or reported as an allocator RuntimeError)."""
    if isinstance(exc, (torch.OutOfMemoryError, MemoryError)):
        return True
    return isinstance(exc, RuntimeError) and any(m in str(exc).lower() for m in _OOM_MESSAGES)


def _empty_record(spec: dict) -> dict:
    rec = {k: None for k in CASE_FIELDS}
    h, w = int(spec["height"]), int(spec["width"])
    rec.update(
        model=spec["model"], backend=spec.get("backend", "torch"), resolution=spec.get("resolution") or f"{h}x{w}", height=h, width=w,
        megapixels=round(h * w / 1e6, 4), device=spec.get("device", "cpu"), precision=spec.get("precision", "fp32"),
        runs=int(spec.get("runs", 1)), warmup=int(spec.get("warmup", 0)), threads=spec.get("threads"),
        status="error", latencies_s=[],
    )
    return rec


# ---------------------------------------------------------------------------------------------- one case
def measure_case(spec: dict, model: torch.nn.Module | None = None) -> dict:
    """Run one case in this process and return its record (see :data:`CASE_FIELDS`).

    ``spec``: ``model`` (registered name), ``height``, ``width``, optional ``resolution`` label,
    ``device`` (``"cpu"``/``"cuda"``), ``precision`` (``fp32``/``bf16``/``fp16``), ``runs``, ``warmup``,
    ``threads``, ``count_flops`` (default True), ``fuse_bn`` (fold BN into convs, :func:`fuse_batchnorm`),
    ``overrides`` (builder kwargs). ``model``: an already
    built module to use instead of ``create_model(spec["model"])`` (tests). Out-of-memory becomes
    ``status="OOM"``; any other exception ``status="error"`` with its message.
    ``peak_mem_bytes`` on CPU is only meaningful in a fresh process (:func:`run_case_isolated`).
    """
    import frsnet

    from frsnet.cli.common import autocast_dtype

    rec = _empty_record(spec)
    rec["load_before"] = _load()
    if spec.get("threads"):
        torch.set_num_threads(int(spec["threads"]))
    rec["threads"] = torch.get_num_threads()
    device = torch.device(rec["device"])
    backend = rec["backend"]
    dtype = autocast_dtype(rec["precision"]) if backend == "torch" else None
    h, w = rec["height"], rec["width"]
    rss0 = _proc_status_bytes("VmRSS")
    try:
        if model is None:
            model = frsnet.create_model(spec["model"], **spec.get("overrides", {}))
        rec.update(model_summary(model))
        if spec.get("count_flops", True):
            try:
                rec["flops"] = count_model_flops(spec["model"], h, w, **spec.get("overrides", {}))
            except Exception:  # a model that cannot run on meta: count on the real device below
                rec["flops"] = None
        model = model.eval().to(device)
        if spec.get("fuse_bn"):
            fuse_batchnorm(model)
        if backend == "torch":  # as frsnet predict runs it: bf16 / fp16 channels_last, bf16-native converted
            from frsnet.precision import as_precision

            model = as_precision(model, rec["precision"])
        else:  # the graph exported by the parent (run_benchmark) replaces the module
            from frsnet.deploy.runtimes import OnnxStereo

            if not spec.get("onnx"):
                raise ValueError(f"backend {backend!r} needs the exported graph (spec 'onnx')")
            del model
            model = OnnxStereo(spec["onnx"], backend, threads=rec["threads"], precision=rec["precision"])
        gen = torch.Generator().manual_seed(0)
        left = torch.rand(1, 3, h, w, generator=gen).to(device)
        right = torch.rand(1, 3, h, w, generator=gen).to(device)
        if spec.get("count_flops", True) and rec["flops"] is None:
            rec["flops"] = count_flops(model, (left, right))
        if device.type == "cuda":
            torch.cuda.synchronize(device)
            torch.cuda.reset_peak_memory_stats(device)

        def forward():
            with torch.no_grad(), torch.autocast(device.type, dtype=dtype, enabled=dtype is not None):
                out = model(left, right)
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            return out

        for _ in range(rec["warmup"]):
            forward()
        times = []
        for _ in range(max(1, rec["runs"])):
            t0 = time.perf_counter()
            out = forward()
            times.append(time.perf_counter() - t0)
            del out
        rec["latencies_s"] = [round(t, 6) for t in times]
        rec["latency_s"] = round(statistics.median(times), 6)
        if device.type == "cuda":
            rec["peak_mem_bytes"] = int(torch.cuda.max_memory_allocated(device))
        else:
            hwm = _proc_status_bytes("VmHWM")
            rec["peak_rss_bytes"] = hwm
            if hwm is not None and rss0 is not None:
                rec["peak_mem_bytes"] = hwm - rss0
        rec["status"] = "ok"
    except BaseException as exc:  # noqa: BLE001 - a benchmark case must never crash the run
        if isinstance(exc, KeyboardInterrupt):
            raise
        rec["status"] = "OOM" if is_oom_error(exc) else "error"
        rec["error"] = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"[:300]
    finally:
        rec["load_after"] = _load()
        if device.type == "cuda" and torch.cuda.is_available():
            torch.cuda.empty_cache()
    return rec


def _child_main(spec_path: str, out_path: str) -> int:
    """Entry of the per-case child: read the spec, cap the address space, measure, write the record."""
    with open(spec_path) as f:
        spec = json.load(f)
    limit = spec.get("mem_limit_bytes")
    if limit and spec.get("device", "cpu") == "cpu":
        # Cap *additional* address space: what the interpreter + torch already map, plus the limit.
        size = _proc_status_bytes("VmSize") or 0
        cap = int(size + limit)
        resource.setrlimit(resource.RLIMIT_AS, (cap, resource.getrlimit(resource.RLIMIT_AS)[1]))
    rec = measure_case(spec)
    with open(out_path, "w") as f:
        json.dump(rec, f)
    return 0


def run_case_isolated(spec: dict, timeout: float | None = None) -> dict:
    """Run :func:`measure_case` in a fresh child process; a killed or timed-out child is recorded too."""
    src_dir = str(Path(__file__).resolve().parents[2])  # .../src, so the child imports this frsnet
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([src_dir] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    with tempfile.TemporaryDirectory(prefix="frsnet-bench-") as tmp:
        spec_path, out_path = os.path.join(tmp, "spec.json"), os.path.join(tmp, "out.json")
        with open(spec_path, "w") as f:
            json.dump(spec, f)
        cmd = [sys.executable, "-m", "frsnet.bench.profile", spec_path, out_path]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            rec = _empty_record(spec)
            rec["status"], rec["error"] = "timeout", f"case exceeded {timeout:g} s"
            return rec
        if proc.returncode == 0 and os.path.exists(out_path):
            with open(out_path) as f:
                return json.load(f)
        rec = _empty_record(spec)
        rc = proc.returncode
        tail = (err or "").strip().splitlines()[-1:] or [""]
        if rc is not None and rc < 0 and -rc == signal.SIGKILL:
            rec["status"], rec["error"] = "OOM", "child killed (SIGKILL: the kernel's OOM killer?)"
        elif any(m in (err or "").lower() for m in _OOM_MESSAGES) or "MemoryError" in (err or ""):
            rec["status"], rec["error"] = "OOM", tail[0][:300]
        else:
            rec["error"] = f"child exited with {rc}: {tail[0][:300]}"
        return rec


# ---------------------------------------------------------------------------------------------- a run
def check_backends(backends, precision: str, device: str) -> list[str]:
    """The backends to time, de-duplicated in order; ``ValueError`` (naming ``--backends``) for an
    unknown one or a combination not benchmarked: onnxruntime in fp32 only, OpenVINO in fp32/bf16,
    both on the CPU only. The CLI and :func:`run_benchmark` share this one check."""
    backends = list(dict.fromkeys(backends))
    bad = [b for b in backends if b not in BACKENDS]
    if bad or not backends:
        raise ValueError(f"--backends: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(BACKENDS)}")
    if precision != "fp32" and "onnxruntime" in backends:
        raise ValueError(f"--backends onnxruntime runs the exported graph in fp32 only, not {precision}")
    if precision in ("fp16", "bf16-native") and "openvino" in backends:
        raise ValueError(f"--backends openvino is benchmarked in fp32 or bf16, not {precision}")
    if device != "cpu" and any(b != "torch" for b in backends):
        raise ValueError("--backends onnxruntime/openvino are benchmarked on the CPU (--device cpu)")
    return backends


def run_benchmark(
    models: Sequence[str],
    resolutions: Sequence[str | tuple[str, int, int]],
    device: str = "cpu",
    precision: str = "fp32",
    runs: int = 5,
    warmup: int = 1,
    runs_large: int | None = None,
    warmup_large: int | None = None,
    large_megapixels: float = 4.0,
    threads: int | None = None,
    isolate: bool = True,
    mem_limit_bytes: int | None | str = "auto",
    timeout: float | None = None,
    fuse_bn: bool = False,
    log: Callable[[str], None] | None = print,
    backends: Sequence[str] = ("torch",),
) -> dict:
    """Benchmark every model at every size, sizes ascending, models interleaved at each size.

    Interleaving (all models at one size, then the next size) keeps the side-by-side ratios fair when
    the machine's load drifts. ``runs_large``: timed runs for sizes of at least ``large_megapixels``
    (e.g. 1 at 4K/6K on a CPU), ``warmup_large`` likewise for the warm-up runs (the first-call
    overhead is small next to a 4K forward). ``mem_limit_bytes`` (CPU, isolated children): ``"auto"`` = available
    RAM minus 1 GiB, None = no cap. On CPU a case whose memory, extrapolated linearly in pixels from
    the model's largest finished case, exceeds the available RAM is recorded as OOM without running,
    and so is every size above one that ran out of memory.

    ``backends``: each model is timed on each (see the module docstring); the ONNX graphs are exported
    once, before the first case, into a temporary folder.

    Returns ``{"meta": {...}, "cases": [record, ...], "ratios": [...]}``.
    """
    import frsnet

    known = set(frsnet.list_models(include_test=True))
    unknown = [m for m in models if m not in known]
    if unknown:
        raise ValueError(f"unknown model(s) {unknown}; registered: {', '.join(sorted(known))}")
    from frsnet.precision import PRECISIONS

    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if runs < 1 or warmup < 0:
        raise ValueError(f"need runs >= 1 and warmup >= 0, got runs={runs}, warmup={warmup}")
    backends = check_backends(backends, precision, device)
    sizes = [r if isinstance(r, tuple) else parse_resolution(r) for r in resolutions]
    sizes = sorted(dict.fromkeys(sizes), key=lambda s: s[1] * s[2])
    meta = environment(device, precision)
    meta.update(runs=runs, warmup=warmup, runs_large=runs_large, warmup_large=warmup_large, large_megapixels=large_megapixels,
                fuse_bn=fuse_bn, models=list(models), backends=backends, resolutions=[s[0] for s in sizes])
    seen_ok: dict[str, tuple[int, int]] = {}  # case key -> (pixels, peak_mem) of its largest finished case
    oom_at: dict[str, int] = {}  # case key -> pixels of its smallest OOM case
    cases = []
    graphs_dir = tempfile.TemporaryDirectory(prefix="frsnet-bench-onnx-")
    graphs, not_exported = _export_graphs(models, backends, fuse_bn, graphs_dir.name, log)
    for label, h, w in sizes:
        px = h * w
        large = px / 1e6 >= large_megapixels
        n_runs = runs_large if (runs_large is not None and large) else runs
        n_warm = warmup_large if (warmup_large is not None and large) else warmup
        for name, backend in ((m, b) for m in models for b in backends):
            key = name if backend == "torch" else f"{name}@{backend}"
            spec = dict(model=name, backend=backend, resolution=label, height=h, width=w, device=device,
                        precision=precision, runs=n_runs, warmup=n_warm, threads=threads, fuse_bn=fuse_bn)
            if backend != "torch":
                spec["onnx"] = graphs.get(name)
            avail = available_memory_bytes() if device == "cpu" else None
            if device == "cpu" and isolate:
                limit = mem_limit_bytes
                if limit == "auto":
                    limit = None if avail is None else max(avail - (1 << 30), 1 << 28)
                spec["mem_limit_bytes"] = limit
            skip = None
            if backend != "torch" and name in not_exported:
                skip = not_exported[name]
            elif key in oom_at and px >= oom_at[key]:
                skip = "skipped: a smaller size already ran out of memory"
            elif device == "cpu" and avail is not None and key in seen_ok:
                p0, m0 = seen_ok[key]
                estimate = max(m0, 1) * px / p0
                if estimate > avail:
                    skip = (f"skipped: estimated {estimate / 2**30:.1f} GiB (linear in pixels) > "
                            f"{avail / 2**30:.1f} GiB available")
            if skip:
                rec = _empty_record(spec)
                rec["status"], rec["error"] = ("OOM" if skip.startswith("skipped") else "error"), skip
                try:
                    rec.update(model_summary(frsnet.create_model(name)))
                    rec["flops"] = count_model_flops(name, h, w)
                except Exception:  # noqa: BLE001 - counting is best effort for a skipped case
                    pass
            else:
                if log:
                    log(f"[bench] {_method(spec)} @ {label} ({h}x{w}) {device} {precision}: runs={n_runs} "
                        f"warmup={n_warm} load={_load()}")
                rec = run_case_isolated(spec, timeout) if isolate else measure_case(spec)
            if rec["status"] == "ok" and rec.get("peak_mem_bytes") is not None:
                if key not in seen_ok or px > seen_ok[key][0]:
                    seen_ok[key] = (px, int(rec["peak_mem_bytes"]))
            elif rec["status"] == "OOM":
                oom_at[key] = min(px, oom_at.get(key, px))
            if log:
                log("[bench]   " + _one_line(rec))
            cases.append(rec)
    graphs_dir.cleanup()
    meta["finished"] = _now()
    meta["load_after"] = _load()
    report = {"meta": meta, "cases": cases}
    report["ratios"] = compute_ratios(report)
    return report


def _export_graphs(models: Sequence[str], backends: Sequence[str], fuse_bn: bool, folder: str,
                   log: Callable[[str], None] | None) -> tuple[dict[str, str], dict[str, str]]:
    """``({model: path of its ONNX graph}, {model: why it could not be exported})`` for the ONNX
    backends (the cases of a model that cannot be exported are recorded as errors)."""
    graphs: dict[str, str] = {}
    errors: dict[str, str] = {}
    if all(b == "torch" for b in backends):
        return graphs, errors
    import frsnet
    from frsnet.deploy.onnx_export import export_onnx

    for name in models:
        path = os.path.join(folder, f"{name}.onnx")
        try:
            model = frsnet.create_model(name).eval()
            if fuse_bn:
                fuse_batchnorm(model)
            t0 = time.perf_counter()
            export_onnx(model, path, passes=1)
            graphs[name] = path
            if log:
                log(f"[bench] exported {name} to ONNX in {time.perf_counter() - t0:.1f} s")
        except Exception as exc:  # noqa: BLE001 - a model the exporter refuses is reported, not fatal
            errors[name] = f"not exportable to ONNX: {type(exc).__name__}: {str(exc).strip()[:200]}"
    return graphs, errors


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: python -m frsnet.bench.profile SPEC.json OUT.json  (internal: one benchmark case)")
    sys.exit(_child_main(sys.argv[1], sys.argv[2]))
