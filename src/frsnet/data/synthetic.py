"""Procedural stereo pairs with exact dense ground truth, generated on the fly.

Two modes (see docs/synthetic.md):

* ``layers``: a scene of planar textured patches (ellipses, star polygons, thin bars, rectangles;
  fronto-parallel and slanted, ``d = a*x + b*y + c`` in left-image pixels) rendered into both views
  with a z-buffer (larger disparity = nearer wins). The left view samples each layer at ``x``; the
  right view samples the same surface at ``x_l = (x_r + b*y + c) / (1 - a)``, the solution of
  ``x_r = x_l - d(x_l, y)``, so both views see the same surface point and the ground truth is exact.
* ``photo``: a single photograph becomes the left view (Watson et al., *Learning Stereo from Single
  Images*, ECCV 2020): a random piecewise-planar disparity aligned with the photo's segments, the
  right view by forward warping each scanline with a z-buffer, disocclusions filled from the
  background side.

All arrays here are numpy: images ``(H, W, 3)`` float32 in [0, 1], disparity ``(H, W)`` float32 in
pixels of the left view (``x_r = x_l - d``). :class:`SyntheticStereoDataset` wraps them as
dataset items (docs/contracts.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import Dataset

MODES = ("layers", "photo", "mixed")
SCENES = ("driving", "indoor", "random")


def default_max_disp(width: int) -> int:
    """192 px at a 960-px-wide image (SceneFlow), proportional to the width otherwise."""
    return max(8, int(round(0.2 * width)))


# ----------------------------------------------------------------------------------------------
# small numpy helpers
# ----------------------------------------------------------------------------------------------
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


# ----------------------------------------------------------------------------------------------
# natural images shipped with scikit-image (optional)
# ----------------------------------------------------------------------------------------------
_PHOTO_NAMES = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field",
                "colorwheel", "camera", "coins", "brick", "grass", "gravel", "moon", "text", "page")
_PHOTO_CACHE: dict[str, list[np.ndarray]] = {}


def natural_images() -> list[np.ndarray]:
    """The photographs scikit-image ships, as float32 ``(H, W, 3)`` in [0, 1]; cached.

    Returns an empty list (callers fall back to procedural textures) when scikit-image or its
    data files are missing.
    """
    if "images" in _PHOTO_CACHE:
        return _PHOTO_CACHE["images"]
    images: list[np.ndarray] = []
    try:
        import skimage.data as skdata
    except ImportError:
        skdata = None
    if skdata is not None:
        for name in _PHOTO_NAMES:
            try:
                a = np.asarray(getattr(skdata, name)())
            except Exception:  # a missing data file must not break generation
                continue
            if a.ndim == 2:
                a = np.repeat(a[:, :, None], 3, axis=2)
            a = a[:, :, :3].astype(np.float32)
            a /= 255.0 if a.max() > 1.5 else 1.0
            images.append(np.ascontiguousarray(a))
    _PHOTO_CACHE["images"] = images
    return images


# ----------------------------------------------------------------------------------------------
# layered scenes
# ----------------------------------------------------------------------------------------------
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


@dataclass
class Layer:
    """A planar patch: shape in left-image coordinates, disparity plane ``a*x + b*y + c``.

    ``shape`` is ``("full",)``, ``("halfplane", y0)`` (rows ``y >= y0``),
    ``("ellipse", cx, cy, rx, ry, theta)`` or ``("polygon", xs, ys)``.
    ``bbox`` = ``(x0, x1, y0, y1)`` bounds the shape in left coordinates (may exceed the image).
    """

    shape: tuple
    bbox: tuple[float, float, float, float]
    plane: tuple[float, float, float]
    texture: Texture

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        kind = self.shape[0]
        x0, x1, y0, y1 = self.bbox
        m = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        if kind == "full":
            return m
        if kind == "halfplane":
            return m & (y >= self.shape[1])
        if kind == "ellipse":
            _, cx, cy, rx, ry, th = self.shape
            dx, dy = x - cx, y - cy
            c, s = np.cos(th), np.sin(th)
            u, v = (c * dx + s * dy) / rx, (-s * dx + c * dy) / ry
            return m & (u * u + v * v <= 1.0)
        if kind == "polygon":  # crossing-number test, vectorised over pixels, looped over edges
            _, px, py = self.shape
            inside = np.zeros(np.broadcast_shapes(x.shape, y.shape), bool)
            n = len(px)
            for i in range(n):
                xa, ya, xb, yb = px[i], py[i], px[(i + 1) % n], py[(i + 1) % n]
                if ya == yb:
                    continue
                crosses = (ya > y) != (yb > y)
                xint = xa + (y - ya) * (xb - xa) / (yb - ya)
                inside ^= crosses & (x < xint)
            return m & inside
        raise ValueError(f"unknown layer shape {kind!r}")

    def disparity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        a, b, c = (np.float32(t) for t in self.plane)
        return a * x + b * y + c

    def disp_range(self) -> tuple[float, float]:
        x0, x1, y0, y1 = self.bbox
        a, b, c = self.plane
        corners = [a * xx + b * yy + c for xx in (x0, x1) for yy in (y0, y1)]
        return min(corners), max(corners)


def render_layers(layers: list[Layer], height: int, width: int, view: str
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer the layers into one view.

    Args:
        view: ``"left"`` or ``"right"``.

    Returns:
        ``(image (H, W, 3) float32, disp (H, W) float32 — the disparity of the visible surface, in
        left-view pixels, ``-1`` where nothing is visible, layer_id (H, W) int16, -1 = none)``.
    """
    img = np.zeros((height, width, 3), np.float32)
    zbuf = np.full((height, width), -1.0, np.float32)
    ids = np.full((height, width), -1, np.int16)
    # nearest first: farther layers then fail the depth test before their texture is sampled
    order = sorted(range(len(layers)), key=lambda i: -np.mean(layers[i].disp_range()))
    for li in order:
        layer = layers[li]
        x0, x1, y0, y1 = layer.bbox
        a, b, c = layer.plane
        if view == "right":
            dmin, dmax = layer.disp_range()
            x0, x1 = x0 - dmax, x1 - dmin
        r0, r1 = max(int(np.floor(y0)), 0), min(int(np.ceil(y1)), height - 1)
        c0, c1 = max(int(np.floor(x0)), 0), min(int(np.ceil(x1)), width - 1)
        if r0 > r1 or c0 > c1:
            continue
        # broadcasting (R, 1) rows against (1, C) columns: a fronto-parallel layer in the left
        # view never materialises full coordinate grids
        ys = np.arange(r0, r1 + 1, dtype=np.float32)[:, None]
        xs = np.arange(c0, c1 + 1, dtype=np.float32)[None, :]
        # x_r = x_l - (a x_l + b y + c)  =>  x_l = (x_r + b y + c) / (1 - a)
        xl = xs if view == "left" else (xs + np.float32(b) * ys + np.float32(c)) / np.float32(1.0 - a)
        d = layer.disparity(xl, ys)
        zreg = zbuf[r0:r1 + 1, c0:c1 + 1]
        win = layer.inside(xl, ys) & (d > zreg)
        if not win.any():
            continue
        shape = win.shape
        zreg[win] = np.broadcast_to(d, shape)[win]
        ids[r0:r1 + 1, c0:c1 + 1][win] = li
        img[r0:r1 + 1, c0:c1 + 1][win] = layer.texture.sample(np.broadcast_to(xl, shape)[win],
                                                              np.broadcast_to(ys, shape)[win])
    return img, zbuf, ids


def visible_mask(disp_left: np.ndarray, ids_left: np.ndarray, ids_right: np.ndarray) -> np.ndarray:
    """Non-occluded left pixels ``(H, W)`` bool: ``x - d`` lies in the right image and both right
    pixels around it show the same layer as the left pixel (so bilinear warping is exact up to
    texture interpolation)."""
    h, w = disp_left.shape
    xr = np.arange(w, dtype=np.float32)[None, :] - disp_left
    inside = (xr >= 0) & (xr <= w - 1)
    x0 = np.clip(np.floor(xr).astype(np.int64), 0, w - 1)
    x1 = np.clip(x0 + 1, 0, w - 1)
    rows = np.arange(h)[:, None]
    same = (ids_right[rows, x0] == ids_left) & ((ids_right[rows, x1] == ids_left) | (xr == x0))
    return inside & same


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


def _random_shape(rng: np.random.Generator, cx: float, cy: float, size: float, kind: str | None = None):
    """``(shape tuple, bbox)`` of a random shape centred at ``(cx, cy)`` with extent ~``size``."""
    if kind is None:
        kind = ["ellipse", "polygon", "bar", "rect"][rng.choice(4, p=[0.3, 0.35, 0.15, 0.2])]
    if kind == "ellipse":
        rx = size * rng.uniform(0.3, 1.0)
        ry = size * rng.uniform(0.3, 1.0)
        th = rng.uniform(0, np.pi)
        r = max(rx, ry)
        return ("ellipse", cx, cy, rx, ry, th), (cx - r, cx + r, cy - r, cy + r)
    if kind == "polygon":  # star-shaped, possibly non-convex
        n = int(rng.integers(3, 10))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = size * rng.uniform(0.35, 1.0, n)
        px, py = cx + rad * np.cos(ang), cy + rad * np.sin(ang)
    else:
        if kind == "bar":  # thin structure: 1-4 px wide
            hw, hl = rng.uniform(0.6, 2.0), size * rng.uniform(0.8, 2.0)
        else:
            hw, hl = size * rng.uniform(0.2, 0.8), size * rng.uniform(0.3, 1.0)
        th = rng.uniform(0, np.pi) if rng.random() < 0.6 else (0.0 if rng.random() < 0.5 else np.pi / 2)
        c, s = np.cos(th), np.sin(th)
        lx = np.array([-hl, hl, hl, -hl])
        ly = np.array([-hw, -hw, hw, hw])
        px, py = cx + c * lx - s * ly, cy + s * lx + c * ly
    return ("polygon", px, py), (px.min(), px.max(), py.min(), py.max())


def _random_plane(rng: np.random.Generator, bbox, d_center: float, max_disp: float, slant_p: float,
                  max_slope: float = 0.25) -> tuple[float, float, float]:
    """Plane ``(a, b, c)`` through ``d_center`` at the bbox centre, kept inside ``[0, max_disp]``."""
    x0, x1, y0, y1 = bbox
    xc, yc = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    a = b = 0.0
    if rng.random() < slant_p:
        a, b = rng.uniform(-max_slope, max_slope, 2)
        # shrink the slant until the plane stays inside [0, max_disp] on the bbox
        half = 0.5 * abs(a) * (x1 - x0) + 0.5 * abs(b) * (y1 - y0)
        room = min(d_center, max_disp - d_center)
        if half > room:
            f = room / max(half, 1e-6)
            a, b = a * f, b * f
    return float(a), float(b), float(d_center - a * xc - b * yc)


def _background(rng, h, w, max_disp, photos, d_lo, d_hi) -> Layer:
    bbox = (-2.0, w + max_disp + 2.0, -2.0, h + 2.0)
    d = rng.uniform(d_lo, d_hi)
    plane = _random_plane(rng, bbox, d, max_disp, slant_p=0.7, max_slope=0.05)
    return Layer(("full",), bbox, plane, _random_texture(rng, bbox, photos))


def _objects(rng, h, w, max_disp, photos, n, d_sampler, size_range, slant_p) -> list[Layer]:
    out = []
    for _ in range(n):
        d = float(d_sampler())
        # objects may sit right of the left frame: the right view still sees them
        cx = rng.uniform(-0.05 * w, w + d)
        cy = rng.uniform(-0.05 * h, 1.05 * h)
        size = float(np.exp(rng.uniform(np.log(size_range[0]), np.log(size_range[1]))))
        shape, bbox = _random_shape(rng, cx, cy, size)
        plane = _random_plane(rng, bbox, d, max_disp, slant_p)
        out.append(Layer(shape, bbox, plane, _random_texture(rng, bbox, photos)))
    return out


def scene_random(rng, h, w, max_disp, photos) -> list[Layer]:
    layers = [_background(rng, h, w, max_disp, photos, 0.0, 0.15 * max_disp)]
    n = int(rng.integers(8, 24))
    lo = 0.1 * max_disp
    layers += _objects(rng, h, w, max_disp, photos, n, lambda: rng.uniform(lo, max_disp),
                       (0.03 * h + 2, 0.5 * h + 3), slant_p=0.5)
    return layers


def scene_indoor(rng, h, w, max_disp, photos) -> list[Layer]:
    """Middlebury-like: a wall, often a floor, many cluttered layers at mid-to-near disparity."""
    d_wall = rng.uniform(0.1, 0.35) * max_disp
    layers = [_background(rng, h, w, max_disp, photos, d_wall * 0.8, d_wall)]
    if rng.random() < 0.7:  # floor: disparity grows towards the bottom from the wall's
        y0 = rng.uniform(0.5, 0.85) * h
        slope = rng.uniform(0.3, 0.9) * (max_disp - d_wall) / max(h - y0, 1.0)
        bbox = (-2.0, w + max_disp + 2.0, y0, h + 2.0)
        plane = (0.0, float(slope), float(d_wall - slope * y0))
        layers.append(Layer(("halfplane", y0), bbox, plane, _random_texture(rng, bbox, photos)))
    n = int(rng.integers(15, 35))

    def d_sampler():  # biased to mid/near: cluttered foreground
        return d_wall + (max_disp - d_wall) * rng.beta(1.5, 1.2)

    layers += _objects(rng, h, w, max_disp, photos, n, d_sampler, (0.04 * h + 2, 0.35 * h + 3), slant_p=0.6)
    return layers


def scene_driving(rng, h, w, max_disp, photos) -> list[Layer]:
    """Sky at zero disparity, far buildings at the horizon, a ground plane whose disparity grows
    linearly towards the bottom, cars/poles/signs standing on the ground."""
    W = w + max_disp + 4.0
    y_h = rng.uniform(0.3, 0.55) * h
    full = (-2.0, W, -2.0, h + 2.0)
    sky_tex = _random_texture(rng, full, photos, kind="noise" if rng.random() < 0.7 else "flat")
    sky_tex.gain = np.array([0.7, 0.85, 1.1], np.float32) * rng.uniform(0.8, 1.1)
    layers = [Layer(("full",), full, (0.0, 0.0, 0.0), sky_tex)]
    d_bottom = rng.uniform(0.55, 0.95) * max_disp
    k = d_bottom / (h - y_h)  # ground disparity per row below the horizon

    def ground_d(y):
        return k * (y - y_h)

    gbox = (-2.0, W, y_h, h + 2.0)
    layers.append(Layer(("halfplane", y_h + 1e-3), gbox, (0.0, float(k), float(-k * y_h)),
                        _random_texture(rng, gbox, photos, kind="noise" if rng.random() < 0.6 else None)))
    # far background: buildings/trees standing on the horizon
    d_far = rng.uniform(0.005, 0.04) * max_disp
    for _ in range(int(rng.integers(3, 10))):
        bw, bh = rng.uniform(0.05, 0.3) * w, rng.uniform(0.05, 0.4) * h
        bx = rng.uniform(-0.1 * w, w + d_far)
        yb = y_h + rng.uniform(0, 3)
        px = np.array([bx, bx + bw, bx + bw, bx])
        py = np.array([yb - bh, yb - bh, yb, yb])
        bbox = (px.min(), px.max(), py.min(), py.max())
        d = d_far * rng.uniform(0.7, 1.3) + 0.01
        layers.append(Layer(("polygon", px, py), bbox, (0.0, 0.0, float(d)), _random_texture(rng, bbox, photos)))
    # objects on the ground: size proportional to disparity (perspective)
    for _ in range(int(rng.integers(4, 16))):
        yb = rng.uniform(y_h + 0.05 * (h - y_h), h * 1.1)
        d = float(min(ground_d(yb), max_disp))
        scale = d / max(d_bottom, 1e-6) * h  # image height of a "unit" object at that depth
        kind = rng.choice(["car", "pole", "sign"], p=[0.55, 0.3, 0.15])
        cx = rng.uniform(-0.05 * w, w + d)
        if kind == "car":
            ow, oh = scale * rng.uniform(0.4, 1.0), scale * rng.uniform(0.25, 0.45)
            px = np.array([cx - ow / 2, cx + ow / 2, cx + ow / 2, cx - ow / 2])
            py = np.array([yb - oh, yb - oh, yb, yb])
            shape, bbox = ("polygon", px, py), (px.min(), px.max(), py.min(), py.max())
            plane = _random_plane(rng, bbox, d, max_disp, slant_p=0.4, max_slope=0.15)
            # slant only along x (a side-facing car), constant in y
            a = plane[0]
            plane = (a, 0.0, d - a * cx)
        elif kind == "pole":
            pw, ph = max(0.8, scale * rng.uniform(0.01, 0.04)), scale * rng.uniform(0.6, 1.5)
            px = np.array([cx - pw, cx + pw, cx + pw, cx - pw])
            py = np.array([yb - ph, yb - ph, yb, yb])
            shape, bbox = ("polygon", px, py), (px.min(), px.max(), py.min(), py.max())
            plane = (0.0, 0.0, d)
        else:
            r = scale * rng.uniform(0.05, 0.12)
            cy = yb - scale * rng.uniform(0.6, 1.2)
            shape, bbox = _random_shape(rng, cx, cy, r, kind="ellipse" if rng.random() < 0.5 else "polygon")
            plane = (0.0, 0.0, d)
        layers.append(Layer(shape, bbox, tuple(float(p) for p in plane), _random_texture(rng, bbox, photos)))
    return layers


_SCENES = {"random": scene_random, "indoor": scene_indoor, "driving": scene_driving}


# ----------------------------------------------------------------------------------------------
# photometric differences
# ----------------------------------------------------------------------------------------------
def photometric(rng: np.random.Generator, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent per-view gain/bias/gamma, Gaussian noise and (sometimes) slight blur."""
    out = []
    for img in (left, right):
        gain = rng.uniform(0.8, 1.2) * rng.uniform(0.95, 1.05, 3)
        bias = rng.uniform(-0.05, 0.05)
        img = np.clip(img * gain.astype(np.float32) + bias, 0, 1) ** np.float32(rng.uniform(0.85, 1.15))
        if rng.random() < 0.3:
            img = _box_blur(img, 1) * 0.5 + img * 0.5
        # uniform noise with the variance of N(0, sigma^2): cheaper to draw than Gaussian noise
        sigma = rng.uniform(0.0, 0.02)
        img = img + (rng.random(img.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(sigma * 12 ** 0.5)
        out.append(np.clip(img, 0, 1).astype(np.float32))
    return out[0], out[1]


# ----------------------------------------------------------------------------------------------
# public generators
# ----------------------------------------------------------------------------------------------
@dataclass
class StereoSample:
    """One synthetic pair (numpy): ``left``/``right`` ``(H, W, 3)`` float32 in [0, 1]; ``disp``
    ``(H, W)`` float32 left-view disparity in px (dense, all defined); ``noc`` ``(H, W)`` bool,
    True where the left pixel is visible in the right view."""

    left: np.ndarray
    right: np.ndarray
    disp: np.ndarray
    noc: np.ndarray


def generate_layers(rng: np.random.Generator, height: int, width: int, max_disp: float | None = None,
                    scene: str = "random", photometric_noise: bool = True,
                    use_photos: bool = True) -> StereoSample:
    """A layered scene (``scene`` in ``driving|indoor|random``) rendered into both views."""
    if scene not in _SCENES:
        raise ValueError(f"unknown scene {scene!r}; choose one of {SCENES}")
    if height < 4 or width < 4:
        raise ValueError(f"image size must be at least 4x4, got {height}x{width}")
    max_disp = float(default_max_disp(width) if max_disp is None else max_disp)
    if max_disp <= 0:
        raise ValueError(f"max_disp must be > 0, got {max_disp}")
    photos = natural_images() if use_photos else []
    layers = _SCENES[scene](rng, height, width, max_disp, photos)
    left, disp, ids_l = render_layers(layers, height, width, "left")
    right, _, ids_r = render_layers(layers, height, width, "right")
    noc = visible_mask(disp, ids_l, ids_r)
    disp = np.clip(disp, 0.0, max_disp)  # guards float rounding only: planes are built inside
    if photometric_noise:
        left, right = photometric(rng, left, right)
    return StereoSample(np.clip(left, 0, 1), np.clip(right, 0, 1), disp.astype(np.float32), noc)


def _segments(img: np.ndarray, rng: np.random.Generator, n_segments: int) -> np.ndarray:
    """Colour-aware segments ``(H, W)`` int (a cheap numpy stand-in for SLIC): random Voronoi
    cells (computed at 1/4 resolution) intersected with a colour quantisation of the blurred
    photo to a small palette drawn from its own pixels, so segment borders follow colour edges."""
    h, w = img.shape[:2]
    hs, ws = max(1, h // 4), max(1, w // 4)
    seeds = rng.random((n_segments, 2)) * [hs, ws]
    gy, gx = np.mgrid[0:hs, 0:ws].astype(np.float32)
    d2 = (gy[None] - seeds[:, 0, None, None].astype(np.float32)) ** 2 + \
         (gx[None] - seeds[:, 1, None, None].astype(np.float32)) ** 2
    cells = np.argmin(d2, axis=0)
    cells = cells[np.minimum(np.arange(h) * hs // h, hs - 1)][:, np.minimum(np.arange(w) * ws // w, ws - 1)]
    k = int(rng.integers(2, 5))
    blur = _box_blur(img, 4)  # quantise the coarse colour, not fine texture
    palette = blur.reshape(-1, 3)[rng.integers(0, h * w, k)]
    dist = ((blur[:, :, None, :] - palette[None, None]) ** 2).sum(-1)
    colour = np.argmin(dist, axis=2)
    _, lab = np.unique(cells * k + colour, return_inverse=True)
    return lab.reshape(h, w)


def generate_photo(rng: np.random.Generator, height: int, width: int, max_disp: float | None = None,
                   photometric_noise: bool = True, image: np.ndarray | None = None) -> StereoSample:
    """A pair from one photograph (Watson et al. 2020) with a random piecewise-planar disparity.

    The disparity is a smooth global plane (often growing towards the bottom) plus a random plane
    per superpixel, so depth edges follow the photo's own colour edges. The right view is the
    forward warp of each scanline: consecutive left pixels of one segment span a linear piece that
    is rasterised at integer right positions with a z-buffer (nearer wins); holes (disocclusions
    and the border the left view never saw) are filled from the background side of each hole.
    """
    if height < 4 or width < 4:
        raise ValueError(f"image size must be at least 4x4, got {height}x{width}")
    max_disp = float(default_max_disp(width) if max_disp is None else max_disp)
    if image is None:
        photos = natural_images()
        if photos:
            src = photos[rng.integers(len(photos))]
        else:
            src = value_noise(rng, height, width, 3, base_cell=16.0, octaves=5)
    else:
        src = np.asarray(image, np.float32)
    sh, sw = src.shape[:2]
    # random crop with random scale, resized to (height, width)
    s = rng.uniform(0.5, 1.0) * min(sh / height, sw / width)
    ch, cw = max(2, int(height * s)), max(2, int(width * s))
    y0, x0 = rng.integers(0, sh - ch + 1), rng.integers(0, sw - cw + 1)
    left = _resize(src[y0:y0 + ch, x0:x0 + cw], height, width)
    if rng.random() < 0.5:
        left = left[:, ::-1].copy()  # a mirrored photo is still a photo (the pair is built after)

    lab = _segments(left, rng, int(rng.integers(8, 40)))
    nseg = int(lab.max()) + 1
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    # global plane: disparity grows towards the bottom (ground-like) with prob. 0.6
    g_lo = rng.uniform(0.0, 0.3) * max_disp
    g_hi = rng.uniform(0.4, 0.9) * max_disp
    grad_y = (g_hi - g_lo) / height if rng.random() < 0.6 else 0.0
    base = g_lo + grad_y * ys
    # per-segment planes: the global plane plus, for some segments, an offset (a depth
    # discontinuity along the segment's colour edges) and a small extra slant
    cnt = np.bincount(lab.ravel(), minlength=nseg).astype(np.float32)
    big = cnt > 0.005 * height * width  # small fragments stay on the global plane (no speckle)
    off = rng.uniform(-0.15, 0.3, nseg) * max_disp * (rng.random(nseg) < 0.4) * big
    sa = rng.uniform(-0.05, 0.05, nseg) * (rng.random(nseg) < 0.5) * big
    sb = rng.uniform(-0.05, 0.05, nseg) * (rng.random(nseg) < 0.5) * big
    mx = np.bincount(lab.ravel(), xs.ravel(), nseg) / np.maximum(cnt, 1)
    my = np.bincount(lab.ravel(), ys.ravel(), nseg) / np.maximum(cnt, 1)
    disp = base + off[lab] + sa[lab] * (xs - mx[lab]) + sb[lab] * (ys - my[lab])
    disp = np.clip(disp, 0.0, max_disp).astype(np.float32)
    right, owner = forward_warp(left, disp, lab, fill_texture=noise_bank()[rng.integers(len(noise_bank()))],
                                fill_rng=rng)
    noc = visible_mask(disp, lab, owner)
    if photometric_noise:
        left, right = photometric(rng, left, right)
    return StereoSample(left, right, disp, noc)


def forward_warp(left: np.ndarray, disp: np.ndarray, labels: np.ndarray,
                 fill_texture: np.ndarray | None = None, fill_rng: np.random.Generator | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Render the right view from the left view and its disparity by scanline forward warping.

    Each pair of horizontally adjacent left pixels of the same segment (the same surface) spans a
    linear piece ``[x - d(x), x + 1 - d(x + 1)]`` in the right view; every integer right position
    inside it receives the linearly interpolated colour and disparity; a z-buffer keeps the
    largest disparity (nearest). Positions no piece covers are holes, filled from the hole's
    background side (the neighbour with smaller disparity), replicated along the row, plus the
    zero-mean detail of ``fill_texture`` (if given) so the holes are not flat streaks.

    Args:
        left: ``(H, W, 3)``; disp: ``(H, W)`` px; labels: ``(H, W)`` int segment ids.

    Returns:
        ``(right (H, W, 3) float32, owner (H, W) int)``: the segment label each right pixel was
        rendered from, ``-1`` at filled holes.
    """
    h, w = disp.shape
    # flat (row-major) indices throughout: np.take is much faster than 2-D fancy indexing
    dflat = disp.reshape(-1).astype(np.float32)
    xr = (np.arange(w, dtype=np.float32)[None, :] - disp).reshape(-1)  # right positions of left px
    same = np.zeros((h, w), bool)  # x and x+1 belong to one segment (one surface)
    same[:, :-1] = labels[:, 1:] == labels[:, :-1]
    fa = np.arange(h * w)
    fb = fa + same.reshape(-1)  # piece end: the next pixel, or the pixel itself (zero length)
    row_base = (fa // w) * w
    pa, pb = xr, np.take(xr, fb)
    lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
    span = int(np.ceil((hi - lo).max())) + 1
    start = np.ceil(lo).astype(np.int64)
    length = pb - pa
    inv_len = np.where(np.abs(length) > 1e-6, 1.0 / np.where(length == 0, 1, length), 0.0).astype(np.float32)
    keys, vals_d, src_a, src_b, ts = [], [], [], [], []
    for k in range(span + 1):
        xi = start + k
        ok = np.nonzero((xi <= hi + 1e-4) & (xi >= 0) & (xi <= w - 1))[0]
        if ok.size == 0:
            continue
        xk = np.take(xi, ok)
        t = np.clip((xk - np.take(pa, ok)) * np.take(inv_len, ok), 0, 1).astype(np.float32)
        a_, b_ = np.take(fa, ok), np.take(fb, ok)
        keys.append(np.take(row_base, ok) + xk)
        vals_d.append(np.take(dflat, a_) * (1 - t) + np.take(dflat, b_) * t)
        src_a.append(a_)
        src_b.append(b_)
        ts.append(t)
    right = np.zeros((h * w, 3), np.float32)
    zb = np.full(h * w, -1.0, np.float32)
    owner = np.full(h * w, -1, labels.dtype)
    if keys:
        key, vd = np.concatenate(keys), np.concatenate(vals_d)
        sa, sb, ts = np.concatenate(src_a), np.concatenate(src_b), np.concatenate(ts)
        order = np.lexsort((vd, key))  # by key, then disparity ascending: the last per key wins
        key_s = key[order]
        last = np.ones(key_s.size, bool)
        last[:-1] = key_s[1:] != key_s[:-1]
        sel = order[last]
        kk, a_, b_ = key[sel], sa[sel], sb[sel]
        t = ts[sel][:, None]
        lflat = left.reshape(-1, 3)
        right[kk] = np.take(lflat, a_, axis=0) * (1 - t) + np.take(lflat, b_, axis=0) * t
        zb[kk] = vd[sel]
        owner[kk] = np.take(labels.reshape(-1), a_)
    right, zb, owner = right.reshape(h, w, 3), zb.reshape(h, w), owner.reshape(h, w)
    covered = zb >= 0
    # hole filling: for each hole pixel take the nearer-in-x covered neighbour whose disparity is
    # smaller (background), found by running index scans to the left and right
    idx = np.where(covered, np.arange(w)[None, :], -1)
    left_idx = np.maximum.accumulate(idx, axis=1)
    idx_r = np.where(covered, np.arange(w)[None, :], w)
    right_idx = np.minimum.accumulate(idx_r[:, ::-1], axis=1)[:, ::-1]
    rr = np.arange(h)[:, None].repeat(w, 1)
    has_l, has_r = left_idx >= 0, right_idx < w
    dl = np.where(has_l, zb[rr, np.clip(left_idx, 0, w - 1)], np.inf)
    dr = np.where(has_r, zb[rr, np.clip(right_idx, 0, w - 1)], np.inf)
    use_l = dl <= dr
    src_x = np.where(use_l, left_idx, right_idx)
    hole = ~covered & (has_l | has_r)
    fill = right[rr[hole], src_x[hole]]
    if fill_texture is not None and hole.any():
        frng = fill_rng if fill_rng is not None else np.random.default_rng(0)
        hy, hx = np.nonzero(hole)
        ox, oy = frng.uniform(0, 1000, 2)
        detail = _bilinear(fill_texture, hx.astype(np.float32) + np.float32(ox),
                           hy.astype(np.float32) + np.float32(oy), mirror=True).mean(axis=1, keepdims=True)
        fill = fill + (detail - detail.mean(axis=0)) * np.float32(frng.uniform(0.2, 0.6))
    right[hole] = np.clip(fill, 0, 1)
    return right, owner


def generate(rng: np.random.Generator, height: int, width: int, mode: str = "layers",
             max_disp: float | None = None, scene: str | None = None, photometric_noise: bool = True
             ) -> StereoSample:
    """One pair: ``mode`` in ``layers|photo|mixed`` (mixed: 70 % layers, 30 % photo); ``scene``
    (layers only) in ``driving|indoor|random`` or ``None`` for a random choice."""
    if mode not in MODES:
        raise ValueError(f"unknown synthetic mode {mode!r}; choose one of {MODES}")
    if mode == "mixed":
        mode = "layers" if rng.random() < 0.7 else "photo"
    if mode == "photo":
        return generate_photo(rng, height, width, max_disp, photometric_noise)
    if scene is None:
        scene = SCENES[rng.integers(len(SCENES))]
    return generate_layers(rng, height, width, max_disp, scene, photometric_noise)


def _parse_max_disp(max_disp, width: int) -> tuple[float, tuple[float, float] | None]:
    """``max_disp`` as given to the dataset -> ``(upper bound px, (lo, hi) or None)``.

    A number fixes every pair's range to ``[0, max_disp]``; a pair ``[lo, hi]`` draws each pair's own
    maximum uniformly from ``[lo, hi]`` px, so one run covers small and large disparity ranges (real
    scenes: KITTI/Middlebury reach 120-230 px at full size, ETH3D stays under 20 px).
    """
    if max_disp is None:
        return float(default_max_disp(width)), None
    if isinstance(max_disp, (list, tuple)):
        if len(max_disp) != 2:
            raise ValueError(f"max_disp range must be [lo, hi], got {list(max_disp)}")
        lo, hi = float(max_disp[0]), float(max_disp[1])
        if not 0 < lo <= hi:
            raise ValueError(f"max_disp range needs 0 < lo <= hi, got [{lo}, {hi}]")
        return hi, (lo, hi)
    if float(max_disp) <= 0:
        raise ValueError(f"max_disp must be > 0, got {max_disp}")
    return float(max_disp), None


class SyntheticStereoDataset(Dataset):
    """On-the-fly synthetic pairs; item ``i`` is a pure function of ``(seed, i)``.

    Items (docs/contracts.md): ``left``/``right`` float32 ``(3, H, W)`` in [0, 1]; ``disp``
    float32 ``(1, H, W)`` px, dense; ``valid`` bool ``(1, H, W)`` all True (every pixel has a
    defined disparity, zero-disparity sky included); ``disp_noc``/``valid_noc``: the same
    restricted to left pixels visible in the right view; ``name``: ``"synthetic/<seed>/<i>"``.
    """

    def __init__(self, size: tuple[int, int] = (256, 512), length: int = 10000, seed: int = 0,
                 mode: str = "layers", max_disp: float | None = None, scene: str | None = None,
                 photometric: bool = True):
        if mode not in MODES:
            raise ValueError(f"unknown synthetic mode {mode!r}; choose one of {MODES}")
        if scene is not None and scene not in SCENES:
            raise ValueError(f"unknown scene {scene!r}; choose one of {SCENES}")
        h, w = int(size[0]), int(size[1])
        if h < 4 or w < 4:
            raise ValueError(f"size must be at least (4, 4), got {size}")
        if length < 1:
            raise ValueError(f"length must be >= 1, got {length}")
        self.size, self.length, self.seed, self.mode = (h, w), int(length), int(seed), mode
        self.max_disp, self.max_disp_range = _parse_max_disp(max_disp, w)
        self.scene, self.photometric = scene, photometric

    def __len__(self) -> int:
        return self.length

    def sample(self, index: int) -> StereoSample:
        if not 0 <= index < self.length:
            raise IndexError(index)
        max_disp = self.max_disp
        if self.max_disp_range is not None:  # own stream: the scene draws stay those of (seed, index)
            lo, hi = self.max_disp_range
            max_disp = float(np.random.default_rng([self.seed, int(index), 1]).uniform(lo, hi))
        rng = np.random.default_rng([self.seed, int(index)])
        return generate(rng, *self.size, mode=self.mode, max_disp=max_disp, scene=self.scene,
                        photometric_noise=self.photometric)

    def __getitem__(self, index: int) -> dict:
        s = self.sample(index)
        disp = torch.from_numpy(s.disp)[None]
        noc = torch.from_numpy(s.noc)[None]
        return {
            "left": torch.from_numpy(np.ascontiguousarray(s.left.transpose(2, 0, 1))),
            "right": torch.from_numpy(np.ascontiguousarray(s.right.transpose(2, 0, 1))),
            "disp": disp,
            "valid": torch.ones_like(noc),
            "disp_noc": disp * noc,
            "valid_noc": noc,
            "name": f"synthetic/{self.seed}/{index}",
        }
