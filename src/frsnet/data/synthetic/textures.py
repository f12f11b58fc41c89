"""Texture sampling and procedural textures for the synthetic generator.

A :class:`Texture` is a function ``T(x_l, y)`` of left-image coordinates: an image ``(h, w, 3)``
float32 in [0, 1] sampled bilinearly (mirrored outside) through an affine map, then colour-mixed.
Layers (``scenes.py``) draw theirs with :func:`_random_texture`: multi-octave value noise from a
cached bank, soft stripes/checkerboards, flat colour, or a crop of a photograph (``photos.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray, mirror: bool = False) -> np.ndarray:
    """Sample ``img`` ``(h, w, C)`` at float coordinates ``u`` (column), ``v`` (row), any shape.

    Outside the image coordinates are clamped (edge replicate) or, with ``mirror``, reflected
    (a seamless infinite texture). Returns ``u.shape + (C,)`` float32.
    """
    h, w, ch = img.shape
    if h == 1 and w == 1:
        return np.broadcast_to(img[0, 0], u.shape + (ch,)).astype(np.float32)
    u = np.asarray(u, np.float32)
    v = np.asarray(v, np.float32)
    if mirror:  # reflect into [0, n-1] with period 2(n-1)
        if w > 1:
            pu = np.float32(2 * (w - 1))
            u = (w - 1) - np.abs(u - pu * np.floor(u / pu) - (w - 1))
        if h > 1:
            pv = np.float32(2 * (h - 1))
            v = (h - 1) - np.abs(v - pv * np.floor(v / pv) - (h - 1))
    u = np.clip(u, 0, w - 1)
    v = np.clip(v, 0, h - 1)
    u0 = np.minimum(u.astype(np.int32), max(w - 2, 0))
    v0 = np.minimum(v.astype(np.int32), max(h - 2, 0))
    fu = (u - u0.astype(np.float32))[..., None]  # int32 - float32 would promote to float64
    fv = (v - v0.astype(np.float32))[..., None]
    flat = img.reshape(h * w, ch)
    i00 = v0 * w + u0
    du = 1 if w > 1 else 0
    dv = w if h > 1 else 0
    # np.take is several times faster than fancy indexing for row gathers
    p00 = np.take(flat, i00, axis=0)
    p01 = np.take(flat, i00 + du, axis=0)
    p10 = np.take(flat, i00 + dv, axis=0)
    p11 = np.take(flat, i00 + (dv + du), axis=0)
    top = p00 + (p01 - p00) * fu
    bot = p10 + (p11 - p10) * fu
    return (top + (bot - top) * fv).astype(np.float32, copy=False)


def _resize(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Bilinear resize of ``(H, W, C)`` to ``(h, w, C)`` (pixel centres aligned)."""
    H, W = img.shape[:2]
    ys = (np.arange(h, dtype=np.float32) + 0.5) * (H / h) - 0.5
    xs = (np.arange(w, dtype=np.float32) + 0.5) * (W / w) - 0.5
    return _bilinear(img, xs[None, :].repeat(h, 0), ys[:, None].repeat(w, 1))


def value_noise(rng: np.random.Generator, h: int, w: int, channels: int = 3,
                base_cell: float = 32.0, octaves: int = 4, persistence: float = 0.5) -> np.ndarray:
    """Multi-octave value noise ``(h, w, channels)`` in [0, 1]: random lattices upsampled bilinearly."""
    out = np.zeros((h, w, channels), np.float32)
    amp, total, cell = 1.0, 0.0, max(base_cell, 2.0)
    for _ in range(octaves):
        gh, gw = int(np.ceil(h / cell)) + 2, int(np.ceil(w / cell)) + 2
        grid = rng.random((gh, gw, channels), dtype=np.float32)
        ys = np.arange(h, dtype=np.float32) / cell
        xs = np.arange(w, dtype=np.float32) / cell
        out += amp * _bilinear(grid, xs[None, :].repeat(h, 0), ys[:, None].repeat(w, 1))
        total += amp
        amp *= persistence
        cell /= 2.0
        if cell < 1.0:
            break
    out /= total
    # stretch contrast: averaged octaves cluster around 0.5
    lo, hi = out.min(), out.max()
    return (out - lo) / max(hi - lo, 1e-6)


def _box_blur(img: np.ndarray, radius: int) -> np.ndarray:
    """Separable box blur of ``(H, W, C)`` with edge replicate."""
    if radius <= 0:
        return img
    k = 2 * radius + 1
    p = np.pad(img, ((radius, radius), (radius, radius), (0, 0)), mode="edge")
    c = np.cumsum(p, axis=0, dtype=np.float32)
    c = np.concatenate([np.zeros_like(c[:1]), c], 0)
    p = (c[k:] - c[:-k]) / k
    c = np.cumsum(p, axis=1, dtype=np.float32)
    c = np.concatenate([np.zeros_like(c[:, :1]), c], 1)
    return (c[:, k:] - c[:, :-k]) / k



@dataclass
class Texture:
    """A texture function ``T(x_l, y)``: ``image`` ``(h, w, 3)`` sampled bilinearly at
    ``affine @ [x_l, y, 1]`` (mirrored outside), then colour-mixed: ``rgb @ color + bias``."""

    image: np.ndarray
    affine: np.ndarray = field(default_factory=lambda: np.array([[1.0, 0, 0], [0, 1.0, 0]], np.float32))
    color: np.ndarray | None = None  # (3, 3) float32
    bias: float = 0.0

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        a = [float(t) for t in np.asarray(self.affine).ravel()]  # python floats keep float32 math
        u = a[0] * x + a[1] * y + a[2]
        v = a[3] * x + a[4] * y + a[5]
        out = _bilinear(self.image, u, v, mirror=True)
        if self.color is not None:  # out @ color, written out: numpy's (N, 3) @ (3, 3) is slow
            m = self.color
            out = out[:, 0:1] * m[0] + out[:, 1:2] * m[1] + out[:, 2:3] * m[2]
            if self.bias:
                out += np.float32(self.bias)
        return out



_NOISE_BANK: list[np.ndarray] = []


def noise_bank() -> list[np.ndarray]:
    """Six cached value-noise textures ``(384, 384, 3)`` from a fixed seed, one per base cell size
    (3 ... 96 px). Layers sample them through a random affine map and colour mix, which costs a
    lookup per pixel instead of synthesising fresh noise for every layer."""
    if not _NOISE_BANK:
        rng = np.random.default_rng(20210)
        for cell in (3, 6, 12, 24, 48, 96):
            _NOISE_BANK.append(value_noise(rng, 384, 384, 3, base_cell=cell, octaves=5))
    return _NOISE_BANK


def _colour_mix(rng: np.random.Generator) -> np.ndarray:
    """A random ``(3, 3)`` colour matrix: a blend of identity, a tinted grey and per-channel gain."""
    tint = rng.uniform(0.2, 1.2, 3)
    mix = rng.uniform(0.0, 0.8)
    m = (1 - mix) * np.eye(3) + mix * np.full((3, 3), 1.0 / 3) * tint[None, :]
    return (m * rng.uniform(0.7, 1.2, 3)[None, :]).astype(np.float32)


def _random_affine(rng: np.random.Generator, x0: float, y0: float, scale: float, tex_w: int, tex_h: int
                   ) -> np.ndarray:
    """Image px -> texture px: rotate by a random angle, scale, random offset."""
    th = rng.uniform(-np.pi, np.pi)
    cs, sn = scale * np.cos(th), scale * np.sin(th)
    ox, oy = rng.uniform(0, tex_w), rng.uniform(0, tex_h)
    return np.array([[cs, -sn, ox - cs * x0 + sn * y0], [sn, cs, oy - sn * x0 - cs * y0]], np.float32)


def _random_texture(rng: np.random.Generator, bbox, photos: list[np.ndarray], kind: str | None = None
                    ) -> Texture:
    """A random texture for a layer whose shape lies in ``bbox`` (left coordinates): multi-octave
    noise, stripes/checker (repetitive), flat colour (textureless) or a natural-photo crop."""
    x0, x1, y0, y1 = bbox
    if kind is None:
        kinds = ["noise", "stripes", "checker", "flat", "photo"]
        p = np.array([0.35, 0.1, 0.08, 0.07, 0.4])
        if not photos:
            p[4] = 0.0
        kind = kinds[rng.choice(5, p=p / p.sum())]
    if kind == "photo" and not photos:
        kind = "noise"
    if kind == "flat":
        return Texture(rng.random((1, 1, 3), dtype=np.float32))
    if kind == "photo":
        src = photos[rng.integers(len(photos))]
        s = float(np.exp(rng.uniform(np.log(0.4), np.log(1.5))))  # source px per image px
        aff = _random_affine(rng, x0, y0, s, src.shape[1], src.shape[0])
        return Texture(src, aff, _colour_mix(rng) if rng.random() < 0.5 else None)
    if kind == "noise":
        bank = noise_bank()
        tex = bank[rng.integers(len(bank))]
        s = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
        return Texture(tex, _random_affine(rng, x0, y0, s, tex.shape[1], tex.shape[0]), _colour_mix(rng),
                       float(rng.uniform(-0.15, 0.15)))
    # repetitive patterns: half a period rasterised, mirrored into an infinite pattern; the tanh
    # soft square wave keeps edges band-limited so bilinear sampling in both views agrees
    n = 64
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32) / (n - 1)  # one mirrored period in texture px
    if kind == "stripes":
        t = np.cos(np.pi * xx) * np.ones_like(yy)
    else:  # checker
        t = np.cos(np.pi * xx) * np.cos(np.pi * yy)
    t = 0.5 + 0.5 * np.tanh(3.0 * t)
    c1, c2 = rng.random(3, dtype=np.float32), rng.random(3, dtype=np.float32)
    tex = (c1 * t[..., None] + c2 * (1 - t[..., None])).astype(np.float32)
    period = float(np.exp(rng.uniform(np.log(3), np.log(40))))  # image px per full period
    # mirroring a half period [0, n-1] gives a full period of 2(n-1) texture px
    aff = _random_affine(rng, x0, y0, 2 * (n - 1) / period, n, n)
    return Texture(tex, aff)
