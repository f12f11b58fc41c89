"""Align the right view's rows to the left's without a calibration (``frsnet predict --rectify auto``).

A pair from two cameras that were meant to be parallel but are not quite (a home-made rig, a bumped
mount, two phones) has rows that drift apart: the right view a little lower or turned a little.
Without the rig's calibration (:mod:`frsnet.rectify`) the pair cannot be rectified properly, but those
errors can be undone on the right view alone from feature matches, and the left view — the one the
disparity belongs to — stays exactly as given.

Model: the right view is corrected by a similarity about the image centre ``(cx, cy) = ((W−1)/2,
(H−1)/2)`` with a rotation ``b`` (radians, small), a vertical shift ``a`` (px) and, if asked for, a
scale ``1 + c`` (a zoom difference; ``c = 0`` by default):

    x' = cx + (1 + c)(x − cx) − b (y − cy)
    y' = cy + b (x − cx) + (1 + c)(y − cy) + a

so that a match ``(x_l, y_l) ↔ (x_r, y_r)`` lands on its row: ``y_l − y_r = a + b (x_r − cx) + c (y_r − cy)``,
linear in ``(a, b, c)``. The matches are :func:`frsnet.pair_check.match_points`' ORB matches, each
right position refined by Lucas–Kanade tracking (:func:`refine_matches`: ORB's corners sit on its
pyramid's grid); the fit is RANSAC over minimal samples (inliers within ``tol`` px) and a
least-squares fit on the inliers. It is applied only to a pair the pair check calls not rectified
(its rule: median row offset or its tilt beyond 1.5 px, or under half the matches on one row), so a
rectified pair is never resampled. There is no horizontal shift: the disparity keeps its zero. What it cannot undo: lens distortion, the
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
    ``inliers``: ORB matches / refined matches on their row after the correction; ``refined``: the matches
    Lucas–Kanade kept; ``before`` / ``after``: median ``|y_l − y_r|`` of the inliers (px) without and with
    it; ``applied``: whether it changes the view (the pair check calls the pair not rectified, at least
    :data:`MIN_INLIERS` inliers, and the pair check's rule passes on the corrected matches); ``needed``:
    the pair check calls the pair not rectified."""

    shift: float
    angle: float
    scale: float
    matches: int
    inliers: int
    before: float
    after: float
    applied: bool
    refined: int = 0
    needed: bool = False

    def matrix(self, width: int, height: int) -> np.ndarray:
        """The ``(2, 3)`` affine map raw right → aligned right (``cv2.warpAffine``'s forward matrix)."""
        return similarity(self.shift, np.deg2rad(self.angle), self.scale - 1.0, width, height)

    def message(self) -> str:
        if not self.applied:
            from .pair_check import MIN_MATCHES

            if self.matches < MIN_MATCHES or (self.needed and self.inliers < MIN_INLIERS):
                return f"too few feature matches to align the rows ({self.matches}); the right view left as given"
            if not self.needed:
                return f"rows already aligned, the right view left as given ({self.matches} matches)"
            return (f"a shift and a turn of the right view do not put its rows on the left's (only {self.inliers} of "
                    f"{self.refined} matches fit: lens distortion or a keystone): the right view left as given; rectify "
                    "the pair with its calibration (--rectify FILE, frsnet calibrate)")
        return (f"aligned the right view's rows: shifted {self.shift:+.2f} px, turned {self.angle:+.3f} deg, "
                f"scaled {self.scale:.4f} (median row offset {self.before:.2f} -> {self.after:.2f} px, "
                f"{self.inliers} of {self.matches} matches)")


def similarity(a: float, b: float, c: float, width: int, height: int) -> np.ndarray:
    """The module doc's correction as a ``(2, 3)`` affine matrix (``x' = M [x, y, 1]``): shift ``a`` px,
    rotation ``b`` rad, scale ``1 + c``, about the centre of a ``width x height`` image."""
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    s = 1.0 + c
    return np.array([[s, -b, cx - s * cx + b * cy], [b, s, cy - b * cx - s * cy + a]], np.float64)


def _design(pr: np.ndarray, cx: float, cy: float, scale: bool = True) -> np.ndarray:
    cols = [np.ones(len(pr)), pr[:, 0] - cx] + ([pr[:, 1] - cy] if scale else [])
    return np.stack(cols, 1)


def fit_rows(pl: np.ndarray, pr: np.ndarray, width: int, height: int, tol: float = 1.0, iters: int = 300,
             seed: int = 0, scale: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b, c)`` and the inlier mask for matches ``pl, pr (N, 2)`` ``(x, y)`` px of views ``width x height``.

    RANSAC: ``iters`` random three-match samples (a generator seeded with ``seed``: the same pair
    gives the same fit), the one with most matches within ``tol`` px of their row wins, then least
    squares on those. Fewer than three matches: zeros and no inliers."""
    n, k = len(pl), 3 if scale else 2
    if n < k:
        return np.zeros(3), np.zeros(n, bool)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    a = _design(pr.astype(np.float64), cx, cy, scale)
    y = pl[:, 1].astype(np.float64) - pr[:, 1]
    rng = np.random.default_rng(seed)
    best, best_count = np.zeros(k), -1
    for _ in range(iters):
        pick = rng.choice(n, k, replace=False)
        try:
            p = np.linalg.solve(a[pick], y[pick])
        except np.linalg.LinAlgError:
            continue
        count = int((np.abs(a @ p - y) <= tol).sum())
        if count > best_count:
            best, best_count = p, count
    inl = np.abs(a @ best - y) <= tol
    if inl.sum() >= k:
        best = np.linalg.lstsq(a[inl], y[inl], rcond=None)[0]
        inl = np.abs(a @ best - y) <= tol
    return (best if scale else np.append(best, 0.0)), inl


def refine_matches(left: np.ndarray, right: np.ndarray, pl: np.ndarray, pr: np.ndarray,
                   work_side: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ORB's corners sit on its pyramid's grid (up to 1.2^7 px apart): each right match is tracked again
    from its left corner by pyramidal Lucas–Kanade (``cv2.calcOpticalFlowPyrLK`` from the ORB position,
    21×21 window) to a fraction of a pixel, and kept only where tracking it back lands within 0.2 px of
    the left corner. ``pl, pr (N, 2)`` at :func:`~frsnet.pair_check.match_points`' working scale."""
    import cv2

    from .pair_check import WORK_SIDE, _grey

    if len(pl) == 0:
        return pl, pr
    gl, _ = _grey(left, work_side or WORK_SIDE)
    gr, _ = _grey(right, work_side or WORK_SIDE)
    p0 = pl.reshape(-1, 1, 2).astype(np.float32)
    kw = dict(winSize=(21, 21), maxLevel=2, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01))
    p1, ok1, _ = cv2.calcOpticalFlowPyrLK(gl, gr, p0, pr.reshape(-1, 1, 2).astype(np.float32).copy(),
                                          flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **kw)
    back, ok2, _ = cv2.calcOpticalFlowPyrLK(gr, gl, p1, p0.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **kw)
    good = (ok1.ravel() == 1) & (ok2.ravel() == 1) & (np.abs(back - p0).reshape(-1, 2).max(1) < 0.2)
    good &= np.abs(p1.reshape(-1, 2) - pr).max(1) < 3.0  # LK stays near the ORB match, or the match goes
    return pl[good], p1.reshape(-1, 2)[good]


def align_rows(left: np.ndarray, right: np.ndarray, scale: bool = False) -> tuple[np.ndarray, RowAlignment]:
    """``left, right`` ``(H, W[, C])`` (uint8, uint16 or float) → ``(right_aligned, RowAlignment)``.

    Applied only where the pair check (:func:`frsnet.pair_check.layout`) calls the pair not rectified
    and at least :data:`MIN_INLIERS` matches support the fit: then the right view warped by the
    fitted similarity (bilinear, borders replicated); otherwise ``right`` itself. ``scale``: fit the
    zoom ``c`` too (off by default: on wide, low images it is poorly determined by the rows alone and
    its error moves the far columns sideways, i.e. changes their disparity; rigs rarely need it)."""
    from .pair_check import layout, match_points

    h, w = np.shape(left)[:2]
    if np.shape(right)[:2] != (h, w):
        raise ValueError(f"left and right images differ in size: {np.shape(left)[:2]} vs {np.shape(right)[:2]}")
    pl0, pr0, s = match_points(left, right)
    verdict = layout(pl0, pr0, s)
    pl, pr = refine_matches(left, right, pl0, pr0)
    ws, hs = round(w * s), round(h * s)  # the working scale's grid
    (a, b, c), inl = fit_rows(pl, pr, ws, hs, tol=1.0, scale=scale)
    n_in = int(inl.sum())
    dy = pl[inl, 1].astype(np.float64) - pr[inl, 1]
    res = dy - _design(pr[inl].astype(np.float64), (ws - 1) / 2, (hs - 1) / 2) @ np.array([a, b, c])
    m = similarity(a, b, c, ws, hs)  # at the working scale
    corrected = pr.astype(np.float64) @ m[:, :2].T + m[:, 2]
    explained = n_in >= MIN_INLIERS and not layout(pl, corrected.astype(np.float32), s).unrectified
    fit = RowAlignment(shift=float(a / s), angle=float(np.rad2deg(b)), scale=float(1.0 + c), matches=len(pl0),
                       inliers=n_in, before=float(np.median(np.abs(dy)) / s) if n_in else 0.0,
                       after=float(np.median(np.abs(res)) / s) if n_in else 0.0,
                       applied=bool(verdict.unrectified and explained),
                       refined=len(pl), needed=bool(verdict.unrectified))
    return (warp_right(right, fit) if fit.applied else right), fit


def warp_right(right: np.ndarray, fit: RowAlignment) -> np.ndarray:
    """``right`` ``(H, W[, C])`` warped by ``fit``'s correction (bilinear, borders replicated), same dtype
    (uint8, uint16, float32; others as float32)."""
    import cv2

    from .rectify import remappable

    h, w = np.shape(right)[:2]
    return cv2.warpAffine(remappable(right), fit.matrix(w, h), (w, h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


class RowAligner:
    """``aligner(left, right)`` → ``(left, right aligned)`` (:func:`align_rows`); ``last``: the latest
    :class:`RowAlignment`. The left view is returned as given: the disparity stays on its grid.

    ``reuse``: fit once, on the first pair, and warp every later pair of the same size by the same
    correction (the frames of one rig's video: no per-frame jitter of the fit, no per-frame matching)."""

    moves_left = False  # frsnet predict: no rectified left view to write

    def __init__(self, scale: bool = False, reuse: bool = False) -> None:
        self.scale, self.reuse = bool(scale), bool(reuse)
        self.last: RowAlignment | None = None
        self._size: tuple[int, int] | None = None

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        size = tuple(np.shape(right)[:2])
        if not (self.reuse and self.last is not None and self._size == size):
            right, self.last = align_rows(left, right, self.scale)
            self._size = size
            return left, right
        return left, (warp_right(right, self.last) if self.last.applied else right)
