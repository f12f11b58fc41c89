"""Rectify raw views of a calibrated stereo rig, so the pair is what stereo matching needs.

A stereo network (and SGBM) needs a *rectified* pair: a scene point on the same row in both views,
the right view's copy ``d ≥ 0`` px to the left. Raw camera images are not: lens distortion bends the
rows and the two cameras are never exactly parallel. A calibration (``cv2.stereoCalibrate``, ROS
``camera_calibration``) holds what undoes both; :class:`Rectifier` applies it.

For each view ``i`` (1 = left, 2 = right) a rectified pixel ``(u, v)`` is looked up in the raw view at

    ray  = P_i[:, :3]⁻¹ · (u, v, 1)          the rectified camera's ray
    X    = R_iᵀ · ray;  x = X₀/X₂, y = X₁/X₂    turned back into the raw camera
    (x', y') = distort(x, y; D_i)            the lens model (Brown–Conrady k1 k2 p1 p2 [k3 … k6],
                                             or the fisheye/equidistant model)
    (u_raw, v_raw) = K_i · (x', y', 1)

and sampled bilinearly (``cv2.initUndistortRectifyMap`` + ``cv2.remap``; pixels that fall outside the
raw view are black). ``R_i`` and ``P_i`` come from the file when it has them (ROS ``camera_info``, or
an OpenCV file with ``cv2.stereoRectify``'s outputs), else from ``cv2.stereoRectify`` of the rig's
``R``, ``T`` at the images' size with ``CALIB_ZERO_DISPARITY`` (both principal points equal:
``doffs = 0``) and ``alpha = 0`` (zoomed so that every rectified pixel sees the scene: no black
borders for the matcher to match).

Calibration files: :func:`frsnet.io.rig.read_rig` (OpenCV FileStorage, ROS camera_info pairs).

Depth of a rectified pair (:meth:`Rectifier.depth_calibration`): ``focal = P1[0, 0]``, ``baseline =
(P1[0, 3] − P2[0, 3]) / focal`` (× metres per unit), ``doffs = P2[0, 2] − P1[0, 2]``.
"""
from __future__ import annotations

import numpy as np

from .io.rig import RectifyError, StereoRig, read_rig  # noqa: F401  (read_rig re-exported: frsnet.rectify's API)


class Rectifier:
    """Rectify raw pairs of ``rig`` (a :class:`StereoRig`, or the calibration file(s) :func:`read_rig` reads).

    ``alpha``: ``cv2.stereoRectify``'s free scaling where the rectification is computed here (0: only
    pixels that see the scene, the default; 1: every raw pixel kept, black borders).

    ``rectifier(left, right)`` → the rectified ``(left, right)``: ``(H, W[, C])`` arrays of the
    calibration's size, same dtype as given (uint8, uint16 or float32).
    """

    moves_left = True  # both views are resampled: frsnet predict writes the rectified left view

    def __init__(self, rig, unit: str | None = None, alpha: float = 0.0) -> None:
        self.rig = rig if isinstance(rig, StereoRig) else read_rig(rig, unit)
        if not 0.0 <= float(alpha) <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        self.alpha = float(alpha)
        self._rect: dict = {}  # (width, height) -> (R1, R2, P1, P2)
        self._maps: dict = {}  # (width, height) -> per view (map_x, map_y)
        self._raw_maps: dict = {}  # (width, height, view) -> (map_x, map_y), the inverse

    def rectification(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(R1, R2, P1, P2)`` for raw images of ``width x height`` px (``RectifyError`` if the
        calibration is for another size, or is of a vertical or mirrored rig)."""
        rig = self.rig
        if rig.size is not None and tuple(rig.size) != (int(width), int(height)):
            raise RectifyError(f"the images are {width}x{height} px, the calibration ({rig.source}) is for "
                               f"{rig.size[0]}x{rig.size[1]}: rectify images of the size the rig was calibrated at")
        size = (int(width), int(height))
        if rig.p1 is not None:
            r1, r2, p1, p2 = rig.r1, rig.r2, rig.p1, rig.p2
        elif size in self._rect:
            r1, r2, p1, p2 = self._rect[size]
        else:
            import cv2

            if rig.model == "fisheye":
                raise RectifyError(f"{rig.source}: a fisheye rig needs R1/R2/P1/P2 in the file")
            r1, r2, p1, p2, *_ = cv2.stereoRectify(rig.k1, rig.d1, rig.k2, rig.d2, size, rig.r, rig.t.reshape(3, 1),
                                                   flags=cv2.CALIB_ZERO_DISPARITY, alpha=self.alpha)
            self._rect[size] = r1, r2, p1, p2
        if abs(p2[1, 3]) > abs(p2[0, 3]):
            raise RectifyError(f"{rig.source}: a vertical rig (the second camera is above or below the first): "
                               "rotate the images a quarter turn and calibrate them as a horizontal pair")
        if p2[0, 3] > 0:
            raise RectifyError(f"{rig.source}: the second camera is to the left of the first: swap the cameras "
                               "(and the views)")
        return r1, r2, p1, p2

    def maps(self, width: int, height: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Per view, ``(map_x, map_y)``: ``(H, W)`` float32, the raw pixel each rectified one samples."""
        key = (int(width), int(height))
        if key not in self._maps:
            import cv2

            r1, r2, p1, p2 = self.rectification(width, height)
            rig, out = self.rig, []
            for k, d, r, p in ((rig.k1, rig.d1, r1, p1), (rig.k2, rig.d2, r2, p2)):
                if rig.model == "fisheye":
                    m = cv2.fisheye.initUndistortRectifyMap(k, d[:4], r, p, key, cv2.CV_32FC1)
                else:
                    m = cv2.initUndistortRectifyMap(k, d, r, p, key, cv2.CV_32FC1)
                out.append(m)
            self._maps[key] = tuple(out)
        return self._maps[key]

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        left, right = np.asarray(left), np.asarray(right)
        if left.shape != right.shape:
            raise RectifyError(f"the views differ in size ({left.shape[1]}x{left.shape[0]} and "
                               f"{right.shape[1]}x{right.shape[0]})")
        h, w = left.shape[:2]
        out = []
        for img, (mx, my) in zip((left, right), self.maps(w, h)):
            out.append(cv2.remap(remappable(img), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT))
        return out[0], out[1]

    def raw_maps(self, width: int, height: int, view: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of :meth:`maps` for ``view`` (0 left, 1 right): ``(map_x, map_y)``, ``(H, W)``
        float32, the rectified pixel each raw one is seen at (iterative undistortion to 1e-10)."""
        import cv2

        key = (int(width), int(height), int(view))
        if key not in self._raw_maps:
            r1, r2, p1, p2 = self.rectification(width, height)
            rig = self.rig
            k, d, r, p = (rig.k1, rig.d1, r1, p1) if view == 0 else (rig.k2, rig.d2, r2, p2)
            ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
            pts = np.stack([xs.ravel(), ys.ravel()], 1).reshape(-1, 1, 2)
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
            if rig.model == "fisheye":
                u = cv2.fisheye.undistortPoints(pts, k, d[:4], R=r, P=p, criteria=crit)
            elif hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
                u = cv2.undistortPointsIter(pts, k, d, r, p, crit)
            else:  # OpenCV 5: undistortPoints takes the criteria
                u = cv2.undistortPoints(pts, k, d, R=r, P=p, criteria=crit)
            u = u.reshape(height, width, 2).astype(np.float32)
            self._raw_maps[key] = (np.ascontiguousarray(u[..., 0]), np.ascontiguousarray(u[..., 1]))
        return self._raw_maps[key]

    def to_raw(self, image: np.ndarray, view: int = 0, nearest: bool = False) -> np.ndarray:
        """An array on the rectified grid of ``view`` (a view, or the disparity / depth of the left one,
        ``(H, W[, C])``) moved onto that camera's raw pixel grid: the map or depth aligned with the raw
        image. ``nearest``: no blending across depth edges (use it for disparity and depth); raw
        pixels the rectified view does not cover are 0."""
        import cv2

        a = np.asarray(image)
        h, w = a.shape[:2]
        mx, my = self.raw_maps(w, h, view)
        return cv2.remap(remappable(a), mx, my, cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT)

    def depth_calibration(self, width: int, height: int) -> dict | None:
        """What depth of the rectified pair needs (the keys of :func:`frsnet.io.calib.read_calib`), or
        ``None`` when the translation's unit is unknown (an OpenCV file without ``unit``)."""
        _r1, _r2, p1, p2 = self.rectification(width, height)
        if self.rig.metres is None:
            return None
        f = float(p1[0, 0])
        return {"focal": f, "fy": float(p1[1, 1]), "baseline": float(p1[0, 3] - p2[0, 3]) / f * self.rig.metres,
                "cx": float(p1[0, 2]), "cy": float(p1[1, 2]), "doffs": float(p2[0, 2] - p1[0, 2]),
                "format": "rectified " + self.rig.source.split(" ")[0]}


def remappable(image) -> np.ndarray:
    """``image`` as OpenCV's remap / warp functions take it: contiguous, uint8, uint16 or float32 (other
    dtypes as float32)."""
    a = np.asarray(image)
    return np.ascontiguousarray(a if a.dtype in (np.uint8, np.uint16, np.float32) else a.astype(np.float32))


def rectification_preview(left: np.ndarray, right: np.ndarray, rectifier: Rectifier, step: int = 32) -> np.ndarray:
    """The rectified pair side by side with a green line every ``step`` rows: ``(H, 2W, 3)`` uint8, the
    picture that shows a calibration at a glance (a scene point must sit on the same line in both
    halves). ``left, right``: raw views ``(H, W[, C])``, uint8 or float in [0, 1]."""
    def rgb8(a):
        a = np.asarray(a)
        if a.dtype != np.uint8:
            a = np.clip(a.astype(np.float32) * (255.0 if a.max() <= 1.0 else 1.0) + 0.5, 0, 255).astype(np.uint8)
        return np.repeat(a[..., None], 3, 2) if a.ndim == 2 else a[..., :3]

    rl, rr = rectifier(rgb8(left), rgb8(right))
    out = np.concatenate([rl, rr], axis=1).copy()
    out[step // 2 :: step] = (0, 255, 0)
    return out
