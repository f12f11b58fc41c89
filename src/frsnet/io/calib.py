"""Stereo calibration files → the numbers depth needs: ``focal`` (px), ``baseline`` (m), ``cx``,
``cy`` (px, principal point of the left camera), ``doffs`` (px, ``cx_right - cx_left``).

Depth from disparity: ``Z = focal * baseline / (disp + doffs)`` (metres when ``baseline`` is).

Supported formats (detected from the content, not the file name):

* Middlebury 2014/2021 ``calib.txt``::

      cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]
      cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]
      doffs=124.343
      baseline=193.001            # millimetres

* KITTI raw / 2015 ``calib_cam_to_cam.txt`` with ``P_rect_02:`` and ``P_rect_03:`` (3×4 rectified
  projection matrices, 12 numbers each) — the colour pair, cameras 2 (left) and 3 (right).
* KITTI stereo 2012/2015 per-frame calib files with ``P0:`` … ``P3:`` lines (P2/P3 = colour pair,
  used when present, else P0/P1 = the greyscale pair).

* ROS ``camera_info`` YAML of the **right** camera (``camera_calibration``'s ``right.yaml``, with a
  ``projection_matrix: {rows: 3, cols: 4, data: [...]}`` block, or a message dump's ``P: [...]`` line or
  ``p:`` list):
  ``P[0, 3] = Tx = −fx·B`` with ``B`` in metres (the ROS convention); the left camera's principal point is
  taken as the right's (``doffs = 0``: stereo_image_proc's rectification makes them equal). The left
  camera's file (``Tx = 0``) holds no baseline and is refused with a message that says so.
* OpenCV ``cv2.FileStorage`` YAML or XML (``%YAML:1.0``, ``!!opencv-matrix`` / ``<opencv_storage>``) with the rectified
  projection matrices ``P1`` and ``P2`` of ``cv2.stereoRectify`` (or, without them, its ``Q``): the
  baseline is in the unit of the calibration target's squares, which the file does not record, so
  ``unit`` (``"m"``, ``"cm"`` or ``"mm"``; ``frsnet predict --calib-unit``) must say which.

For KITTI and OpenCV's ``P1``/``P2`` the baseline comes from the x-translation of the projection matrices:
``P = K [I | t]`` so ``P[0, 3] = fx * t_x`` and ``baseline = (P_left[0, 3] - P_right[0, 3]) / fx``. From
OpenCV's ``Q`` (``[X Y Z W]ᵀ = Q [x y d 1]ᵀ``): ``focal = Q[2, 3]``, ``baseline = 1 / Q[3, 2]``,
``doffs = Q[3, 3] / Q[3, 2]``, ``cx = −Q[0, 3]``, ``cy = −Q[1, 3]``.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np


class CalibError(ValueError):
    """A calibration file is missing, unreadable or in an unknown format (message names the file)."""


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)]


def _parse_middlebury(path: Path, entries: dict[str, str]) -> dict:
    cam0 = _numbers(entries["cam0"])
    if len(cam0) != 9:
        raise CalibError(f"{path}: cam0 must be a 3x3 matrix, got {len(cam0)} numbers")
    k = np.array(cam0).reshape(3, 3)
    try:
        baseline_mm = float(entries["baseline"])
    except (KeyError, ValueError):
        raise CalibError(f"{path}: Middlebury calib without a numeric 'baseline' (mm)") from None
    if "doffs" in entries:
        doffs = float(entries["doffs"])
    elif "cam1" in entries and len(_numbers(entries["cam1"])) == 9:
        doffs = _numbers(entries["cam1"])[2] - k[0, 2]
    else:
        doffs = 0.0
    f = float(k[0, 0])
    if not (np.isfinite(k).all() and f > 0 and k[1, 1] > 0):
        raise CalibError(f"{path}: cam0 needs a positive, finite focal length, got {f}")
    if not (np.isfinite(baseline_mm) and baseline_mm > 0):
        raise CalibError(f"{path}: non-positive or non-finite baseline {baseline_mm}")
    if not np.isfinite(doffs):
        raise CalibError(f"{path}: non-finite doffs {doffs}")
    return {
        "focal": f,
        "fy": float(k[1, 1]),
        "baseline": baseline_mm / 1000.0,
        "cx": float(k[0, 2]),
        "cy": float(k[1, 2]),
        "doffs": doffs,
        "format": "middlebury",
    }


def _parse_kitti(path: Path, p_left: list[float], p_right: list[float], fmt: str) -> dict:
    if len(p_left) != 12 or len(p_right) != 12:
        raise CalibError(f"{path}: KITTI projection matrices must have 12 numbers")
    pl, pr = np.array(p_left).reshape(3, 4), np.array(p_right).reshape(3, 4)
    f = float(pl[0, 0])
    if not (np.isfinite(pl).all() and np.isfinite(pr).all()):
        raise CalibError(f"{path}: KITTI projection matrices contain non-finite numbers")
    if not f > 0:
        raise CalibError(f"{path}: non-positive focal length {f}")
    baseline = (pl[0, 3] - pr[0, 3]) / f
    if not baseline > 0:
        raise CalibError(f"{path}: left/right projection matrices give a non-positive baseline")
    return {
        "focal": f,
        "fy": float(pl[1, 1]),
        "baseline": float(baseline),
        "cx": float(pl[0, 2]),
        "cy": float(pl[1, 2]),
        "doffs": float(pr[0, 2] - pl[0, 2]),
        "format": fmt,
    }


UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit of an OpenCV calibration's translation (``unit=``)."""


def _ros_projection(text: str) -> list[float] | None:
    """The 12 numbers of a ROS camera_info's projection matrix, or ``None`` if the text has none."""
    m = re.search(r"projection_matrix\s*:.*?data\s*:\s*\[([^\]]*)\]", text, re.S)
    if m is None:
        m = re.search(r"^\s*[Pp]\s*:\s*\[([^\]]*)\]", text, re.M)
    if m is None:  # ros2 topic echo: "p:" then one "- value" line per number
        m = re.search(r"^[Pp]:[ \t]*\n((?:[ \t]*-[ \t]*\S+[ \t]*\n?){12})", text, re.M)
    return _numbers(m.group(1)) if m else None


def _parse_ros(path: Path, p: list[float]) -> dict:
    if len(p) != 12:
        raise CalibError(f"{path}: a camera_info projection matrix must have 12 numbers, got {len(p)}")
    pm = np.array(p).reshape(3, 4)
    f = float(pm[0, 0])
    if not (np.isfinite(pm).all() and f > 0):
        raise CalibError(f"{path}: camera_info projection matrix needs a positive, finite focal length")
    if pm[0, 3] == 0:
        raise CalibError(f"{path}: this camera_info has Tx = 0 (the left camera's): give the right camera's "
                         "file, whose projection matrix holds the baseline (Tx = -fx * B)")
    baseline = -pm[0, 3] / f
    if not baseline > 0:
        raise CalibError(f"{path}: camera_info Tx = {pm[0, 3]:g} gives a non-positive baseline "
                         "(expected the right camera of a horizontal pair, Tx < 0)")
    return {"focal": f, "fy": float(pm[1, 1]), "baseline": float(baseline), "cx": float(pm[0, 2]),
            "cy": float(pm[1, 2]), "doffs": 0.0, "format": "ros_camera_info"}


def _parse_opencv(path: Path, text: str, unit: str | None) -> dict:
    import cv2

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:  # OpenCV's parser errors surface as either
        cause = exc if isinstance(exc, cv2.error) else exc.__cause__ or exc.__context__
        reason = str(cause).strip().splitlines()[-1] if isinstance(cause, cv2.error) else "not valid OpenCV YAML/XML"
        raise CalibError(f"{path}: unreadable OpenCV calibration ({reason})") from None
    mats = {}
    for key in ("P1", "P2", "Q"):
        node = fs.getNode(key)
        if not node.empty() and node.isMap():
            mats[key] = np.asarray(node.mat(), np.float64)
    fs.release()
    if unit is None:
        raise CalibError(f"{path}: an OpenCV calibration stores the baseline in the unit of its calibration target, "
                         "which the file does not say: give it (frsnet predict --calib-unit m|cm|mm)")
    if unit not in UNITS:
        raise CalibError(f"{path}: unknown unit {unit!r}; choose from {', '.join(UNITS)}")
    scale = UNITS[unit]
    if "P1" in mats and "P2" in mats:
        pl, pr = mats["P1"], mats["P2"]
        if pl.shape != (3, 4) or pr.shape != (3, 4):
            raise CalibError(f"{path}: P1 and P2 must be 3x4 matrices")
        if abs(pr[1, 3]) > abs(pr[0, 3]):
            raise CalibError(f"{path}: P2 is of a vertical stereo pair (its y-translation dominates); "
                             "rotate the images a quarter turn and rectify them as a horizontal pair")
        c = _parse_kitti(path, list(pl.ravel()), list(pr.ravel()), "opencv")
        c["baseline"] *= scale
        return c
    if "Q" in mats:
        q = mats["Q"]
        if q.shape != (4, 4) or not np.isfinite(q).all():
            raise CalibError(f"{path}: Q must be a finite 4x4 matrix")
        f, inv_b = float(q[2, 3]), float(q[3, 2])
        if not (f > 0 and inv_b > 0):
            raise CalibError(f"{path}: Q gives a non-positive focal length or baseline (Q[2,3] = {f:g}, "
                             f"Q[3,2] = {inv_b:g}; expected the left camera of a horizontal pair)")
        return {"focal": f, "fy": f, "baseline": scale / inv_b, "cx": float(-q[0, 3]), "cy": float(-q[1, 3]),
                "doffs": float(q[3, 3] / inv_b), "format": "opencv"}
    raise CalibError(f"{path}: OpenCV calibration without P1/P2 or Q (the outputs of cv2.stereoRectify)")


def parse_calib(text: str, path: str | os.PathLike = "<calib>", unit: str | None = None) -> dict:
    """Parse calibration text (see the module doc for the formats); ``unit``: the baseline's unit of an
    OpenCV file (``"m"``, ``"cm"``, ``"mm"``), refused for the formats that state their own."""
    path = Path(path)
    head = text.lstrip()[:200]
    if head.startswith("%YAML:1.0") or "<opencv_storage>" in head or "!!opencv-matrix" in text:
        return _parse_opencv(path, text, unit)
    if unit is not None:
        raise CalibError(f"{path}: a unit is needed for OpenCV calibration files only; this format states its own")
    ros = _ros_projection(text)
    if ros is not None:
        return _parse_ros(path, ros)
    eq: dict[str, str] = {}
    colon: dict[str, str] = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.match(r"^([A-Za-z_][\w]*)\s*=\s*(.*)$", line)
        if m:
            eq[m.group(1)] = m.group(2)
            continue
        m = re.match(r"^([A-Za-z_][\w]*)\s*:\s*(.*)$", line)
        if m:
            colon[m.group(1)] = m.group(2)
    try:
        if "cam0" in eq:
            return _parse_middlebury(path, eq)
        if "P_rect_02" in colon and "P_rect_03" in colon:
            return _parse_kitti(path, _numbers(colon["P_rect_02"]), _numbers(colon["P_rect_03"]), "kitti_cam_to_cam")
        for a, b in (("P2", "P3"), ("P0", "P1")):
            if a in colon and b in colon:
                return _parse_kitti(path, _numbers(colon[a]), _numbers(colon[b]), "kitti_stereo")
    except ValueError as exc:
        if isinstance(exc, CalibError):
            raise
        raise CalibError(f"{path}: malformed calibration ({exc})") from None
    raise CalibError(
        f"{path}: unknown calibration format (expected Middlebury cam0=/baseline= lines, KITTI "
        "P_rect_02/P_rect_03 or P2/P3 lines, a ROS camera_info YAML or an OpenCV FileStorage file)"
    )


def read_calib(path: str | os.PathLike, unit: str | None = None) -> dict:
    """Read a Middlebury, KITTI, ROS camera_info or OpenCV calibration file (``unit``: see :func:`parse_calib`).

    Returns:
        dict with ``focal`` (px), ``fy`` (px), ``baseline`` (m), ``cx``, ``cy`` (px), ``doffs`` (px),
        ``format`` (str).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise CalibError(f"{path}: no such file") from None
    except OSError as exc:
        raise CalibError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return parse_calib(text, path, unit)


def disparity_to_depth(disp: np.ndarray, focal: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
    """Depth ``(H, W)`` float32 in the unit of ``baseline``: ``focal * baseline / (disp + doffs)``.

    ``disp`` is ``(H, W)`` in px at the resolution ``focal`` refers to. Pixels with ``disp <= 0``
    (or not finite, or ``disp + doffs <= 0``, or whose depth overflows float32) have no depth: they are
    set to 0.
    """
    if not (focal > 0 and baseline > 0):
        raise ValueError(f"focal and baseline must be positive, got focal={focal}, baseline={baseline}")
    d = np.asarray(disp, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0) & (d + doffs > 0)
    z = np.zeros(d.shape, np.float64)
    z[valid] = focal * baseline / (d[valid] + doffs)
    with np.errstate(over="ignore"):
        z = z.astype(np.float32)
    z[~np.isfinite(z)] = 0.0  # beyond float32 (an absurd focal length or baseline): no depth, not inf
    return z
