"""Reporting of a benchmark run (the report dict of :func:`frsnet.bench.profile.run_benchmark`).

The report is ``{"meta": ..., "cases": [record, ...], "ratios": [...]}``; this module turns it into
side-by-side ratios (:func:`compute_ratios`), a Table-3-like Markdown table (:func:`format_markdown`),
the growth plot of peak memory and latency against the pixel count (:func:`plot_growth`) and the
three files ``frsnet bench`` writes (:func:`write_outputs`). Nothing here measures anything.
"""
from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

#: Side-by-side pairs reported as ratios ``a / b`` when both models are benchmarked.
KNOWN_PAIRS: tuple[tuple[str, str], ...] = (
    ("frsnet_aa", "aanet"), ("frsnet_aa_fast", "aanet"), ("frsnet_ga", "ganet_deep"), ("frsnet_ga_fast", "ganet_deep"))


def _method(rec: dict) -> str:
    """Table label of a case: the model, and the backend unless it is torch."""
    backend = rec.get("backend") or "torch"
    return rec["model"] if backend == "torch" else f"{rec['model']} ({backend})"


def _fmt_bytes(n) -> str:
    return "—" if n is None else f"{n / 2**30:.2f}G"


def _fmt_flops(n) -> str:
    if n is None:
        return "—"
    return f"{n / 1e12:.2f}T" if n >= 1e12 else f"{n / 1e9:.1f}G"


def _fmt_ms(s) -> str:
    return "—" if s is None else f"{s * 1e3:.0f}"


def _one_line(rec: dict) -> str:
    if rec["status"] != "ok":
        return f"{_method(rec)} @ {rec['resolution']}: {rec['status']} ({rec.get('error')})"
    return (f"{_method(rec)} @ {rec['resolution']}: params={rec['params'] / 1e6:.2f}M flops={_fmt_flops(rec['flops'])} "
            f"mem={_fmt_bytes(rec['peak_mem_bytes'])} time={_fmt_ms(rec['latency_s'])} ms")


def compute_ratios(report: dict, pairs: Sequence[tuple[str, str]] | None = None) -> list[dict]:
    """``a / b`` of FLOPs, peak memory and latency per size for each pair with both models present.

    Default pairs: :data:`KNOWN_PAIRS` present in the run, else the first two models; each pair on
    every backend of the run, and each model on every ONNX backend against itself on torch (the
    labels name the backend, as in the table). A ratio whose inputs are missing (OOM) is None.
    """
    cases = report["cases"]
    models = report["meta"].get("models") or list(dict.fromkeys(c["model"] for c in cases))
    backends = report["meta"].get("backends") or list(dict.fromkeys(c.get("backend") or "torch" for c in cases))
    if pairs is None:
        pairs = [p for p in KNOWN_PAIRS if p[0] in models and p[1] in models]
        if not pairs and len(models) >= 2:
            pairs = [(models[0], models[1])]
    by = {(c["model"], c.get("backend") or "torch", c["resolution"]): c for c in cases}
    combos = [((a, bk), (b, bk)) for bk in backends for a, b in pairs]
    if "torch" in backends:
        combos += [((m, bk), (m, "torch")) for m in models for bk in backends if bk != "torch"]
    out = []
    for (a, ba), (b, bb) in combos:
        for label in report["meta"].get("resolutions") or dict.fromkeys(c["resolution"] for c in cases):
            ca, cb = by.get((a, ba, label)), by.get((b, bb, label))
            if ca is None or cb is None:
                continue

            def ratio(key):
                va, vb = ca.get(key), cb.get(key)
                if va is None or vb is None or vb == 0:
                    return None
                if key != "flops" and (ca["status"] != "ok" or cb["status"] != "ok"):
                    return None
                return round(va / vb, 4)

            out.append({"a": _method(ca), "b": _method(cb), "resolution": label, "flops": ratio("flops"),
                        "memory": ratio("peak_mem_bytes"), "time": ratio("latency_s"),
                        "status": f"{ca['status']}/{cb['status']}"})
    return out


def format_markdown(report: dict) -> str:
    """A Table-3-like Markdown table, then the side-by-side ratios."""
    meta = report["meta"]
    dev = meta.get("gpu") if meta["device"] == "cuda" else meta.get("host_cpu")
    threads = sorted({c["threads"] for c in report["cases"] if c.get("threads")}) or [meta.get("torch_threads")]
    lines = [
        f"Device: {meta['device']} ({dev}), precision {meta['precision']}, torch {meta['torch']}, "
        f"{'/'.join(str(t) for t in threads)} thread(s); started {meta['started']}, load {meta.get('load_before')} → "
        f"{meta.get('load_after')}; median of {meta['runs']} runs after {meta['warmup']} warm-up"
        + (f" ({meta['runs_large']} run(s) after {meta['warmup'] if meta.get('warmup_large') is None else meta['warmup_large']} at ≥ "
           f"{meta['large_megapixels']} MP)" if meta.get("runs_large") else "")
        + ("; BatchNorm folded into the convolutions (--fuse-bn)" if meta.get("fuse_bn") else "")
        + ".",
        "",
        "| Method | Resolution | D_cv | D_max | Params | Mem | FLOPs | Time [ms] | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in report["cases"]:
        d_cv = "/".join(str(d) for d in c["d_cv"]) if c.get("d_cv") else "—"
        dmax = "—" if c.get("max_disparity") is None else f"{c['max_disparity']:g}"
        params = "—" if c.get("params") is None else f"{c['params'] / 1e6:.2f}M"
        if c["status"] == "ok":
            mem, t = _fmt_bytes(c["peak_mem_bytes"]), _fmt_ms(c["latency_s"])
        else:
            mem, t = c["status"], c["status"]
        res = f"{c['resolution']} ({c['height']}×{c['width']})"
        lines.append(f"| {_method(c)} | {res} | {d_cv} | {dmax} | {params} | {mem} | {_fmt_flops(c.get('flops'))} "
                     f"| {t} | {c.get('load_before')} |")
    ratios = report.get("ratios") or []
    if ratios:
        lines += ["", "| Ratio | Resolution | FLOPs | Mem | Time |", "|---|---|---|---|---|"]
        for r in ratios:
            f = lambda v: "—" if v is None else f"{v:.2f}×"  # noqa: E731
            lines.append(f"| {r['a']} / {r['b']} | {r['resolution']} | {f(r['flops'])} | {f(r['memory'])} "
                         f"| {f(r['time'])} |")
    lines += ["", "FLOPs: FlopCounterMode, one forward, convolutions and matmuls as 2 × MACs. Mem: "
              + ("torch.cuda.max_memory_allocated." if meta["device"] == "cuda" else
                 "peak resident memory of the case's child process minus its resident memory before the model "
                 "was built (weights + inputs + activations)."), ""]
    return "\n".join(lines)


def plot_growth(report: dict, path: str | os.PathLike) -> bool:
    """Time against megapixels per model (paper's growth figure). Returns False without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("frsnet bench: matplotlib is not installed (pip install matplotlib); no plot written", file=sys.stderr)
        return False
    meta = report["meta"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name in dict.fromkeys(_method(c) for c in report["cases"]):
        cs = [c for c in report["cases"] if _method(c) == name]
        ok = [c for c in cs if c["status"] == "ok"]
        line = ax.plot([c["megapixels"] for c in ok], [c["latency_s"] for c in ok], marker="o", label=name)[0]
        bad = [c for c in cs if c["status"] != "ok"]
        if bad and ok:  # the curve ends where the model no longer fits: mark the first failure
            ax.plot([bad[0]["megapixels"]], [ok[-1]["latency_s"]], marker="x", ms=10, color=line.get_color(),
                    linestyle="none")
            ax.annotate(bad[0]["status"], (bad[0]["megapixels"], ok[-1]["latency_s"]), textcoords="offset points",
                        xytext=(4, 4), fontsize=8, color=line.get_color())
    ax.set_xlabel("input size [megapixels]")
    ax.set_ylabel("time per pair [s]")
    dev = meta.get("gpu") if meta["device"] == "cuda" else meta.get("host_cpu")
    ax.set_title(f"{meta['device']} {meta['precision']} — {dev}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def write_outputs(report: dict, out_dir: str | os.PathLike, stem: str | None = None) -> dict[str, str]:
    """Write ``<stem>.json``, ``<stem>.md`` and ``<stem>.png`` (stem ``bench-<device>-<precision>``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = stem or f"bench-{report['meta']['device']}-{report['meta']['precision']}"
    paths = {"json": out / f"{stem}.json", "markdown": out / f"{stem}.md", "plot": out / f"{stem}.png"}
    from frsnet.io.atomic import StagedOutputs

    with StagedOutputs() as staged:  # the report's files appear together or not at all
        staged.stage(paths["json"]).write_text(json.dumps(report, indent=1) + "\n")
        staged.stage(paths["markdown"]).write_text(format_markdown(report))
        plot_tmp = staged.stage(paths["plot"])
        if not plot_growth(report, plot_tmp):
            staged.unstage(paths["plot"])
            del paths["plot"]
    return {k: str(v) for k, v in paths.items()}
