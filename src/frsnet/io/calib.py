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

For KITTI the baseline comes from the x-translation of the projection matrices:
``P = K [I | t]`` so ``P[0, 3] = fx * t_x`` and ``baseline = (P_left[0, 3] - P_right[0, 3]) / fx``.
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


def parse_calib(text: str, path: str | os.PathLike = "<calib>") -> dict:
    """Parse calibration text (see the module doc for the formats)."""
    path = Path(path)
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
        f"{path}: unknown calibration format (expected Middlebury cam0=/baseline= lines or KITTI "
        "P_rect_02/P_rect_03 or P2/P3 lines)"
    )


def read_calib(path: str | os.PathLike) -> dict:
    """Read a Middlebury or KITTI calibration file.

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
    return parse_calib(text, path)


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
