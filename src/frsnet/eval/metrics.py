"""Disparity error metrics over the valid ground truth, and their aggregation over a data set.

All maps are disparities in pixels of the ground-truth resolution, shape ``(H, W)`` (a leading
``(1, H, W)`` or ``(1, 1, H, W)`` is squeezed); numpy arrays or torch tensors.

Per pixel, with ``e = |pred - gt|`` over the valid pixels only:

* ``epe``   mean end-point error ``e`` (px);
* ``bad1``, ``bad2``, ``bad3``: % of pixels with ``e > 1`` / ``> 2`` / ``> 3`` px
  (``bad1`` is the paper's ER; ``bad2`` is Middlebury's *bad 2.0*);
* ``d1``    KITTI 2015 D1: % of pixels with ``e > 3`` px **and** ``e > 5 %`` of ``|gt|``
  (the devkit's ``d_err > 3 && d_err / |d_gt| > 0.05``).

Two ways of averaging over a set, both reported by :class:`MetricAccumulator`:

* **pooled** (``"pooled"``): every valid pixel of the set counts once — the KITTI benchmark's way
  (sum of bad pixels over the set / sum of valid pixels over the set; EPE likewise);
* **per-image mean** (``"per_image_mean"``): each image's metric first, then the plain mean over
  images (images without a single valid pixel have no metric and are left out of that mean only).

Pairs added with a ``group`` label (e.g. the ``dataset`` column of an index manifest) are also
pooled per group (mask ``all``): ``summary()["groups"]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

METRICS = ("epe", "bad1", "bad2", "bad3", "d1")
"""Metric keys, in table order."""

METRIC_LABELS = {
    "epe": "EPE (px)",
    "bad1": ">1px %",
    "bad2": ">2px % (Middlebury bad-2.0)",
    "bad3": ">3px %",
    "d1": "D1 % (KITTI)",
}

D1_ABS_PX = 3.0
D1_REL = 0.05


def _as_2d(x, what: str) -> np.ndarray:
    if hasattr(x, "detach"):  # torch tensor
        x = x.detach().float().cpu().numpy()
    a = np.asarray(x)
    while a.ndim > 2 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 2:
        raise ValueError(f"{what} must be (H, W) (or (1, H, W)), got shape {tuple(np.shape(x))}")
    return a


def _check(pred, gt, valid):
    p = _as_2d(pred, "pred").astype(np.float64)
    g = _as_2d(gt, "gt").astype(np.float64)
    if p.shape != g.shape:
        raise ValueError(f"prediction shape {p.shape} differs from ground truth shape {g.shape}")
    if valid is None:
        v = np.isfinite(g) & (g > 0)
    else:
        v = _as_2d(valid, "valid").astype(bool)
        if v.shape != g.shape:
            raise ValueError(f"valid mask shape {v.shape} differs from ground truth shape {g.shape}")
        v = v & np.isfinite(g)
    return p, g, v


@dataclass
class ErrorCounts:
    """Sufficient statistics of one image (or a pooled set): sums from which every metric follows."""

    n: int = 0            # valid pixels
    abs_err: float = 0.0  # sum of |pred - gt| over valid pixels (px)
    bad1: int = 0
    bad2: int = 0
    bad3: int = 0
    d1: int = 0

    def __iadd__(self, other: "ErrorCounts") -> "ErrorCounts":
        self.n += other.n
        self.abs_err += other.abs_err
        self.bad1 += other.bad1
        self.bad2 += other.bad2
        self.bad3 += other.bad3
        self.d1 += other.d1
        return self

    def metrics(self) -> dict[str, float]:
        """``{epe (px), bad1, bad2, bad3, d1 (%)}``; all NaN when there is no valid pixel."""
        if self.n == 0:
            return {k: math.nan for k in METRICS}
        return {
            "epe": self.abs_err / self.n,
            "bad1": 100.0 * self.bad1 / self.n,
            "bad2": 100.0 * self.bad2 / self.n,
            "bad3": 100.0 * self.bad3 / self.n,
            "d1": 100.0 * self.d1 / self.n,
        }


def error_counts(pred, gt, valid=None) -> ErrorCounts:
    """Counts for one image.

    Args:
        pred: ``(H, W)`` predicted disparity (px). Non-finite predictions count as infinitely wrong.
        gt: ``(H, W)`` ground-truth disparity (px).
        valid: ``(H, W)`` bool, True where ``gt`` is defined; default: ``gt`` finite and ``> 0``.
            Non-finite ``gt`` is always excluded.
    """
    p, g, v = _check(pred, gt, valid)
    e = np.abs(p[v] - g[v])
    e[~np.isfinite(e)] = np.inf
    ag = np.abs(g[v])
    return ErrorCounts(
        n=int(e.size),
        abs_err=float(e.sum()) if e.size else 0.0,
        bad1=int((e > 1.0).sum()),
        bad2=int((e > 2.0).sum()),
        bad3=int((e > 3.0).sum()),
        d1=int(((e > D1_ABS_PX) & (e > D1_REL * ag)).sum()),
    )


def compute_metrics(pred, gt, valid=None) -> dict[str, float]:
    """Metrics of one image: ``{"epe": px, "bad1"/"bad2"/"bad3"/"d1": %}`` (see module doc)."""
    return error_counts(pred, gt, valid).metrics()


def error_map(pred, gt, valid=None) -> np.ndarray:
    """``(H, W)`` float32 ``|pred - gt|`` in px, NaN where there is no ground truth."""
    p, g, v = _check(pred, gt, valid)
    out = np.full(g.shape, np.nan, dtype=np.float32)
    out[v] = np.abs(p[v] - g[v])
    return out


@dataclass
class _Split:
    pooled: ErrorCounts = field(default_factory=ErrorCounts)
    per_image: list = field(default_factory=list)  # list of metric dicts (NaN when no valid pixel)


class MetricAccumulator:
    """Accumulates per-image metrics over a set, for the ``"all"`` and (when given) ``"noc"`` masks.

    ``add`` returns the image's row; ``add_failure`` records a pair that could not be scored, so that
    it shows up in the summary instead of silently vanishing from the average. Images added with a
    ``group`` are pooled per group too (:meth:`pooled_group`).
    """

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self.failures: list[dict] = []
        self._splits: dict[str, _Split] = {}
        self._groups: dict[str, list] = {}  # group -> [ErrorCounts of mask "all", pairs]

    def add(self, name: str, pred, gt, valid=None, *, gt_noc=None, valid_noc=None, group: str | None = None,
            **extra) -> dict:
        """Score one image.

        Args:
            name: image name (reported).
            pred, gt, valid: ``(H, W)`` maps in px (``valid`` bool), see :func:`error_counts`.
            gt_noc, valid_noc: the non-occluded ground truth / mask; ``gt_noc`` defaults to ``gt``.
                The ``noc`` split is computed only when ``valid_noc`` (or ``gt_noc``) is given.
            group: a label to pool this image under as well (mask ``all``); the row gets ``group``.
            extra: more columns for the row (e.g. ``time_s``).
        """
        splits = {"all": error_counts(pred, gt, valid)}
        if valid_noc is not None or gt_noc is not None:
            splits["noc"] = error_counts(pred, gt if gt_noc is None else gt_noc, valid_noc)
        row: dict = {"name": name, "status": "ok"}
        if group is not None:
            g = self._groups.setdefault(str(group), [ErrorCounts(), 0])
            g[0] += splits["all"]
            g[1] += 1
            row["group"] = str(group)
        for split, counts in splits.items():
            acc = self._splits.setdefault(split, _Split())
            acc.pooled += counts
            m = counts.metrics()
            acc.per_image.append(m)
            for k, val in m.items():
                row[f"{k}_{split}"] = val
            row[f"n_valid_{split}"] = counts.n
        row.update(extra)
        self.rows.append(row)
        return row

    def add_failure(self, name: str, reason: str, **extra) -> dict:
        row = {"name": name, "status": "failed", "error": reason, **extra}
        self.rows.append(row)
        self.failures.append({"name": name, "error": reason})
        return row

    @property
    def splits(self) -> list[str]:
        return list(self._splits)

    @property
    def groups(self) -> list[str]:
        """Group labels in the order they were first added."""
        return list(self._groups)

    def pooled_group(self, group: str) -> dict[str, float]:
        """Pooled metrics (mask ``all``) of one group, plus ``pixels`` (valid) and ``pairs`` (scored)."""
        counts, pairs = self._groups[group]
        return {**counts.metrics(), "pixels": counts.n, "pairs": pairs}

    def pooled(self, split: str = "all") -> dict[str, float]:
        """Benchmark-style (KITTI) metrics: every valid pixel of the set counts once."""
        return self._splits[split].pooled.metrics()

    def per_image_mean(self, split: str = "all") -> dict[str, float]:
        """Mean over images of each image's metric (images without valid pixels left out)."""
        per = self._splits[split].per_image
        out = {}
        for k in METRICS:
            vals = [m[k] for m in per if not math.isnan(m[k])]
            out[k] = float(np.mean(vals)) if vals else math.nan
        return out

    def summary(self) -> dict:
        """JSON-ready summary; says which aggregation is which."""
        n_ok = sum(1 for r in self.rows if r["status"] == "ok")
        out: dict = {
            "aggregation": {
                "pooled": "benchmark style (KITTI): sums over all valid pixels of the set, then ratio",
                "per_image_mean": "metric of each image first, then the mean over images",
            },
            "units": {"epe": "px", "bad1": "%", "bad2": "%", "bad3": "%", "d1": "%"},
            "definitions": {
                "epe": "mean |pred - gt| over valid GT pixels",
                "bad1": "% valid pixels with |pred - gt| > 1 px (the paper's ER)",
                "bad2": "% valid pixels with |pred - gt| > 2 px (Middlebury bad-2.0)",
                "bad3": "% valid pixels with |pred - gt| > 3 px",
                "d1": "% valid pixels with |pred - gt| > 3 px and > 5 % of |gt| (KITTI D1)",
            },
            "n_pairs": len(self.rows),
            "n_ok": n_ok,
            "n_failed": len(self.failures),
            "failed": list(self.failures),
            "pooled": {},
            "per_image_mean": {},
        }
        for split in self._splits:
            out["pooled"][split] = self.pooled(split)
            out["per_image_mean"][split] = self.per_image_mean(split)
            out.setdefault("n_valid_pixels", {})[split] = self._splits[split].pooled.n
        if self._groups:
            out["aggregation"]["groups"] = ("per group label (e.g. the index manifest's dataset column): "
                                            "pooled over the valid pixels of its pairs, mask all")
            out["groups"] = {g: self.pooled_group(g) for g in self._groups}
        return out
