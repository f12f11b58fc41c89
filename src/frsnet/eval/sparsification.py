"""Sparsification curves: how the error of the pixels kept falls as the least confident are removed.

For one image, over its valid ground-truth pixels with per-pixel error ``err`` (``(N,)``, e.g. the
bad-3 indicator ``|d - gt| > 3`` or the end-point error in px) and a confidence ``conf`` (``(N,)``,
larger = more trusted):

* sort the pixels by confidence, most confident first (ties keep a fixed, stable order);
* for each density ``p`` in :data:`DENSITIES` (fraction of pixels **kept**), the curve is the mean
  error of the ``ceil(p · N)`` most confident pixels;
* the **oracle** curve sorts by the true error instead (the best any confidence can do), the
  **random** curve is the mean error at every density (a confidence that carries no information);
* the **AUC** is the trapezoidal area under the curve over density in ``[0, 1]`` (``p = 0`` takes the
  value at the smallest density), in the error's units: % for a bad-N indicator given in %.

A binary validity mask (SGBM's uniqueness/left-right check) is a confidence with two levels: it has
one meaningful point, at its own density (:func:`error_at_density` compares two confidences there).
"""
from __future__ import annotations

import math

import numpy as np

DENSITIES = tuple(round(0.05 * k, 2) for k in range(20, 0, -1))
"""Fractions of the valid pixels kept, 1.0 → 0.05 in steps of 0.05."""


def _flat(x, what: str) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().float().cpu().numpy()
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if not np.isfinite(a).all():
        raise ValueError(f"{what} contains NaN or inf values")
    return a


def curve(err, conf, densities=DENSITIES) -> np.ndarray:
    """Mean ``err`` of the ``ceil(p · N)`` most confident pixels for each density ``p``: ``(len(densities),)``."""
    e, c = _flat(err, "err"), _flat(conf, "conf")
    if e.shape != c.shape:
        raise ValueError(f"err and conf differ in size: {e.size} vs {c.size}")
    if e.size == 0:
        raise ValueError("no pixels to sparsify")
    order = np.argsort(-c, kind="stable")
    csum = np.cumsum(e[order])
    out = []
    for p in densities:
        if not 0.0 < p <= 1.0:
            raise ValueError(f"densities must lie in (0, 1], got {p}")
        k = max(1, math.ceil(p * e.size - 1e-9))
        out.append(csum[k - 1] / k)
    return np.asarray(out)


def oracle_curve(err, densities=DENSITIES) -> np.ndarray:
    """The curve of a confidence that ranks pixels by their true error (the lower bound)."""
    e = _flat(err, "err")
    return curve(e, -e, densities)


def random_curve(err, densities=DENSITIES) -> np.ndarray:
    """The expected curve of a random order: the mean error at every density."""
    e = _flat(err, "err")
    return np.full(len(densities), e.mean())


def auc(values, densities=DENSITIES) -> float:
    """Trapezoidal area under ``values`` over density ``[0, 1]``; the value at the smallest density
    stands in for density 0."""
    v = np.asarray(values, dtype=np.float64)
    d = np.asarray(densities, dtype=np.float64)
    if v.shape != d.shape:
        raise ValueError(f"values and densities differ in length: {v.size} vs {d.size}")
    idx = np.argsort(d)
    d, v = np.concatenate([[0.0], d[idx]]), np.concatenate([[v[idx][0]], v[idx]])
    return float(np.sum((d[1:] - d[:-1]) * (v[1:] + v[:-1]) / 2.0))


def error_at_density(err, conf, density: float) -> float:
    """Mean ``err`` of the ``ceil(density · N)`` most confident pixels (one point of :func:`curve`)."""
    return float(curve(err, conf, (density,))[0])


def curve_at(values, density: float, densities=DENSITIES) -> float:
    """A curve given at ``densities`` (e.g. :func:`summarize`'s mean ``conf_curve``) read at ``density``,
    linearly interpolated between its points (clamped to its end values outside them): how two
    confidences compare at one density, such as that of SGBM's validity mask."""
    v = np.asarray(values, dtype=np.float64)
    d = np.asarray(densities, dtype=np.float64)
    if v.shape != d.shape:
        raise ValueError(f"values and densities differ in length: {v.size} vs {d.size}")
    idx = np.argsort(d)
    return float(np.interp(density, d[idx], v[idx]))


def sparsify(err, conf, densities=DENSITIES) -> dict:
    """Curves and AUCs of one image: ``{"densities", "curve", "oracle", "random", "auc", "auc_oracle",
    "auc_random"}`` (lists of floats and floats, in the units of ``err``)."""
    c, o, r = curve(err, conf, densities), oracle_curve(err, densities), random_curve(err, densities)
    return {"densities": list(densities), "curve": c.tolist(), "oracle": o.tolist(), "random": r.tolist(),
            "auc": auc(c, densities), "auc_oracle": auc(o, densities), "auc_random": auc(r, densities)}


# ------------------------------------------------------------------------------ per pair, per set
BAD_PX = 3.0
"""The error that is sparsified: the bad-3 indicator (|d − gt| > 3 px), in %."""

PAIR_FIELDS = ("conf_auc", "conf_auc_oracle", "conf_auc_random", "conf_bad3_at_50", "conf_density",
               "conf_bad3_kept")
"""Per-pair columns :func:`pair_fields` adds to an evaluation row."""


def pair_fields(pred, gt, valid, conf) -> dict:
    """One pair's sparsification figures over its valid pixels (``(H, W)`` arrays; ``conf`` in [0, 1]).

    ``conf_auc*``: AUC of the bad-3 curve (%) for the confidence, the oracle and random order;
    ``conf_bad3_at_50``: bad-3 (%) of the 50 % most confident pixels; ``conf_density``: fraction of
    the valid pixels with a confidence above 0 (for a binary validity mask, the mask's density);
    ``conf_bad3_kept``: bad-3 (%) of the most confident ``conf_density`` of the pixels (for a mask:
    the bad-3 of the pixels it keeps); ``conf_curve`` / ``conf_oracle_curve``: the curves at
    :data:`DENSITIES`, as space-separated numbers (one CSV cell).
    Empty dict when the pair has no valid pixel.
    """
    v = np.asarray(valid, bool)
    if not v.any():
        return {}
    bad = (np.abs(np.asarray(pred, np.float64) - np.asarray(gt, np.float64))[v] > BAD_PX) * 100.0
    c = np.asarray(conf, np.float64)[v]
    s = sparsify(bad, c)
    density = float((c > 0).mean())
    return {"conf_auc": s["auc"], "conf_auc_oracle": s["auc_oracle"], "conf_auc_random": s["auc_random"],
            "conf_bad3_at_50": error_at_density(bad, c, 0.5), "conf_density": density,
            "conf_bad3_kept": error_at_density(bad, c, max(density, 1e-6)),
            "conf_curve": " ".join(f"{v:.4g}" for v in s["curve"]),
            "conf_oracle_curve": " ".join(f"{v:.4g}" for v in s["oracle"])}


def summarize(rows) -> dict:
    """Per-pair means of :data:`PAIR_FIELDS` over the rows that have them: ``{"all": {...}, group: {...}}``
    (each with ``pairs``, ``auc_ratio`` = AUC / random AUC, ``cut_at_50`` = bad-3 / bad-3 at 50 %, and
    the mean curves ``conf_curve`` / ``conf_oracle_curve`` at ``densities``)."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("conf_auc") is None:
            continue
        groups.setdefault("all", []).append(r)
        if r.get("group") is not None:
            groups.setdefault(str(r["group"]), []).append(r)
    out = {}
    for g, rs in groups.items():
        m = {k: float(np.mean([r[k] for r in rs])) for k in PAIR_FIELDS}
        m["auc_ratio"] = m["conf_auc"] / m["conf_auc_random"] if m["conf_auc_random"] > 0 else float("nan")
        m["cut_at_50"] = m["conf_auc_random"] / m["conf_bad3_at_50"] if m["conf_bad3_at_50"] > 0 else float("inf")
        m["pairs"] = len(rs)
        for key in ("conf_curve", "conf_oracle_curve"):
            m[key] = np.mean([[float(v) for v in r[key].split()] for r in rs], axis=0).tolist()
        m["densities"] = list(DENSITIES)
        out[g] = m
    return out


def markdown(summary: dict) -> str:
    """The :func:`summarize` figures as a Markdown table."""
    lines = ["Confidence: sparsification of bad-3 (per-pair means; AUC in %, lower is better)", "",
             "| set | pairs | bad-3 % | AUC | oracle AUC | AUC / random | bad-3 % of the 50 % most confident "
             "| cut at 50 % | density | bad-3 % kept |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for g, m in summary.items():
        lines.append(f"| {g} | {m['pairs']} | {m['conf_auc_random']:.2f} | {m['conf_auc']:.2f} | "
                     f"{m['conf_auc_oracle']:.2f} | {m['auc_ratio']:.2f} | {m['conf_bad3_at_50']:.2f} | "
                     f"{m['cut_at_50']:.1f}x | {m['conf_density']:.2f} | {m['conf_bad3_kept']:.2f} |")
    return "\n".join(lines)
