"""Camera realism: effects a real stereo rig adds to a rendered pair, each a switch with a probability.

:class:`Camera` holds one pair's effects. Each effect has its own random stream
``default_rng([*key, 0xCA3E, k])`` (``key`` = ``[seed, index]`` in the dataset), so whether one
effect is on and what it draws never depends on the others, nor on the scene's own draws.
Effects, in the order they are applied (:func:`~.sample.finish`):

* scene (on the rendered pair, using the surface each pixel shows):
  ``textureless`` — one large surface painted a near-constant colour (a vertical shading only, so
  both views still agree); ``reflective`` — one surface turned into a partial mirror: the mirrored
  scene (the left view flipped upside down) at its own, farther virtual disparity, so its
  appearance moves differently from the surface between the views; ``specular`` — bright blobs
  on a surface, displaced by 2-12 px in the right view from where the surface point lands;
  ``occluders`` — 1-3 textured patches in the right view only (dirt, a close object the left
  camera misses), the left pixels they hide leave ``noc``.
* geometry: ``stretch`` — render a source of another size and resample it: scale ``s`` in
  [0.8, 1.25] (both axes) times a horizontal stretch in [0.9, 1.1], so ``fx = s * t``, ``fy = s``;
  the disparity is multiplied by ``fx`` (exact: bilinear within one surface, nearest at surface
  edges); the source is rendered at ``max_disp / fx``, so the range still holds.
  ``misalign`` — the right view shifted vertically by 0.1-0.5 px (imperfect rectification); the
  ground truth stays, so this effect alone breaks the exact warp consistency of the pair.
* optics: ``defocus`` (a disk blur of radius 0.6-2.5 px, slightly different per view),
  ``motion_blur`` (a line of 1.5-8 px, one direction for the rig, lengths per view within 10 %),
  ``vignetting`` (radial fall-off, the corners at 50-90 % brightness, centre and strength per view),
  ``exposure`` (the right view 0.1-0.6 EV brighter or darker in linear light, saturating, and
  a white-balance gain of up to 8 % on red and blue per view).
* encoding: ``jpeg`` (each view compressed at its own quality 40-95).

``camera=`` accepts ``"none"``, ``"default"`` (:data:`DEFAULT_CAMERA`) or a dict ``{effect: p}``
(effects left out are off). Images stay in [0, 1].
"""
from __future__ import annotations

import io

import numpy as np

from .sample import RenderedPair
from .scenes import Layer, _random_shape
from .textures import _bilinear, _random_texture

EFFECTS = ("stretch", "textureless", "reflective", "specular", "occluders", "misalign", "defocus",
           "motion_blur", "vignetting", "exposure", "jpeg")
# probabilities of camera="default": common nuisances often, strong ones rarely
DEFAULT_CAMERA = {"stretch": 0.3, "textureless": 0.15, "reflective": 0.1, "specular": 0.2, "occluders": 0.1,
                  "misalign": 0.2, "defocus": 0.15, "motion_blur": 0.1, "vignetting": 0.3, "exposure": 0.4,
                  "jpeg": 0.3}


def parse_camera(camera) -> dict[str, float] | None:
    """``"none"``/``None``/``{}`` -> ``None`` (no camera); ``"default"`` -> :data:`DEFAULT_CAMERA`;
    a dict ``{effect: probability}`` is checked (known effects, probabilities in [0, 1])."""
    if camera is None or camera == "none":
        return None
    if camera == "default":
        return dict(DEFAULT_CAMERA)
    if not isinstance(camera, dict):
        raise ValueError(f"camera must be 'none', 'default' or a dict of probabilities, got {camera!r}")
    bad = sorted(set(camera) - set(EFFECTS))
    if bad:
        raise ValueError(f"unknown camera effect(s) {bad}; choose from {EFFECTS}")
    probs = {k: float(v) for k, v in camera.items()}
    for k, v in probs.items():
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"camera effect {k!r}: probability must be in [0, 1], got {v}")
    return probs if any(probs.values()) else None


class Camera:
    """The camera effects of one pair: ``probs`` from :func:`parse_camera`, ``key`` a list of ints."""

    def __init__(self, probs: dict[str, float], key):
        key = [int(k) for k in (key if isinstance(key, (list, tuple)) else [key])]
        self.rng, self.on = {}, {}
        for k, name in enumerate(EFFECTS):
            r = np.random.default_rng([*key, 0xCA3E, k])
            self.rng[name] = r
            p = probs.get(name, 0.0)
            self.on[name] = p > 0 and r.random() < p
        self.stretch = (1.0, 1.0)
        self.max_disp = None
        if self.on["stretch"]:
            r = self.rng["stretch"]
            s = float(np.exp(r.uniform(np.log(0.8), np.log(1.25))))
            t = float(np.exp(r.uniform(np.log(0.9), np.log(1.1))))
            self.stretch = (s * t, s)

    def __repr__(self) -> str:
        return f"Camera({[k for k in EFFECTS if self.on[k]]})"

    # ------------------------------------------------------------------------------------------
    def source_size(self, height: int, width: int, max_disp: float) -> tuple[int, int, float]:
        """``(h, w, max_disp)`` to render before :meth:`geometry` resamples to ``(height, width)``."""
        self.max_disp = float(max_disp)
        fx, fy = self.stretch
        if not self.on["stretch"]:
            return height, width, max_disp
        hs = max(4, int(np.ceil((height - 1) / fy)) + 1)
        ws = max(4, int(np.ceil((width - 1) / fx)) + 1)
        return hs, ws, max_disp / fx

    # ------------------------------------------------------------------------------------------
    def scene(self, pair: RenderedPair) -> RenderedPair:
        """Textureless, reflective, specular surfaces and right-view occluders (in that order)."""
        left, right = pair.left.copy(), pair.right.copy()
        if self.on["textureless"]:
            self._textureless(self.rng["textureless"], pair, left, right)
        if self.on["reflective"]:
            self._reflective(self.rng["reflective"], pair, left, right)
        if self.on["specular"]:
            self._specular(self.rng["specular"], pair, left, right)
        noc = pair.noc
        if self.on["occluders"]:
            noc = self._occluders(self.rng["occluders"], pair, right)
        return RenderedPair(left, right, pair.disp, noc, pair.ids_left, pair.ids_right)

    @staticmethod
    def _surface(rng, ids: np.ndarray, min_frac: float) -> int | None:
        """A surface id covering at least ``min_frac`` of the left view, drawn in proportion to area."""
        cnt = np.bincount(ids[ids >= 0].ravel())
        ok = np.nonzero(cnt >= min_frac * ids.size)[0]
        if ok.size == 0:
            return int(np.argmax(cnt)) if cnt.size else None
        return int(ok[rng.choice(ok.size, p=cnt[ok] / cnt[ok].sum())])

    def _textureless(self, rng, pair, left, right):
        k = self._surface(rng, pair.ids_left, 0.1)
        if k is None:
            return
        ml, mr = pair.ids_left == k, pair.ids_right == k
        c = np.clip(left[ml].mean(axis=0) * rng.uniform(0.8, 1.2, 3), 0.02, 0.98).astype(np.float32)
        g = np.float32(rng.uniform(-0.15, 0.15))
        h = left.shape[0]
        shade = 1 + g * (np.arange(h, dtype=np.float32) / max(h - 1, 1) - 0.5)  # rows: the same in both views
        for img, m in ((left, ml), (right, mr)):
            ys = np.nonzero(m)[0]
            img[m] = c[None, :] * shade[ys, None]

    def _reflective(self, rng, pair, left, right):
        k = self._surface(rng, pair.ids_left, 0.05)
        if k is None:
            return
        ml, mr = pair.ids_left == k, pair.ids_right == k
        env = np.ascontiguousarray(pair.left[::-1])  # the scene, mirrored: a reflection's statistics
        d_v = np.float32(rng.uniform(0.0, 0.8) * float(pair.disp[ml].min()))  # farther than the mirror
        ox, oy = (float(t) for t in rng.uniform(-0.5, 0.5, 2) * np.array(left.shape[1::-1]))
        alpha = np.float32(rng.uniform(0.4, 0.85))
        for img, m, shift in ((left, ml, np.float32(0.0)), (right, mr, d_v)):
            ys, xs = np.nonzero(m)
            u = xs.astype(np.float32) + shift + np.float32(ox)
            refl = _bilinear(env, u, ys.astype(np.float32) + np.float32(oy), mirror=True)
            img[m] = (1 - alpha) * img[m] + alpha * refl

    def _specular(self, rng, pair, left, right):
        h, w = left.shape[:2]
        yy = np.arange(h, dtype=np.float32)[:, None]
        xx = np.arange(w, dtype=np.float32)[None, :]
        for _ in range(int(rng.integers(1, 3))):
            k = self._surface(rng, pair.ids_left, 0.02)
            if k is None:
                return
            ml, mr = pair.ids_left == k, pair.ids_right == k
            ys, xs = np.nonzero(ml)
            j = int(rng.integers(ys.size))
            cy, cx = float(ys[j]), float(xs[j])
            sigma = rng.uniform(1.5, max(2.0, 0.06 * w))
            amp = rng.uniform(0.5, 1.0)
            tint = rng.uniform(0.9, 1.0, 3).astype(np.float32)
            # where the surface point lands in the right view, plus a view-dependent displacement
            shift = rng.uniform(2.0, 12.0) * (1 if rng.random() < 0.5 else -1)
            cx_r = cx - float(pair.disp[ys[j], xs[j]]) + shift
            for img, m, x0, a in ((left, ml, cx, amp), (right, mr, cx_r, amp * rng.uniform(0.6, 1.0))):
                blob = np.exp(-((xx - np.float32(x0)) ** 2 + (yy - np.float32(cy)) ** 2) / np.float32(2 * sigma ** 2))
                img += (np.float32(a) * blob * m)[..., None] * tint
                np.clip(img, 0, 1, out=img)

    def _occluders(self, rng, pair, right) -> np.ndarray:
        h, w = right.shape[:2]
        occ = np.zeros((h, w), bool)
        ys = np.arange(h, dtype=np.float32)[:, None]
        xs = np.arange(w, dtype=np.float32)[None, :]
        for _ in range(int(rng.integers(1, 4))):
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            shape, bbox = _random_shape(rng, cx, cy, rng.uniform(0.05, 0.25) * h,
                                        kind="ellipse" if rng.random() < 0.5 else "polygon")
            tex = _random_texture(rng, bbox, [], kind="noise" if rng.random() < 0.7 else "flat")
            m = Layer(shape, bbox, (0.0, 0.0, 0.0), tex).inside(xs, ys)
            if not m.any():
                continue
            yi, xi = np.nonzero(m)
            right[m] = np.clip(tex.sample(xi.astype(np.float32), yi.astype(np.float32)), 0, 1)
            occ |= m
        # a left pixel is hidden when either right pixel around x - d is covered
        xr = np.arange(w, dtype=np.float32)[None, :] - pair.disp
        x0 = np.clip(np.floor(xr).astype(np.int64), 0, w - 1)
        x1 = np.clip(x0 + 1, 0, w - 1)
        rows = np.arange(h)[:, None]
        return pair.noc & ~(occ[rows, x0] | occ[rows, x1])

    # ------------------------------------------------------------------------------------------
    def geometry(self, pair: RenderedPair, height: int, width: int) -> RenderedPair:
        """Stretch (resample the source to ``(height, width)``, disparity times ``fx``), then the
        vertical misalignment of the right view (ground truth unchanged)."""
        if self.on["stretch"]:
            pair = self._resample(pair, height, width)
        if self.on["misalign"]:
            r = self.rng["misalign"]
            dy = np.float32(r.uniform(0.1, 0.5) * (1 if r.random() < 0.5 else -1))
            h, w = pair.right.shape[:2]
            ys = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1) + dy
            xs = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
            pair = RenderedPair(pair.left, _bilinear(pair.right, xs, ys), pair.disp, pair.noc,
                                pair.ids_left, pair.ids_right)
        return pair

    def _resample(self, pair: RenderedPair, height: int, width: int) -> RenderedPair:
        fx, fy = self.stretch
        r = self.rng["stretch"]
        hs, ws = pair.disp.shape
        ox = r.uniform(0, max((ws - 1) - (width - 1) / fx, 0.0))
        oy = r.uniform(0, max((hs - 1) - (height - 1) / fy, 0.0))
        # target pixel (x', y') shows source point (x'/fx + ox, y'/fy + oy), in both views
        us = np.minimum(np.arange(width, dtype=np.float64) / fx + ox, ws - 1).astype(np.float32)
        vs = np.minimum(np.arange(height, dtype=np.float64) / fy + oy, hs - 1).astype(np.float32)
        uu, vv = np.broadcast_to(us[None, :], (height, width)), np.broadcast_to(vs[:, None], (height, width))
        left, right = _bilinear(pair.left, uu, vv), _bilinear(pair.right, uu, vv)
        # disparity: bilinear where the four source pixels show one surface (a plane: exact), else nearest
        u0 = np.minimum(uu.astype(np.int64), max(ws - 2, 0))
        v0 = np.minimum(vv.astype(np.int64), max(hs - 2, 0))
        u1, v1 = np.minimum(u0 + 1, ws - 1), np.minimum(v0 + 1, hs - 1)
        ids = pair.ids_left
        same = (ids[v0, u0] == ids[v0, u1]) & (ids[v0, u0] == ids[v1, u0]) & (ids[v0, u0] == ids[v1, u1])
        d_bil = _bilinear(pair.disp[..., None], uu, vv)[..., 0]
        un, vn = np.rint(uu).astype(np.int64), np.rint(vv).astype(np.int64)
        disp = np.where(same, d_bil, pair.disp[vn, un]) * np.float32(fx)
        disp = np.clip(disp, 0.0, self.max_disp).astype(np.float32)
        return RenderedPair(left, right, disp, pair.noc[vn, un], ids[vn, un], pair.ids_right[vn, un])

    # ------------------------------------------------------------------------------------------
    def optics(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Defocus, motion blur, vignetting, exposure/white balance (each view its own parameters)."""
        if self.on["defocus"]:
            r = self.rng["defocus"]
            rad = r.uniform(0.6, 2.5)
            left, right = _disk_blur(left, rad), _disk_blur(right, rad * r.uniform(0.85, 1.15))
        if self.on["motion_blur"]:
            r = self.rng["motion_blur"]
            length, theta = r.uniform(1.5, 8.0), r.uniform(0, np.pi)
            left = _line_blur(left, length, theta)
            right = _line_blur(right, length * r.uniform(0.9, 1.1), theta)
        if self.on["vignetting"]:
            r = self.rng["vignetting"]
            k = r.uniform(0.1, 0.5)
            left = _vignette(left, k, r.uniform(-0.05, 0.05, 2))
            right = _vignette(right, min(k * r.uniform(0.8, 1.25), 0.6), r.uniform(-0.05, 0.05, 2))
        if self.on["exposure"]:
            r = self.rng["exposure"]
            ev = r.uniform(0.1, 0.6) * (1 if r.random() < 0.5 else -1)
            out = []
            for img, e in ((left, 1.0), (right, 2.0 ** ev)):
                wb = np.exp(np.array([r.uniform(-0.08, 0.08), 0.0, r.uniform(-0.08, 0.08)]))
                lin = np.clip(img, 0, 1) ** np.float32(2.2) * (e * wb).astype(np.float32)
                out.append(np.clip(lin, 0, 1) ** np.float32(1 / 2.2))
            left, right = out
        return left.astype(np.float32, copy=False), right.astype(np.float32, copy=False)

    def encode(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """JPEG-compress each view at its own quality 40-95 (views in [0, 1])."""
        if not self.on["jpeg"]:
            return left, right
        r = self.rng["jpeg"]
        return _jpeg(left, int(r.integers(40, 96))), _jpeg(right, int(r.integers(40, 96)))


# ----------------------------------------------------------------------------------------------
# image operations (numpy + Pillow), (H, W, 3) float32
# ----------------------------------------------------------------------------------------------
def _kernel_blur(img: np.ndarray, kernel: dict[tuple[int, int], float]) -> np.ndarray:
    """``sum_k w_k * img(y + dy_k, x + dx_k)`` over integer offsets (weights normalised), edges replicated."""
    R = max(max(abs(dy), abs(dx)) for dy, dx in kernel)
    h, w = img.shape[:2]
    p = np.pad(img, ((R, R), (R, R), (0, 0)), mode="edge")
    out = np.zeros_like(img)
    total = float(sum(kernel.values()))
    for (dy, dx), wt in sorted(kernel.items()):
        if wt > 0:
            out += np.float32(wt / total) * p[R + dy:R + dy + h, R + dx:R + dx + w]
    return out


def _disk_blur(img: np.ndarray, radius: float) -> np.ndarray:
    """Defocus: the mean over a disk of ``radius`` px (anti-aliased rim)."""
    R = int(np.ceil(radius))
    return _kernel_blur(img, {(dy, dx): float(np.clip(radius + 0.5 - np.hypot(dy, dx), 0, 1))
                              for dy in range(-R, R + 1) for dx in range(-R, R + 1)})


def _line_blur(img: np.ndarray, length: float, theta: float) -> np.ndarray:
    """Motion blur: the mean along a segment of ``length`` px at angle ``theta``, rasterised into an
    integer kernel with bilinear weights (samples every half pixel)."""
    kernel: dict[tuple[int, int], float] = {}
    for t in np.linspace(-length / 2, length / 2, int(np.ceil(2 * length)) + 1):
        x, y = t * np.cos(theta), t * np.sin(theta)
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for dy, dx, wt in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
            kernel[(y0 + dy, x0 + dx)] = kernel.get((y0 + dy, x0 + dx), 0.0) + wt
    return _kernel_blur(img, kernel)


def _vignette(img: np.ndarray, k: float, centre_offset) -> np.ndarray:
    """Radial fall-off ``1 - k * (r / r_corner)^2`` about the centre shifted by ``centre_offset``
    (fractions of ``(W, H)``)."""
    h, w = img.shape[:2]
    cx, cy = (w - 1) / 2 + centre_offset[0] * w, (h - 1) / 2 + centre_offset[1] * h
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    r2 = ((xx - np.float32(cx)) ** 2 + (yy - np.float32(cy)) ** 2) / np.float32(((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    return img * np.clip(1 - np.float32(k) * r2, 0, 1)[..., None]


def _jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """Encode to JPEG at ``quality`` and decode (Pillow, 4:2:0 chroma), back to float32 [0, 1]."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)).save(buf, "JPEG", quality=quality)
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB"), np.float32) / np.float32(255.0)
