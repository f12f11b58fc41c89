"""Coloured point clouds as binary little-endian PLY (readable by MeshLab, CloudCompare, Open3D).

Back-projection uses the pinhole model of the left camera, pixel ``(u, v)`` = (column, row) with
integer coordinates at pixel centres (the convention of the calibration's ``cx``, ``cy``)::

    X = (u - cx) * Z / fx,   Y = (v - cy) * Z / fy,   Z = depth

giving camera coordinates in the depth's unit (metres), x right, y down, z forward.
"""
from __future__ import annotations

import os

import numpy as np

PLY_VERTEX_DTYPE = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
)


def depth_to_points(
    depth: np.ndarray,
    image: np.ndarray,
    focal: float,
    cx: float | None = None,
    cy: float | None = None,
    fy: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project the pixels that have depth.

    Args:
        depth: ``(H, W)`` depth (metres); ``<= 0`` or not finite = no point.
        image: ``(H, W, 3)`` colours, uint8 or float in [0, 1].
        focal: horizontal focal length ``fx`` in px; ``fy`` defaults to it.
        cx, cy: principal point in px; default the image centre ``((W - 1) / 2, (H - 1) / 2)``.

    Returns:
        ``(points, colors)``: float32 ``(N, 3)`` XYZ and uint8 ``(N, 3)`` RGB, in row-major pixel order.
    """
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {z.shape}")
    img = np.asarray(image)
    if img.shape != z.shape + (3,):
        raise ValueError(f"image must be {z.shape + (3,)} to match depth, got {img.shape}")
    h, w = z.shape
    cx = (w - 1) / 2.0 if cx is None else float(cx)
    cy = (h - 1) / 2.0 if cy is None else float(cy)
    fy = float(focal) if fy is None else float(fy)
    vs, us = np.nonzero(np.isfinite(z) & (z > 0))
    zz = z[vs, us]
    pts = np.stack([(us - cx) * zz / float(focal), (vs - cy) * zz / fy, zz], axis=1).astype(np.float32)
    if img.dtype != np.uint8:
        img = np.rint(np.clip(np.asarray(img, np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
    return pts, img[vs, us]


def encode_ply(points: np.ndarray, colors: np.ndarray) -> bytes:
    """Binary little-endian PLY bytes for ``points`` float ``(N, 3)`` and ``colors`` uint8 ``(N, 3)``."""
    pts = np.asarray(points)
    col = np.asarray(colors)
    if pts.ndim != 2 or pts.shape[1] != 3 or col.shape != pts.shape:
        raise ValueError(f"points and colors must both be (N, 3), got {pts.shape} and {col.shape}")
    if col.dtype != np.uint8:
        raise ValueError(f"colors must be uint8, got {col.dtype}")
    v = np.empty(len(pts), PLY_VERTEX_DTYPE)
    v["x"], v["y"], v["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    v["red"], v["green"], v["blue"] = col[:, 0], col[:, 1], col[:, 2]
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by frsnet\n"
        f"element vertex {len(v)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    return header.encode("ascii") + v.tobytes()


def write_ply(path: str | os.PathLike, points: np.ndarray, colors: np.ndarray) -> None:
    """Write a coloured point cloud as binary PLY, atomically."""
    from .atomic import atomic_write_bytes

    atomic_write_bytes(path, encode_ply(points, colors))
