"""Is the pair laid out as a stereo network expects? Swapped views and unrectified pairs, from feature matches.

Every stereo network (and SGBM) assumes a *rectified* pair given *left view first*: a scene point
seen at ``(x, y)`` in the left image is at ``(x − d, y)`` in the right one, with ``d ≥ 0``. The two
commonest mistakes with one's own images break that silently — the map comes out as noise, with no
error:

* **swapped views**: the right image passed as the left; the matches move the other way, ``d < 0``;
* **not rectified**: raw camera images (or views cropped differently); a point changes row, ``dy ≠ 0``;
* **the same image twice** (checked first, exactly): every disparity is 0.

:func:`check_pair` finds ORB corners in both images (grey, the longer side brought to at most
``work_side`` px), keeps the matches that pass Lowe's ratio test, are each other's best match and fit
one epipolar geometry (RANSAC: a repeated pattern's wrong matches go), and reads the layout from their
displacements, in px of the input images:

    dy  = y_right − y_left          (0 on a rectified pair)
    dx  = x_left − x_right          (the disparity: ≥ 0 when the views are in order)
    rows      = matches with |dy − median(dy)| ≤ row_tol          (the consistent ones)
    tilt      = the larger of  |median dy (right third) − median dy (left third)|  and the same for
                the bottom and top thirds (by the left points' x and y)   (a rotation, a zoom: dy varies)
    unrectified:  |median(dy)| > max_dy   or   tilt > max_dy   or   rows / matches < min_rows
    swapped:      among the rows, the share with dx < −1 px > swap_share   and   median(dx) < −1 px

With fewer than ``min_matches`` matches (a textureless or tiny pair) nothing is claimed. The check
costs a few tenths of a second on one CPU core (ORB at ≤ 1024 px) and never changes the prediction:
``frsnet predict`` prints its verdict for the first pair as a warning (``--pair-check all`` for every
pair, ``none`` for none), :func:`frsnet.predict` raises a :class:`PairLayoutWarning` on the first call
of a process (``check_layout``). The thresholds were set once for every pair and checked on the 30 real
devval pairs as given (no warning), swapped, shifted and rotated (docs/cameras.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WORK_SIDE = 1024
"""The longer side (px) the images are brought down to for the feature matching."""
MIN_SIDE = 64
"""A working image with a shorter side than this (px) has no room for ORB corners: nothing is claimed."""
MIN_MATCHES = 30
"""Fewer matches than this and the check says nothing (``inconclusive``)."""
ROW_TOL_PX = 1.5
"""|dy − median dy| (px at the working scale) within which a match counts as on its row."""
MAX_DY_PX = 1.5
"""|median dy| (px of the input) above which the rows are offset: not rectified."""
MIN_ROWS = 0.5
"""The share of matches on their rows below which the pair is not rectified (rotated, raw views)."""
SWAP_SHARE = 0.6
"""The share of the row-consistent matches with a negative disparity above which the views look swapped."""
EPIPOLAR_TOL_PX = 3.0
"""Distance (px at the working scale) from its epipolar line beyond which a match is dropped as wrong."""


class PairLayoutWarning(UserWarning):
    """The pair looks swapped or not rectified (:func:`check_pair`): the disparity is likely wrong."""


@dataclass(frozen=True)
class PairCheck:
    """What :func:`check_pair` found; displacements in px of the input images.

    ``matches``: ratio-tested mutual ORB matches; ``rows``: those within ``ROW_TOL_PX`` of the median
    row offset; ``dy_median``: median ``y_right − y_left``; ``dy_tilt``: how much that median differs
    between opposite thirds of the image (left/right or top/bottom, the larger); ``dx_median``: median
    ``x_left − x_right`` over the rows; ``negative_share``: share of the rows with ``dx < −1 px``.
    """

    matches: int
    rows: int
    dy_median: float
    dy_tilt: float
    dx_median: float
    negative_share: float
    swapped: bool
    unrectified: bool
    identical: bool = False

    @property
    def inconclusive(self) -> bool:
        """Too few matches to say anything (textureless or tiny images)."""
        return self.matches < MIN_MATCHES

    @property
    def ok(self) -> bool:
        """Nothing wrong was found (also when inconclusive)."""
        return not (self.swapped or self.unrectified or self.identical)

    def message(self) -> str | None:
        """One line for a warning, or ``None`` when the layout looks right (or nothing can be said)."""
        if self.identical:
            return "the two views are the same image: every disparity is 0; pass the right view second"
        if self.unrectified:
            return (f"the pair does not look rectified: the right view's rows are offset by {self.dy_median:+.1f} px "
                    f"(median of {self.matches} feature matches), {self.dy_tilt:.1f} px more on one side of the "
                    f"image than the other, and {self.rows} of the matches agree on the offset; stereo matching "
                    "needs rectified views (frsnet predict --rectify CALIBRATION, or --rectify auto without one)")
        if self.swapped:
            return (f"the views look swapped: {100 * self.negative_share:.0f} % of {self.rows} feature matches "
                    f"move the wrong way (median disparity {self.dx_median:+.1f} px); pass the left view first")
        return None


def _grey(image: np.ndarray, work_side: int) -> tuple[np.ndarray, float]:
    """``(H, W)`` / ``(H, W, C)`` uint8 or float in [0, 1] → uint8 grey ``(h, w)`` with the longer side at
    most ``work_side`` (area-averaged before any conversion, so a 16K image costs no full-size copy),
    and the factor ``s = h / H`` (≤ 1)."""
    import cv2

    a = np.asarray(image)
    if a.ndim == 3:
        a = a[..., :3] if a.shape[2] >= 3 else a[..., 0]
    if a.dtype not in (np.uint8, np.float32):
        a = a.astype(np.float32)
    h, w = a.shape[:2]
    s = min(1.0, work_side / max(h, w))
    if s < 1.0:
        a = cv2.resize(np.ascontiguousarray(a), (max(1, round(w * s)), max(1, round(h * s))),
                       interpolation=cv2.INTER_AREA)
        s = a.shape[0] / h
    g = a.astype(np.float32).mean(axis=2) if a.ndim == 3 else a.astype(np.float32)
    if a.dtype != np.uint8:
        g = np.nan_to_num(g) * 255.0
    return np.ascontiguousarray(np.clip(g + 0.5, 0, 255).astype(np.uint8)), s


def match_points(left: np.ndarray, right: np.ndarray, work_side: int = WORK_SIDE, features: int = 3000,
                 ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray, float]:
    """ORB matches of the two images: ``(pl (N, 2), pr (N, 2), s)`` — ``(x, y)`` px at the working scale
    (the input times ``s``), each pair mutual best matches that pass the ratio test."""
    import cv2

    gl, s = _grey(left, work_side)
    gr, _ = _grey(right, work_side)
    empty = np.zeros((0, 2), np.float32)
    if min(gl.shape) < MIN_SIDE:  # ORB needs a 31-px border around each corner
        return empty, empty, s
    orb = cv2.ORB_create(nfeatures=features, fastThreshold=5)
    try:
        kl, dl = orb.detectAndCompute(gl, None)
        kr, dr = orb.detectAndCompute(gr, None)
    except cv2.error:  # a check must never stop the prediction it comes with
        return empty, empty, s
    if dl is None or dr is None or len(kl) < 2 or len(kr) < 2:
        return empty, empty, s
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    fwd = bf.knnMatch(dl, dr, k=2)
    back = {m.queryIdx: m.trainIdx for m in bf.match(dr, dl)}  # right → its best left
    keep = [m[0] for m in fwd if len(m) == 2 and m[0].distance < ratio * m[1].distance
            and back.get(m[0].trainIdx) == m[0].queryIdx]
    if not keep:
        return empty, empty, s
    pl = np.array([kl[m.queryIdx].pt for m in keep], np.float32)
    pr = np.array([kr[m.trainIdx].pt for m in keep], np.float32)
    return (*epipolar_inliers(pl, pr), s)


def epipolar_inliers(pl: np.ndarray, pr: np.ndarray, tol: float = EPIPOLAR_TOL_PX) -> tuple[np.ndarray, np.ndarray]:
    """The matches consistent with one epipolar geometry (``cv2.findFundamentalMat``, RANSAC, ``tol`` px
    from their epipolar lines): a repeated pattern (a chessboard, a tiled wall) matches corners to the
    wrong copy a row or more away, and those would read as a row offset. Every geometry a stereo pair
    can have, swapped or not rectified included, has such a fundamental matrix, so the check's verdicts
    stand on the rest. With fewer than :data:`MIN_MATCHES` matches, or no matrix found, all are kept."""
    import cv2

    if len(pl) < MIN_MATCHES:
        return pl, pr
    try:
        f, mask = cv2.findFundamentalMat(pl, pr, cv2.FM_RANSAC, tol, 0.999)
    except cv2.error:
        return pl, pr
    if f is None or mask is None or int(mask.sum()) < MIN_MATCHES:
        return pl, pr
    keep = mask.ravel().astype(bool)
    return pl[keep], pr[keep]


def layout(pl: np.ndarray, pr: np.ndarray, s: float = 1.0) -> PairCheck:
    """The verdict from matched points ``pl, pr (N, 2)`` ``(x, y)`` at the working scale ``s`` (module doc)."""
    n = len(pl)
    if n == 0:
        return PairCheck(0, 0, 0.0, 0.0, 0.0, 0.0, False, False)
    dy = pr[:, 1].astype(np.float64) - pl[:, 1]
    dx = pl[:, 0].astype(np.float64) - pr[:, 0]
    dy_med = float(np.median(dy))
    on_row = np.abs(dy - dy_med) <= ROW_TOL_PX
    rows = int(on_row.sum())
    dx_rows = dx[on_row] / s
    dx_med = float(np.median(dx_rows)) if rows else 0.0
    neg = float((dx_rows < -1.0).mean()) if rows else 0.0
    tilt = max(_third_difference(pl[:, 0], dy), _third_difference(pl[:, 1], dy)) / s
    conclusive = n >= MIN_MATCHES
    unrect = conclusive and (abs(dy_med / s) > MAX_DY_PX or tilt > MAX_DY_PX or rows / n < MIN_ROWS)
    swapped = conclusive and not unrect and neg > SWAP_SHARE and dx_med < -1.0
    return PairCheck(n, rows, dy_med / s, tilt, dx_med, neg, swapped, unrect)


def _third_difference(coord: np.ndarray, dy: np.ndarray) -> float:
    """``|median dy`` of the matches in the upper third of ``coord`` ``− median dy`` in the lower third|
    (0 with fewer than 10 matches in either)."""
    lo, hi = np.quantile(coord, [1 / 3, 2 / 3])
    a, b = dy[coord <= lo], dy[coord >= hi]
    if len(a) < 10 or len(b) < 10:
        return 0.0
    return float(abs(np.median(b) - np.median(a)))


def check_pair(left: np.ndarray, right: np.ndarray, work_side: int = WORK_SIDE) -> PairCheck:
    """``left, right`` ``(H, W[, C])`` uint8 or float in [0, 1], the same size → :class:`PairCheck`
    (module doc). Needs OpenCV (a core dependency)."""
    if np.shape(left)[:2] != np.shape(right)[:2]:
        raise ValueError(f"left and right images differ in size: {np.shape(left)[:2]} vs {np.shape(right)[:2]}")
    if min(np.shape(left)[:2]) >= MIN_SIDE and np.array_equal(left, right):  # the same file twice
        return PairCheck(0, 0, 0.0, 0.0, 0.0, 0.0, False, False, identical=True)
    pl, pr, s = match_points(left, right, work_side)
    return layout(pl, pr, s)
