"""Layered scenes: planar textured patches rendered into both views with a z-buffer.

A scene is a list of :class:`Layer` s (a shape in left-image coordinates, a disparity plane
``d = a*x + b*y + c`` and a :class:`~.textures.Texture`). The left view samples each layer at ``x``;
the right view samples the same surface at ``x_l = (x_r + b*y + c) / (1 - a)``, the solution of
``x_r = x_l - d(x_l, y)``, so both views see the same surface point and the ground truth is exact.
Scene types: ``driving``, ``indoor``, ``random`` (docs/synthetic.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .photos import natural_images
from .sample import RenderedPair, StereoSample, default_max_disp, finish, visible_mask
from .textures import Texture, _random_texture

SCENES = ("driving", "indoor", "random")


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


def generate_layers(rng: np.random.Generator, height: int, width: int, max_disp: float | None = None,
                    scene: str = "random", photometric_noise: bool = True,
                    use_photos: bool = True, photos: list[np.ndarray] | None = None, camera=None) -> StereoSample:
    """A layered scene (``scene`` in ``driving|indoor|random``) rendered into both views.

    ``photos``: the photographs photo textures crop (``None``: :func:`~.photos.natural_images`);
    ``camera``: a :class:`~.camera.Camera` (``None``: no camera effects, the pair as it always was).
    """
    if scene not in _SCENES:
        raise ValueError(f"unknown scene {scene!r}; choose one of {SCENES}")
    if height < 4 or width < 4:
        raise ValueError(f"image size must be at least 4x4, got {height}x{width}")
    max_disp = float(default_max_disp(width) if max_disp is None else max_disp)
    if max_disp <= 0:
        raise ValueError(f"max_disp must be > 0, got {max_disp}")
    photos = (natural_images() if photos is None else photos) if use_photos else []
    # a stretching camera renders a differently sized source that it resamples to (height, width)
    h, w, md = (height, width, max_disp) if camera is None else camera.source_size(height, width, max_disp)
    layers = _SCENES[scene](rng, h, w, md, photos)
    left, disp, ids_l = render_layers(layers, h, w, "left")
    right, _, ids_r = render_layers(layers, h, w, "right")
    noc = visible_mask(disp, ids_l, ids_r)
    disp = np.clip(disp, 0.0, md)  # guards float rounding only: planes are built inside
    return finish(rng, RenderedPair(left, right, disp, noc, ids_l, ids_r), photometric_noise, camera,
                  (height, width), clip=True)
