"""Stereo rig calibration files → a :class:`StereoRig` (what :class:`frsnet.rectify.Rectifier` needs).

Calibration files (:func:`read_rig`; one or two files, detected from their content):

* OpenCV ``cv2.FileStorage`` YAML/XML: the camera matrices (``M1``/``M2``, ``K1``/``K2``,
  ``cameraMatrix1``/``cameraMatrix2`` or ``CM1``/``CM2``), distortions (``D1``/``D2`` or
  ``distCoeffs1``/``distCoeffs2``), and ``R``, ``T`` (right camera from left) or ``R1``, ``R2``,
  ``P1``, ``P2``; optionally the size (``imageSize`` [w, h], or ``image_width``/``image_height``).
  OpenCV's ``stereo_calib`` sample writes two files, ``intrinsics.yml`` and ``extrinsics.yml``: give
  both. The translation is in the unit of the calibration target, which the file does not say
  (except one of ``frsnet calibrate``, with its ``unit`` entry): depth needs ``unit`` (``frsnet
  predict --calib-unit``).
* ROS ``camera_info`` YAML of the left and then the right camera (``camera_calibration``'s
  ``left.yaml`` / ``right.yaml``, or message dumps with ``K D R P``, ROS 2's ``k d r p``): ``K``, ``D``,
  ``R``, ``P`` as ``stereo_image_proc`` uses them; the baseline in metres from the right ``P``
  (``Tx = −fx·B``). Distortion models ``plumb_bob``, ``rational_polynomial`` and ``equidistant``.

"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit of an OpenCV calibration's translation (``read_rig(unit=...)``)."""

_K = {1: ("M1", "K1", "cameraMatrix1", "CM1"), 2: ("M2", "K2", "cameraMatrix2", "CM2")}
_D = {1: ("D1", "distCoeffs1"), 2: ("D2", "distCoeffs2")}
_FISHEYE = ("equidistant", "fisheye")
_PINHOLE = ("plumb_bob", "rational_polynomial", "", None)


class RectifyError(ValueError):
    """A rig calibration is missing, unreadable, incomplete or does not fit the images (message says which)."""


@dataclass
class StereoRig:
    """A stereo rig's calibration, all in the raw images' pixel grid.

    ``k1, k2``: ``(3, 3)`` camera matrices (px); ``d1, d2``: distortion coefficients (1-D);
    ``r, t``: the right camera's pose in the left's (``(3, 3)``, ``(3,)`` in the file's unit), or
    ``None`` where ``r1, r2`` (``(3, 3)``) and ``p1, p2`` (``(3, 4)`` px) give the rectification
    directly; ``size``: ``(width, height)`` px the calibration is for, or ``None`` (the images');
    ``model``: ``"pinhole"`` or ``"fisheye"``; ``metres``: metres per unit of ``t`` / ``p2[0, 3] / fx``,
    ``None`` when unknown (no depth); ``source``: what was read."""

    k1: np.ndarray
    d1: np.ndarray
    k2: np.ndarray
    d2: np.ndarray
    r: np.ndarray | None = None
    t: np.ndarray | None = None
    r1: np.ndarray | None = None
    r2: np.ndarray | None = None
    p1: np.ndarray | None = None
    p2: np.ndarray | None = None
    size: tuple[int, int] | None = None
    model: str = "pinhole"
    metres: float | None = None
    source: str = ""


def _opencv_nodes(paths: list[Path]) -> dict:
    import cv2

    found: dict = {}
    for path in paths:
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:
            cause = exc if isinstance(exc, cv2.error) else exc.__cause__ or exc.__context__
            reason = str(cause).strip().splitlines()[-1] if isinstance(cause, cv2.error) else "not valid OpenCV YAML/XML"
            raise RectifyError(f"{path}: unreadable OpenCV calibration ({reason})") from None
        try:
            root = fs.root()
            for key in root.keys():
                node = fs.getNode(key)
                mat = node.mat() if node.isMap() else None  # an !!opencv-matrix / <_ type_id="opencv-matrix">
                if mat is not None:
                    found.setdefault(key, np.asarray(mat, np.float64))
                elif node.isSeq():
                    found.setdefault(key, np.array([node.at(i).real() for i in range(node.size())], np.float64))
                elif node.isReal() or node.isInt():
                    found.setdefault(key, np.float64(node.real()))
                elif node.isString():
                    found.setdefault(key, node.string())
        finally:
            fs.release()
    return found


def _pick(found: dict, names, where: str, shape=None) -> np.ndarray | None:
    for name in names:
        if name in found:
            a = np.asarray(found[name], np.float64)
            if shape is not None and a.size != int(np.prod(shape)):
                raise RectifyError(f"{where}: {name} must be {'x'.join(map(str, shape))}, got {a.size} numbers")
            a = a.reshape(shape) if shape is not None else a.ravel()
            if not np.isfinite(a).all():
                raise RectifyError(f"{where}: {name} has a non-finite value")
            return a
    return None


def _size(found: dict, where: str) -> tuple[int, int] | None:
    if "imageSize" in found and np.asarray(found["imageSize"]).size == 2:
        w, h = np.asarray(found["imageSize"]).ravel()
    elif "image_width" in found and "image_height" in found:
        w, h = found["image_width"], found["image_height"]
    elif "width" in found and "height" in found:
        w, h = found["width"], found["height"]
    else:
        return None
    if not (float(w) >= 1 and float(h) >= 1):
        return None  # ROS files often carry 0 x 0 when the size was never set
    return int(round(float(w))), int(round(float(h)))


def _read_opencv(paths: list[Path], unit: str | None) -> StereoRig:
    where = " + ".join(map(str, paths))
    found = _opencv_nodes(paths)
    k1, k2 = (_pick(found, _K[i], where, (3, 3)) for i in (1, 2))
    d1, d2 = (_pick(found, _D[i], where) for i in (1, 2))
    if k1 is None or k2 is None:
        raise RectifyError(f"{where}: no camera matrices (M1/M2, K1/K2, cameraMatrix1/cameraMatrix2; "
                           "OpenCV's stereo_calib writes them to intrinsics.yml: give it too)")
    rig = StereoRig(k1, np.zeros(5) if d1 is None else d1, k2, np.zeros(5) if d2 is None else d2,
                    size=_size(found, where), source=f"opencv {where}")
    rect = [_pick(found, (n,), where, s) for n, s in (("R1", (3, 3)), ("R2", (3, 3)), ("P1", (3, 4)), ("P2", (3, 4)))]
    if all(m is not None for m in rect):
        rig.r1, rig.r2, rig.p1, rig.p2 = rect
    else:
        rig.r, rig.t = _pick(found, ("R",), where, (3, 3)), _pick(found, ("T",), where, (3,))
        if rig.r is None or rig.t is None:
            raise RectifyError(f"{where}: no extrinsics (R and T of cv2.stereoCalibrate, or R1/R2/P1/P2 of "
                               "cv2.stereoRectify; stereo_calib writes them to extrinsics.yml: give it too)")
    stated = found.get("unit")  # frsnet calibrate writes it
    if unit is None and isinstance(stated, str) and stated in UNITS:
        unit = stated
    if unit is not None:
        if unit not in UNITS:
            raise RectifyError(f"unknown unit {unit!r}; choose from {', '.join(UNITS)}")
        rig.metres = UNITS[unit]
    return rig


def _ros_matrix(info: dict, block: str, flat: str, n: int | None, where: str) -> np.ndarray | None:
    value = None
    if isinstance(info.get(block), dict):
        value = info[block].get("data")
    for key in (flat, flat.lower()):
        if value is None and key in info:
            value = info[key]
    if value is None:
        return None
    try:
        a = np.asarray(value, np.float64).ravel()
    except (TypeError, ValueError):
        raise RectifyError(f"{where}: {block} is not a list of numbers") from None
    if n is not None and a.size != n:
        raise RectifyError(f"{where}: {block} must have {n} numbers, got {a.size}")
    if not np.isfinite(a).all():
        raise RectifyError(f"{where}: {block} has a non-finite value")
    return a


def _read_ros(paths: list[Path], infos: list[dict]) -> StereoRig:
    if len(paths) != 2:
        raise RectifyError(f"{paths[0]}: a ROS camera_info holds one camera; give the left camera's file and then "
                           "the right camera's")
    cams = []
    for path, info in zip(paths, infos):
        k = _ros_matrix(info, "camera_matrix", "K", 9, str(path))
        r = _ros_matrix(info, "rectification_matrix", "R", 9, str(path))
        p = _ros_matrix(info, "projection_matrix", "P", 12, str(path))
        d = _ros_matrix(info, "distortion_coefficients", "D", None, str(path))
        if k is None or r is None or p is None:
            raise RectifyError(f"{path}: a camera_info needs the camera, rectification and projection matrices "
                               "(K, R, P)")
        model = str(info.get("distortion_model") or "plumb_bob").strip('"')
        if model not in _FISHEYE + _PINHOLE:
            raise RectifyError(f"{path}: distortion model {model!r} is not supported (plumb_bob, "
                               "rational_polynomial, equidistant)")
        cams.append((k.reshape(3, 3), np.zeros(5) if d is None or d.size == 0 else d, r.reshape(3, 3),
                     p.reshape(3, 4), "fisheye" if model in _FISHEYE else "pinhole", _size(info, str(path))))
    (k1, d1, r1, p1, m1, s1), (k2, d2, r2, p2, m2, s2) = cams
    if p2[0, 3] == 0 and p1[0, 3] != 0:
        raise RectifyError(f"{paths[0]}, {paths[1]}: the first file is the right camera's (Tx != 0): give the left "
                           "camera's file first")
    if p2[0, 3] == 0:
        raise RectifyError(f"{paths[1]}: Tx = 0: both files are of a left camera (the right camera's projection "
                           "matrix holds the baseline, Tx = -fx * B)")
    if m1 != m2:
        raise RectifyError(f"{paths[0]}, {paths[1]}: the two cameras have different distortion models")
    if s1 is not None and s2 is not None and s1 != s2:
        raise RectifyError(f"{paths[0]}, {paths[1]}: the two cameras are calibrated for different image sizes "
                           f"({s1[0]}x{s1[1]} and {s2[0]}x{s2[1]})")
    return StereoRig(k1, d1, k2, d2, r1=r1, r2=r2, p1=p1, p2=p2, size=s1 or s2, model=m1, metres=1.0,
                     source=f"ros camera_info {paths[0]} + {paths[1]}")


def read_rig(paths, unit: str | None = None) -> StereoRig:
    """A :class:`StereoRig` from one or two calibration files (see the module doc).

    ``unit``: the unit of an OpenCV file's translation (``"m"``, ``"cm"``, ``"mm"``), for depth;
    ROS files are in metres. Raises :class:`RectifyError` naming the file."""
    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths)]
    if not 1 <= len(paths) <= 2:
        raise RectifyError(f"a rig calibration is one or two files, got {len(paths)}")
    texts = []
    for path in paths:
        try:
            texts.append(path.read_text(encoding="utf-8", errors="replace"))
        except FileNotFoundError:
            raise RectifyError(f"{path}: no such file") from None
        except OSError as exc:
            raise RectifyError(f"{path}: cannot read ({exc.strerror or exc})") from None
    opencv = [t.lstrip().startswith("%YAML:1.0") or "<opencv_storage>" in t[:400] or "!!opencv-matrix" in t
              for t in texts]
    if all(opencv):
        return _read_opencv(paths, unit)
    if any(opencv):
        raise RectifyError(f"{' + '.join(map(str, paths))}: an OpenCV file and another kind together")
    import yaml

    infos = []
    for path, text in zip(paths, texts):
        try:
            info = yaml.safe_load(text)
        except yaml.YAMLError:
            info = None
        if not isinstance(info, dict) or not any(k in info for k in ("camera_matrix", "K", "k")):
            raise RectifyError(f"{path}: not a rig calibration (expected an OpenCV FileStorage file with M1/D1/M2/D2/R/T, "
                               "or a ROS camera_info YAML)")
        infos.append(info)
    if unit is not None:
        raise RectifyError(f"{paths[0]}: a unit is needed for OpenCV calibration files only; camera_info is in metres")
    return _read_ros(paths, infos)
