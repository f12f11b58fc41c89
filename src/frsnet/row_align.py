"""Align the right view's rows to the left's without a calibration (``frsnet predict --rectify auto``).

A pair from two cameras that were meant to be parallel but are not quite (a home-made rig, a bumped
mount, two phones) has rows that drift apart: the right view a little lower, turned a little, or
zoomed a little. Without the rig's calibration (:mod:`frsnet.rectify`) the pair cannot be rectified
properly, but those three errors can be undone on the right view alone from feature matches, and the
left view — the one the disparity belongs to — stays exactly as given.

Model: the right view is corrected by a similarity about the image centre ``(cx, cy) = ((W−1)/2,
(H−1)/2)`` with a rotation ``b`` (radians, small), a scale ``1 + c`` and a vertical shift ``a`` (px):

    x' = cx + (1 + c)(x − cx) − b (y − cy)
    y' = cy + b (x − cx) + (1 + c)(y − cy) + a

so that a match ``(x_l, y_l) ↔ (x_r, y_r)`` lands on its row: ``y_l − y_r = a + b (x_r − cx) + c (y_r − cy)``,
linear in ``(a, b, c)``. The matches are :func:`frsnet.pair_check.match_points`' ORB matches; the fit is
RANSAC over three-match samples (inliers within ``tol`` px) and a least-squares fit on the inliers.
There is no horizontal shift: the disparity keeps its zero. What it cannot undo: lens distortion, the
keystone of a camera pitched or yawed by more than a few degrees, a baseline that is not horizontal —
those need the calibration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_INLIERS = 30
"""Fewer inlier matches than this and the fit is not trusted: the views are left as they are."""


@dataclass(frozen=True)
class RowAlignment:
    """A fitted correction of the right view (the module doc's ``a``, ``b``, ``c``) and its support.

    ``shift``: px at the input resolution; ``angle``: degrees; ``scale``: ``1 + c``; ``matches`` /
    ``inliers``: ORB matches used / on their row after the correction; ``before`` / ``after``: median
    ``|y_l − y_r|`` of the inliers (px) without and with it; ``applied``: whether it changes the view
    (enough inliers and some pixel moves by at least ``min_move`` px)."""

    shift: float
    angle: float
    scale: float
    matches: int
    inliers: int
    before: float
    after: float
    applied: bool

    def matrix(self, width: int, height: int) -> np.ndarray:
        """The ``(2, 3)`` affine map raw right → aligned right (``cv2.warpAffine``'s forward matrix)."""
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        b, s = np.deg2rad(self.angle), self.scale
        return np.array([[s, -b, cx - s * cx + b * cy], [b, s, cy - b * cx - s * cy + self.shift]], np.float64)

    def message(self) -> str:
        if not self.applied:
            return (f"rows already aligned (median offset {self.before:.2f} px over {self.inliers} matches)"
                    if self.inliers >= MIN_INLIERS else f"too few feature matches to align the rows ({self.inliers})")
        return (f"aligned the right view's rows: shifted {self.shift:+.2f} px, turned {self.angle:+.3f} deg, "
                f"scaled {self.scale:.4f} (median row offset {self.before:.2f} -> {self.after:.2f} px, "
                f"{self.inliers} of {self.matches} matches)")


def _design(pr: np.ndarray, cx: float, cy: float) -> np.ndarray:
    return np.stack([np.ones(len(pr)), pr[:, 0] - cx, pr[:, 1] - cy], 1)


def fit_rows(pl: np.ndarray, pr: np.ndarray, width: int, height: int, tol: float = 1.0, iters: int = 300,
             seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b, c)`` and the inlier mask for matches ``pl, pr (N, 2)`` ``(x, y)`` px of views ``width x height``.

    RANSAC: ``iters`` random three-match samples (a generator seeded with ``seed``: the same pair
    gives the same fit), the one with most matches within ``tol`` px of their row wins, then least
    squares on those. Fewer than three matches: zeros and no inliers."""
    n = len(pl)
    if n < 3:
        return np.zeros(3), np.zeros(n, bool)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    a = _design(pr.astype(np.float64), cx, cy)
    y = pl[:, 1].astype(np.float64) - pr[:, 1]
    rng = np.random.default_rng(seed)
    best, best_count = np.zeros(3), -1
    for _ in range(iters):
        pick = rng.choice(n, 3, replace=False)
        try:
            p = np.linalg.solve(a[pick], y[pick])
        except np.linalg.LinAlgError:
            continue
        count = int((np.abs(a @ p - y) <= tol).sum())
        if count > best_count:
            best, best_count = p, count
    inl = np.abs(a @ best - y) <= tol
    if inl.sum() >= 3:
        best = np.linalg.lstsq(a[inl], y[inl], rcond=None)[0]
        inl = np.abs(a @ best - y) <= tol
    return best, inl


def align_rows(left: np.ndarray, right: np.ndarray, min_move: float = 0.25) -> tuple[np.ndarray, RowAlignment]:
    """``left, right`` ``(H, W[, C])`` (uint8, uint16 or float) → ``(right_aligned, RowAlignment)``.

    The right view warped by the fitted similarity (bilinear, borders replicated), or ``right`` itself
    when the fit is not applied (fewer than :data:`MIN_INLIERS` inliers, or no pixel would move by
    ``min_move`` px)."""
    import cv2

    from .pair_check import match_points

    h, w = np.shape(left)[:2]
    if np.shape(right)[:2] != (h, w):
        raise ValueError(f"left and right images differ in size: {np.shape(left)[:2]} vs {np.shape(right)[:2]}")
    pl, pr, s = match_points(left, right)
    # at the working scale s: the centre there is ((w s - 1) / 2, ...) up to the resize's half-pixel
    sw, sh = w * s, h * s
    (a, b, c), inl = fit_rows(pl, pr, round(sw), round(sh), tol=1.0)
    n_in = int(inl.sum())
    off = np.abs(pl[inl, 1].astype(np.float64) - pr[inl, 1]) if n_in else np.zeros(1)
    res = np.abs(pl[inl, 1] - pr[inl, 1] - _design(pr[inl].astype(np.float64), (round(sw) - 1) / 2,
                                                   (round(sh) - 1) / 2) @ np.array([a, b, c])) if n_in else off
    fit = RowAlignment(shift=float(a / s), angle=float(np.rad2deg(b)), scale=float(1.0 + c), matches=len(pl),
                       inliers=n_in, before=float(np.median(off) / s), after=float(np.median(res) / s), applied=False)
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], np.float64)
    m = fit.matrix(w, h)
    move = float(np.abs(corners @ m.T - corners[:, :2]).max())
    if n_in < MIN_INLIERS or move < min_move:
        return right, fit
    fit = RowAlignment(**{**fit.__dict__, "applied": True})
    src = np.asarray(right)
    src = src if src.dtype in (np.uint8, np.uint16, np.float32) else src.astype(np.float32)
    out = cv2.warpAffine(np.ascontiguousarray(src), m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out, fit


class RowAligner:
    """``aligner(left, right)`` → ``(left, right aligned)`` (:func:`align_rows`); ``last``: the latest
    :class:`RowAlignment`. The left view is returned as given: the disparity stays on its grid."""

    moves_left = False  # frsnet predict: no rectified left view to write

    def __init__(self, min_move: float = 0.25) -> None:
        self.min_move = float(min_move)
        self.last: RowAlignment | None = None

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        right, self.last = align_rows(left, right, self.min_move)
        return left, right
