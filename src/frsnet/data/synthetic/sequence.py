"""Synthetic stereo video: a panning camera over one rendered scene, with exact ground truth per frame.

:func:`pan_sequence` crops the same window out of both views of one large rendered pair, moving the
window by ``step = (dy, dx)`` px per frame. Cropping a rectified pair at one window in both views keeps
it rectified with the same disparities, so every frame is an exact stereo pair; the scene is static
and the motion between frames is known: frame ``t`` at ``(v, u)`` shows what frame ``t − 1`` showed at
``(v + dy, u + dx)`` (an image-plane pan, no parallax change). :func:`aligned_previous` warps the
previous frame's disparity onto the current frame by that motion, and :func:`temporal_inconsistency`
is the mean ``|d_t − d_{t−1}|`` over the pixels both frames see.

:func:`layer_sequence` adds **moving layers**: a layered scene (``scenes.py``) seen by the same
panning camera, where some foreground layers also move on their own (in the image and in depth)
from frame to frame. Every frame is rendered afresh from the moved layers, so its ground truth is
exact; :class:`SequenceFrame` carries the mask of the pixels that show a static layer, where the
pan alone predicts the previous frame.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .photos import natural_images
from .sample import StereoSample, photometric, visible_mask
from .scenes import _SCENES, SCENES, Layer, render_layers


def pan_sequence(sample: StereoSample, frames: int, size: tuple[int, int], step: tuple[int, int],
                 start: tuple[int, int] = (0, 0)) -> list[StereoSample]:
    """``frames`` pairs of ``size = (h, w)`` cropped from ``sample`` at ``start + t · step`` (px, integers).

    Raises ``ValueError`` when a window leaves the rendered pair.
    """
    h, w = size
    (dy, dx), (y0, x0) = step, start
    big_h, big_w = sample.disp.shape
    if frames < 1:
        raise ValueError(f"a sequence needs at least one frame, got {frames}")
    out = []
    for t in range(frames):
        y, x = y0 + t * dy, x0 + t * dx
        if y < 0 or x < 0 or y + h > big_h or x + w > big_w:
            raise ValueError(f"frame {t}: window {w}x{h} at ({x}, {y}) leaves the {big_w}x{big_h} rendered pair")
        win = (slice(y, y + h), slice(x, x + w))
        out.append(StereoSample(sample.left[win].copy(), sample.right[win].copy(), sample.disp[win].copy(),
                                sample.noc[win].copy()))
    return out


def aligned_previous(prev: np.ndarray, step: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``prev`` ``(h, w)`` moved onto the next frame: ``out[v, u] = prev[v + dy, u + dx]``; and the bool
    mask of the pixels the previous frame saw."""
    dy, dx = step
    h, w = prev.shape
    out = np.zeros_like(prev)
    seen = np.zeros((h, w), bool)
    vs, us = slice(max(0, -dy), min(h, h - dy)), slice(max(0, -dx), min(w, w - dx))
    ps, pu = slice(vs.start + dy, vs.stop + dy), slice(us.start + dx, us.stop + dx)
    out[vs, us] = prev[ps, pu]
    seen[vs, us] = True
    return out, seen


def temporal_inconsistency(prev: np.ndarray, cur: np.ndarray, step: tuple[int, int],
                           mask: np.ndarray | None = None) -> float:
    """Mean ``|cur − prev moved by step|`` (px) over the pixels both frames see (and ``mask``)."""
    moved, seen = aligned_previous(prev, step)
    m = seen if mask is None else seen & mask
    if not m.any():
        raise ValueError("the two frames share no pixel")
    return float(np.abs(cur - moved)[m].mean())


@dataclass
class SequenceFrame:
    """One frame of :func:`layer_sequence`: the pair (``sample``) and ``static`` ``(H, W)`` bool, True
    where the left view shows a layer that does not move on its own (only the camera's pan moves it)."""

    sample: StereoSample
    static: np.ndarray


def shifted_layer(layer: Layer, tx: float, ty: float, dd: float = 0.0) -> Layer:
    """``layer`` moved by ``(tx, ty)`` px in the left image and ``dd`` px of disparity: the moved
    layer shows at ``(x, y)`` the surface point the original showed at ``(x − tx, y − ty)``, with
    disparity ``d(x − tx, y − ty) + dd`` (shape, bounding box, plane and texture move together)."""
    kind = layer.shape[0]
    if kind == "full":
        shape = layer.shape
    elif kind == "halfplane":
        shape = ("halfplane", layer.shape[1] + ty)
    elif kind == "ellipse":
        _, cx, cy, rx, ry, th = layer.shape
        shape = ("ellipse", cx + tx, cy + ty, rx, ry, th)
    elif kind == "polygon":
        shape = ("polygon", np.asarray(layer.shape[1]) + tx, np.asarray(layer.shape[2]) + ty)
    else:
        raise ValueError(f"unknown layer shape {kind!r}")
    x0, x1, y0, y1 = layer.bbox
    bbox = (x0, x1, y0, y1) if kind == "full" else (x0 + tx, x1 + tx, y0 + ty, y1 + ty)
    a, b, c = layer.plane
    aff = np.array(layer.texture.affine, np.float64).reshape(2, 3).copy()
    aff[:, 2] -= aff[:, 0] * tx + aff[:, 1] * ty
    texture = replace(layer.texture, affine=aff.astype(np.float32))
    return Layer(shape, bbox, (a, b, c - a * tx - b * ty + dd), texture)


def layer_sequence(rng: np.random.Generator, frames: int, size: tuple[int, int], step: tuple[int, int],
                   max_disp: float, scene: str = "random", moving: int = 3, speed: float = 4.0,
                   depth_speed: float = 0.5, photos: list[np.ndarray] | None = None,
                   photometric_noise: bool = True) -> list[SequenceFrame]:
    """A stereo video of a layered scene: a camera panning by ``step = (dy, dx)`` px per frame (as
    :func:`pan_sequence`: frame ``t`` at ``(v, u)`` shows what frame ``t − 1`` showed at
    ``(v + dy, u + dx)``) over ``scene`` (``random|indoor|driving``), and ``moving`` of its
    objects (among those covering at least 1 % of the first frame; not the background, sky or
    ground) moving on their own: each with a constant image velocity drawn in
    ``[−speed, speed]`` px per frame along both axes and a disparity rate in ``[−depth_speed,
    depth_speed]`` px per frame (kept inside ``[0, max_disp]``).

    One camera: the views' gains, bias and gamma are drawn once for the sequence, the sensor noise
    afresh per frame (``photometric_noise=False``: neither, the views as rendered). ``photos``: as
    :func:`~.scenes.generate_layers` (``None``: scikit-image's).
    Returns ``frames`` :class:`SequenceFrame` s of ``size = (h, w)``.
    """
    if scene not in _SCENES:
        raise ValueError(f"unknown scene {scene!r}; choose one of {SCENES}")
    if frames < 1:
        raise ValueError(f"a sequence needs at least one frame, got {frames}")
    h, w = size
    dy, dx = step
    big_h, big_w = h + abs(dy) * (frames - 1), w + abs(dx) * (frames - 1)
    layers = _SCENES[scene](rng, big_h, big_w, float(max_disp), natural_images() if photos is None else photos)
    # the window starts where a negative pan still stays inside the rendered canvas
    y0, x0 = (abs(dy) * (frames - 1) if dy < 0 else 0), (abs(dx) * (frames - 1) if dx < 0 else 0)
    # objects seen in the first frame move (on at least 1 % of it); the background, the sky and the
    # ground (full and half-plane layers) stay
    _, _, ids0 = render_layers([shifted_layer(layer, -x0, -y0) for layer in layers], h, w, "left")
    counts = np.bincount(ids0[ids0 >= 0].ravel(), minlength=len(layers))
    candidates = np.array([i for i, layer in enumerate(layers)
                           if layer.shape[0] not in ("full", "halfplane") and counts[i] >= 0.01 * h * w], int)
    movers = rng.choice(candidates, size=min(moving, len(candidates)), replace=False) if moving > 0 else []
    motion = {int(i): (rng.uniform(-speed, speed), rng.uniform(-speed, speed), rng.uniform(-depth_speed, depth_speed))
              for i in movers}
    camera_state = rng.bit_generator.state  # one camera: the same gains for every frame
    out = []
    for t in range(frames):
        oy, ox = y0 + t * dy, x0 + t * dx
        moved = []
        for i, layer in enumerate(layers):
            vx, vy, vd = motion.get(i, (0.0, 0.0, 0.0))
            lo, hi = layer.disp_range()
            dd = float(np.clip(t * vd, -lo, max_disp - hi))  # stays inside [0, max_disp]
            moved.append(shifted_layer(layer, t * vx - ox, t * vy - oy, dd))
        left, disp, ids_l = render_layers(moved, h, w, "left")
        right, _, ids_r = render_layers(moved, h, w, "right")
        noc = visible_mask(disp, ids_l, ids_r)
        if photometric_noise:
            cam = np.random.default_rng()
            cam.bit_generator.state = camera_state
            left, right = photometric(cam, left, right, noise_rng=rng)
        static = (ids_l >= 0) & ~np.isin(ids_l, list(motion))
        out.append(SequenceFrame(StereoSample(left, right, np.clip(disp, 0.0, max_disp).astype(np.float32), noc),
                                 static))
    return out
