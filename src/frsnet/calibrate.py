"""Calibrate a stereo rig from chessboard pairs (``frsnet calibrate``), for :mod:`frsnet.rectify`.

A new rig's calibration in one command: both cameras see a printed chessboard in a dozen or more poses
(tilted, near and far, reaching the image corners); each pair's inner corners are found
(``cv2.findChessboardCornersSB``, sub-pixel), each camera is calibrated on its own
(``cv2.calibrateCamera``: camera matrix, Brown–Conrady k1 k2 p1 p2, and k3 on request), then the pose of the right
camera in the left's (``cv2.stereoCalibrate`` with the intrinsics fixed: ``R``, ``T`` in the unit of
the square size), and the rectification (``cv2.stereoRectify``, ``CALIB_ZERO_DISPARITY``,
``alpha = 0``). The result is an OpenCV FileStorage file with ``M1 D1 M2 D2 R T``, ``R1 R2 P1 P2 Q``,
``imageSize`` and the unit — what ``frsnet predict --rectify`` reads (no ``--calib-unit`` needed: the
file says it).

Quality: the RMS reprojection error of the stereo fit (px; below ~0.5 px is a good calibration, above
1 px usually means blurred views, a board that is not flat, or too few poses) and, per pair, its own
RMS, so a bad pair can be left out.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

UNITS = ("m", "cm", "mm")
GOOD_RMS_PX = 1.0
"""Above this stereo RMS reprojection error (px) the calibration is reported as doubtful."""


class CalibrationError(ValueError):
    """Too few usable pairs, mismatched sizes, a bad board description (message says which)."""


@dataclass
class StereoCalibration:
    """A calibrated rig: intrinsics ``k1, d1, k2, d2`` (px; distortion 1-D), the right camera's pose in the
    left's ``r (3, 3)``, ``t (3,)`` (``unit``), the rectification ``r1 r2 (3, 3)``, ``p1 p2 (3, 4)``,
    ``q (4, 4)``, ``size (width, height)``, the stereo ``rms`` (px), per used pair ``pair_rms`` (px) and
    ``used`` (the indices of the pairs whose corners were found in both views)."""

    k1: np.ndarray
    d1: np.ndarray
    k2: np.ndarray
    d2: np.ndarray
    r: np.ndarray
    t: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    q: np.ndarray
    size: tuple[int, int]
    rms: float
    unit: str
    used: list[int] = field(default_factory=list)
    pair_rms: list[float] = field(default_factory=list)

    @property
    def baseline(self) -> float:
        """``|T|`` in :attr:`unit`."""
        return float(np.linalg.norm(self.t))

    def write(self, path) -> None:
        """Write the OpenCV FileStorage file (YAML for ``.yml``/``.yaml``, XML for ``.xml``) that
        :func:`frsnet.rectify.read_rig` reads."""
        import cv2

        path = Path(path)
        if path.suffix.lower() not in (".yml", ".yaml", ".xml"):
            raise CalibrationError(f"{path}: the calibration file must end in .yml, .yaml or .xml")
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        try:
            fs.write("imageSize", np.array(self.size, np.float64).reshape(1, 2))
            for key, value in (("M1", self.k1), ("D1", self.d1.reshape(1, -1)), ("M2", self.k2),
                               ("D2", self.d2.reshape(1, -1)), ("R", self.r), ("T", self.t.reshape(3, 1)),
                               ("R1", self.r1), ("R2", self.r2), ("P1", self.p1), ("P2", self.p2), ("Q", self.q)):
                fs.write(key, np.asarray(value, np.float64))
            fs.write("unit", self.unit)
            fs.write("rms", float(self.rms))
        finally:
            fs.release()


def board_points(cols: int, rows: int, square: float) -> np.ndarray:
    """The inner corners of a chessboard with ``cols x rows`` inner corners, ``square`` apart:
    ``(cols * rows, 3)`` float32 on the z = 0 plane, row by row (OpenCV's corner order)."""
    if cols < 2 or rows < 2:
        raise CalibrationError(f"a chessboard needs at least 2x2 inner corners, got {cols}x{rows}")
    if not square > 0:
        raise CalibrationError(f"the square size must be > 0, got {square}")
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32) * float(square)
    return np.hstack([grid, np.zeros((len(grid), 1), np.float32)])


def _grey(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim == 3:
        a = a[..., :3].mean(axis=2)
    if a.dtype != np.uint8:
        a = np.clip(a * (255.0 if a.max() <= 1.0 else 1.0) + 0.5, 0, 255)
    return np.ascontiguousarray(a.astype(np.uint8))


def find_corners(image: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    """The board's inner corners in ``image`` (``(H, W[, C])``): ``(cols * rows, 1, 2)`` float32 px in
    OpenCV's order, or ``None`` where the whole board is not seen."""
    import cv2

    grey = _grey(image)
    if hasattr(cv2, "findChessboardCornersSB"):
        ok, corners = cv2.findChessboardCornersSB(grey, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE
                                                  | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    else:  # pragma: no cover - OpenCV < 4
        ok, corners = cv2.findChessboardCorners(grey, (cols, rows))
        if ok:
            corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3))
    return corners.astype(np.float32).reshape(-1, 1, 2) if ok else None


def calibrate_stereo(pairs, cols: int, rows: int, square: float, unit: str = "mm", progress=None,
                     min_pairs: int = 5, fit_k3: bool = False, names=None) -> StereoCalibration:
    """Calibrate from ``pairs``, an iterable of ``(left, right)`` images (``(H, W[, C])`` arrays of one
    size), showing ``cols x rows`` inner corners ``square`` (``unit``) apart.

    ``progress``: an optional wrapper for the iterable (a progress bar). ``names``: what error messages
    call pair ``i`` (its file, say; default ``"pair i"``). ``fit_k3``: also fit the third
    radial coefficient (wide-angle lenses; for ordinary ones it trades off against k2 and the focal
    length and is better fixed at 0, OpenCV's usual advice). Raises
    :class:`CalibrationError` with fewer than ``min_pairs`` pairs whose board was found in both views.
    """
    import cv2

    if unit not in UNITS:
        raise CalibrationError(f"unknown unit {unit!r}; choose from {', '.join(UNITS)}")
    obj = board_points(cols, rows, square)
    size = None
    found_l, found_r, used = [], [], []
    for i, (left, right) in enumerate(progress(pairs) if progress else pairs):
        name = names[i] if names is not None else f"pair {i}"
        hw = np.shape(left)[:2]
        if np.shape(right)[:2] != hw:
            raise CalibrationError(f"{name}: the views differ in size ({hw[1]}x{hw[0]} and "
                                   f"{np.shape(right)[1]}x{np.shape(right)[0]})")
        if size is None:
            size, first = (int(hw[1]), int(hw[0])), name
        elif size != (hw[1], hw[0]):
            raise CalibrationError(f"{name}: {hw[1]}x{hw[0]} px, but {first} is {size[0]}x{size[1]}: every view "
                                   "must come from the same cameras at the same resolution")
        cl, cr = find_corners(left, cols, rows), find_corners(right, cols, rows)
        if cl is not None and cr is not None:
            found_l.append(cl)
            found_r.append(cr)
            used.append(i)
    if len(used) < min_pairs:
        raise CalibrationError(f"the {cols}x{rows} board was found in both views of {len(used)} pair(s); at least "
                               f"{min_pairs} are needed (check --board: it counts inner corners, not squares)")
    objs = [obj] * len(used)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-9)
    flags = 0 if fit_k3 else cv2.CALIB_FIX_K3
    _, k1, d1, _, _ = cv2.calibrateCamera(objs, found_l, size, None, None, flags=flags, criteria=crit)
    _, k2, d2, _, _ = cv2.calibrateCamera(objs, found_r, size, None, None, flags=flags, criteria=crit)
    rms, k1, d1, k2, d2, r, t, *_ = cv2.stereoCalibrate(objs, found_l, found_r, k1, d1, k2, d2, size,
                                                         flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
    r1, r2, p1, p2, q, *_ = cv2.stereoRectify(k1, d1, k2, d2, size, r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    pair_rms = []
    for o, cl, cr in zip(objs, found_l, found_r):  # each pair's own fit: the left pose, the right through R, T
        _, rv, tv = cv2.solvePnP(o, cl, k1, d1)
        pl, _ = cv2.projectPoints(o, rv, tv, k1, d1)
        rr = cv2.Rodrigues(r @ cv2.Rodrigues(rv)[0])[0]
        pr, _ = cv2.projectPoints(o, rr, r @ tv + t, k2, d2)
        err = np.concatenate([(pl - cl).reshape(-1, 2), (pr - cr).reshape(-1, 2)])
        pair_rms.append(float(np.sqrt((err ** 2).sum(1).mean())))
    return StereoCalibration(k1, d1.ravel(), k2, d2.ravel(), r, t.ravel(), r1, r2, p1, p2, q, size, float(rms),
                             unit, used, pair_rms)
