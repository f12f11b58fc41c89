"""A fixed perceptual colour map for disparity images ("ember": near-black → violet → red → amber →
pale yellow), defined here from first principles rather than copied from a plotting library.

The map is a path through CIELAB: lightness L* rises linearly from 10 to 96, so equal steps in
disparity are equal steps in perceived brightness (it reads correctly in greyscale print); the hue
angle turns from 300° (violet) through 360°/0° (red) to 95° (yellow) and the chroma follows a
smooth bump. Entries outside the sRGB gamut get their chroma reduced (bisection) rather than their
channels clipped, which would break the lightness ramp. Invalid pixels are drawn pure black, which
is darker than the map's first entry.
"""
from __future__ import annotations

import functools

import numpy as np

_WHITE_D65 = np.array([0.95047, 1.0, 1.08883])
_XYZ_TO_RGB = np.array(
    [[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]]
)
_EPS = 6.0 / 29.0


def lab_to_linear_rgb(lab: np.ndarray) -> np.ndarray:
    """CIELAB (D65) ``(..., 3)`` → linear sRGB ``(..., 3)`` (not clipped)."""
    lab = np.asarray(lab, dtype=np.float64)
    fy = (lab[..., 0] + 16.0) / 116.0
    f = np.stack([fy + lab[..., 1] / 500.0, fy, fy - lab[..., 2] / 200.0], axis=-1)
    xyz = np.where(f > _EPS, f**3, 3 * _EPS**2 * (f - 4.0 / 29.0)) * _WHITE_D65
    return xyz @ _XYZ_TO_RGB.T


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] ``(..., 3)`` → CIELAB (D65) ``(..., 3)``; the inverse of the path above."""
    rgb = np.asarray(rgb, dtype=np.float64)
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = lin @ np.linalg.inv(_XYZ_TO_RGB).T / _WHITE_D65
    f = np.where(xyz > _EPS**3, np.cbrt(xyz), xyz / (3 * _EPS**2) + 4.0 / 29.0)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


@functools.lru_cache(maxsize=None)
def ember_lut(n: int = 256) -> np.ndarray:
    """The colour map as a uint8 ``(n, 3)`` sRGB table, entry 0 = smallest disparity."""
    t = np.linspace(0.0, 1.0, n)
    lightness = 10.0 + 86.0 * t
    hue = np.deg2rad(300.0 + 155.0 * t)  # 300° → 455° (= 95°): violet, red, orange, yellow
    chroma = 25.0 + 55.0 * np.sin(np.pi * np.clip(t * 1.15, 0, 1)) ** 0.8  # bump, low at both ends
    lo, hi = np.zeros(n), np.ones(n)  # bisect the largest chroma factor that stays in gamut
    for _ in range(40):
        mid = (lo + hi) / 2
        c = chroma * mid
        lin = lab_to_linear_rgb(np.stack([lightness, c * np.cos(hue), c * np.sin(hue)], -1))
        ok = np.all((lin >= 0.0) & (lin <= 1.0), axis=-1)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    c = chroma * lo
    lin = lab_to_linear_rgb(np.stack([lightness, c * np.cos(hue), c * np.sin(hue)], -1))
    return np.rint(linear_to_srgb(lin) * 255.0).astype(np.uint8)


def auto_vmax(disp: np.ndarray) -> float:
    """Default upper end of the colour range: the largest valid disparity (1.0 if there is none)."""
    d = np.asarray(disp)
    valid = np.isfinite(d) & (d > 0)
    return float(d.max(where=valid, initial=-np.inf)) if valid.any() else 1.0


def colorize(disp: np.ndarray, vmax: float | None = None, vmin: float = 0.0) -> tuple[np.ndarray, float]:
    """Colour a disparity map.

    Args:
        disp: ``(H, W)`` disparity in px; values ``<= 0`` or not finite are invalid (drawn black).
        vmax: disparity mapped to the brightest colour; ``None`` = :func:`auto_vmax`.
        vmin: disparity mapped to the darkest colour.

    Returns:
        ``(rgb, vmax)``: uint8 ``(H, W, 3)`` image and the ``vmax`` that was used.
    """
    disp = np.asarray(disp)
    if disp.ndim != 2:
        raise ValueError(f"colorize expects (H, W), got {disp.shape}")
    if vmax is None:
        vmax = auto_vmax(disp)
    if not np.isfinite(vmax) or vmax <= vmin:
        raise ValueError(f"colour range needs vmax > vmin, got vmin={vmin}, vmax={vmax}")
    lut = ember_lut()
    rgb = np.empty((*disp.shape, 3), np.uint8)
    for y0 in range(0, disp.shape[0], 256):  # by row blocks: bounded scratch memory on huge maps
        d = disp[y0:y0 + 256].astype(np.float64)
        valid = np.isfinite(d) & (d > 0)
        t = np.clip((np.where(valid, d, vmin) - vmin) / (vmax - vmin), 0.0, 1.0)
        block = lut[np.rint(t * (len(lut) - 1)).astype(np.intp)]
        block[~valid] = 0
        rgb[y0:y0 + 256] = block
    return rgb, float(vmax)
