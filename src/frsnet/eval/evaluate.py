"""Score a disparity source over a data set: the evaluation loop and its reports.

The predictors (:class:`NetworkPredictor`, :class:`HintedPasses`, :class:`SGBMPredictor`,
:class:`FilePredictor`) live in :mod:`frsnet.eval.predictors` and are importable from here too.
:func:`evaluate` runs one over a dataset into a :class:`~frsnet.eval.metrics.MetricAccumulator`,
keeping the worst pairs for error maps (items with a ``group`` label, e.g. from an index manifest, are
pooled per group too); :func:`write_reports` writes the CSV / JSON / Markdown.
A pair that cannot be scored raises :class:`PairError` (message naming the file), or, with
``keep_going``, is recorded as failed.
"""
from __future__ import annotations

import csv
import heapq
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import torch

from .metrics import METRIC_LABELS, METRICS, MetricAccumulator
from .predictors import (  # noqa: F401  (re-exported: the public import path of the predictors)
    FilePredictor, HintedPasses, NetworkPredictor, PairError, SGBMPredictor, _sync, gt_max_disparity, resize_disparity,
    resize_images, safe_stem, scaled_size,
)


def _np2d(t) -> np.ndarray:
    a = t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else np.asarray(t)
    return a.reshape(a.shape[-2:])


def machine_info(device: torch.device | str | None = None) -> dict:
    info = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
    }
    try:  # the CPU's marketing name, where the OS tells it (Linux)
        with open("/proc/cpuinfo") as f:
            info["cpu_model"] = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    if device is not None and torch.device(device).type == "cuda":
        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    try:
        import cv2

        info["opencv"] = cv2.__version__
    except ImportError:
        pass
    return info


def _sample_name(dataset, i: int) -> str:
    """The pair's name before loading it (for messages when loading fails), if the dataset knows it."""
    samples = getattr(dataset, "samples", None)
    try:
        return str(samples[i][0])
    except (TypeError, IndexError, KeyError):
        return f"pair#{i}"


def evaluate(
    dataset,
    predictor: Callable[[dict], np.ndarray],
    *,
    limit: int | None = None,
    keep_going: bool = False,
    keep_worst: int = 0,
    rank_by: str = "epe",
    on_prediction: Callable[[str, np.ndarray], None] | None = None,
    progress: bool = True,
) -> tuple[MetricAccumulator, list[dict]]:
    """Score ``predictor`` on ``dataset`` (indexable, ``len``-able, items per the data contract).

    Args:
        limit: score only the first ``limit`` pairs.
        keep_going: record failing pairs instead of raising :class:`PairError`.
        keep_worst: keep prediction + GT of this many worst pairs (by ``rank_by``, ``"all"`` mask).
        on_prediction: called as ``on_prediction(name, disp (H, W) px)`` for each scored pair.
    Returns:
        the accumulator (rows carry ``time_s``, the predictor's seconds for that pair) and the
        worst pairs, worst first, each ``{"name", "score", "pred", "gt", "valid", "valid_noc"}``.
    """
    from tqdm import tqdm

    if rank_by not in METRICS:
        raise ValueError(f"rank_by must be one of {METRICS}, got {rank_by!r}")
    n = len(dataset) if limit is None else min(limit, len(dataset))
    acc = MetricAccumulator()
    heap: list = []  # min-heap of (score, index, record): the worst `keep_worst` so far
    bar = tqdm(range(n), desc="evaluate", unit="pair", disable=not progress, file=sys.stderr)
    for i in bar:
        name = _sample_name(dataset, i)
        try:
            try:
                item = dataset[i]
            except (OSError, ValueError) as exc:
                raise PairError(f"cannot load {name}: {exc}") from None
            name = str(item.get("name", name))
            bar.set_postfix_str(name[-30:], refresh=False)
            t0 = time.perf_counter()
            pred = predictor(item)
            dt = time.perf_counter() - t0
            gt, valid = _np2d(item["disp"]), _np2d(item["valid"]).astype(bool)
            if pred.shape != gt.shape:
                src = getattr(predictor, "last_path", None) or "the prediction"
                raise PairError(
                    f"{src}: prediction is {pred.shape[1]}x{pred.shape[0]} (WxH) but the ground truth of "
                    f"{name!r} is {gt.shape[1]}x{gt.shape[0]}"
                )
            gt_noc = _np2d(item["disp_noc"]) if item.get("disp_noc") is not None else None
            valid_noc = _np2d(item["valid_noc"]).astype(bool) if item.get("valid_noc") is not None else None
            extra = {"time_s": dt}
            if hasattr(predictor, "last_holes"):
                extra["pred_holes"] = predictor.last_holes
            if getattr(predictor, "last_num_disparities", None) is not None:
                extra["sgbm_num_disp"] = predictor.last_num_disparities
            if getattr(predictor, "last_passes", None) is not None:
                extra["passes"] = predictor.last_passes
            conf = getattr(predictor, "last_confidence", None)
            if conf is not None:
                from .sparsification import pair_fields

                extra.update(pair_fields(pred, gt, valid, conf))
            row = acc.add(name, pred, gt, valid, gt_noc=gt_noc, valid_noc=valid_noc, group=item.get("group"),
                          **extra)
        except (PairError, OSError, ValueError, RuntimeError) as exc:
            msg = str(exc) if isinstance(exc, PairError) else f"{name}: {type(exc).__name__}: {exc}"
            if not keep_going:
                raise PairError(msg) from exc
            acc.add_failure(name, msg)
            continue
        if on_prediction is not None:
            on_prediction(name, pred)
        score = row[f"{rank_by}_all"]
        if keep_worst > 0 and not math.isnan(score):
            rec = {"name": name, "score": score, "pred": pred, "gt": gt, "valid": valid, "valid_noc": valid_noc}
            entry = (score, i, rec)
            if len(heap) < keep_worst:
                heapq.heappush(heap, entry)
            elif score > heap[0][0]:
                heapq.heapreplace(heap, entry)
    bar.close()
    worst = [rec for _, _, rec in sorted(heap, key=lambda e: (-e[0], e[1]))]
    return acc, worst


def _fmt(v, pct: bool) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a" if v is None or math.isnan(v) else "inf"
    return f"{v:.2f}" if pct else f"{v:.3f}"


def markdown_table(summary: dict, title: str = "") -> str:
    """Markdown table of the summary: one row per (aggregation, mask)."""
    lines = []
    if title:
        lines += [f"**{title}**", ""]
    head = ["aggregation", "mask"] + [METRIC_LABELS[k] for k in METRICS]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "|".join(["---"] * len(head)) + "|")
    for agg, label in (("pooled", "pooled over pixels (benchmark)"), ("per_image_mean", "mean over images")):
        for split, m in summary[agg].items():
            cells = [_fmt(m.get(k), k != "epe") for k in METRICS]
            lines.append("| " + " | ".join([label, split] + cells) + " |")
    if not summary["pooled"]:
        lines.append("| (no pair scored) |" + " |" * (len(head) - 1))
    lines.append("")
    lines.append(f"{summary['n_ok']} of {summary['n_pairs']} pairs scored; {summary['n_failed']} failed.")
    for f in summary["failed"]:
        lines.append(f"- FAILED {f['name']}: {f['error']}")
    return "\n".join(lines)


GROUP_METRICS = ("epe", "bad2", "bad3", "d1")
"""Columns of the per-pair and per-group tables (the figures real-data reports quote)."""


def pair_table(rows: Iterable[dict]) -> str:
    """Markdown table, one line per scored pair: name, group, EPE, >2px, >3px, D1 (mask ``all``)."""
    head = ["pair", "dataset"] + [METRIC_LABELS[k] for k in GROUP_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for r in rows:
        if r["status"] == "ok":
            cells = [_fmt(r.get(f"{k}_all"), k != "epe") for k in GROUP_METRICS]
            lines.append("| " + " | ".join([r["name"], str(r.get("group", ""))] + cells) + " |")
    return "\n".join(lines)


def group_table(summary: dict) -> str:
    """Markdown table of ``summary["groups"]`` (pooled per group, mask ``all``); its rows come last."""
    head = ["dataset", "pairs", "valid px"] + [METRIC_LABELS[k] for k in GROUP_METRICS]
    lines = ["**pooled per dataset** (every valid pixel of the group counts once; mask all)", "",
             "| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for g, m in summary.get("groups", {}).items():
        cells = [_fmt(m.get(k), k != "epe") for k in GROUP_METRICS]
        lines.append("| " + " | ".join([g, str(m["pairs"]), str(m["pixels"])] + cells) + " |")
    return "\n".join(lines)


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return _json_safe(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_reports(out_dir: str | os.PathLike, acc: MetricAccumulator, info: dict) -> dict:
    """Write ``per_image.csv``, ``summary.json`` and ``summary.md`` into ``out_dir``; return the summary.

    ``info`` (method, dataset, settings, machine, …) is merged into the JSON summary, which also gets
    ``timing`` (per pair seconds, mean, median, total). The returned summary has the Markdown too:
    ``markdown`` (the overall table) and, for grouped data, ``markdown_pairs`` and ``markdown_groups``
    (:func:`pair_table`, :func:`group_table`; ``summary.md`` holds all three).
    """
    from ..io.atomic import StagedOutputs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**info, **acc.summary()}
    times = [r["time_s"] for r in acc.rows if r["status"] == "ok" and "time_s" in r]
    summary["timing"] = {
        "what": info.get("timed", "predictor call per pair"),
        "per_pair_s": {r["name"]: r["time_s"] for r in acc.rows if "time_s" in r},
        "mean_s": float(np.mean(times)) if times else None,
        "median_s": float(np.median(times)) if times else None,
        "total_s": float(np.sum(times)) if times else None,
    }
    splits = acc.splits or ["all"]
    cols = ["name", "status"]
    for split in splits:
        cols += [f"{k}_{split}" for k in METRICS] + [f"n_valid_{split}"]
    extra = sorted({k for r in acc.rows for k in r} - set(cols) - {"error"})
    cols += extra + ["error"]
    title = f"{info.get('method', '?')} on {info.get('dataset', '?')}"
    md = markdown_table(summary, title)
    parts = [md]
    extra_md = {}
    if summary.get("groups"):
        extra_md = {"markdown_pairs": pair_table(acc.rows), "markdown_groups": group_table(summary)}
        parts += list(extra_md.values())
    with StagedOutputs() as staged:  # the three reports appear together or not at all
        with open(staged.stage(out / "per_image.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
            w.writeheader()
            for r in acc.rows:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
        staged.stage(out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2,
                                                                 allow_nan=False) + "\n")
        staged.stage(out / "summary.md").write_text("\n\n".join(parts) + "\n")
    summary.update(extra_md)
    summary["markdown"] = md
    return summary


def save_prediction(out_dir: str | os.PathLike, name: str, disp: np.ndarray) -> None:
    """Write ``disp`` (H, W) px as ``<stem>_disp.png`` (KITTI 16-bit) and ``<stem>_disp.pfm``, together."""
    from ..io.atomic import StagedOutputs
    from ..io.pfm import write_pfm
    from ..io.png16 import disparity_to_uint16, encode_png16

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    stem = safe_stem(name)
    with StagedOutputs() as staged:
        staged.stage(d / f"{stem}_disp.png").write_bytes(encode_png16(disparity_to_uint16(disp)))
        write_pfm(staged.stage(d / f"{stem}_disp.pfm"), disp)


def save_error_maps(out_dir: str | os.PathLike, worst: Iterable[dict], rank_by: str) -> list[Path]:
    """Write KITTI-style error maps ``<rank>_<stem>_error.png`` for the kept worst pairs."""
    from .errormap import save_error_image

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for k, rec in enumerate(worst, 1):
        p = d / f"{k:03d}_{safe_stem(rec['name'])}_error.png"
        save_error_image(p, rec["pred"], rec["gt"], rec["valid"], rec["valid_noc"])
        written.append(p)
    return written
