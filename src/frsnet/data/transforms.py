"""Augmentation of dataset items (docs/contracts.md) that keeps the stereo geometry intact.

Each transform is a callable ``t(item, rng) -> new item``; the caller's dict is never mutated.
``rng`` is a ``numpy.random.Generator`` or a ``torch.Generator``. Spatial maps are the
``(C, H, W)`` tensors ``left``, ``right``, ``disp``, ``valid`` and the optional ``disp_noc``,
``valid_noc``. There is deliberately no horizontal flip: mirroring a rectified pair would swap
the roles of the views and negate disparity.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

_IMAGES = ("left", "right")
_MAPS = ("disp", "valid", "disp_noc", "valid_noc")


def _uniform(rng, low: float, high: float) -> float:
    if isinstance(rng, torch.Generator):
        return float(low + (high - low) * torch.rand((), generator=rng))
    return float(rng.uniform(low, high))


def _integer(rng, high: int) -> int:
    """Uniform integer in ``[0, high]`` (inclusive)."""
    if isinstance(rng, torch.Generator):
        return int(torch.randint(0, high + 1, (), generator=rng))
    return int(rng.integers(0, high + 1))


def _check_rng(rng):
    if not isinstance(rng, (np.random.Generator, torch.Generator)):
        raise ValueError(f"rng must be a numpy.random.Generator or torch.Generator, got {type(rng).__name__}")


class Compose:
    """Apply transforms in order with the same ``rng``."""

    def __init__(self, transforms):
        self.transforms = list(transforms)

    def __call__(self, item: dict, rng) -> dict:
        for t in self.transforms:
            item = t(item, rng)
        return item


class RandomCrop:
    """Crop all spatial maps to ``size = (h, w)`` at one random position.

    When the item is smaller than ``size`` in a dimension it is first padded at the bottom/right:
    images by ``pad_mode`` (``"replicate"`` or ``"zero"``), disparities with 0 and validity masks
    with False, so padded pixels never count as ground truth. ``calib`` ``cx``/``cy`` are shifted
    with the crop.
    """

    def __init__(self, size: tuple[int, int], pad_mode: str = "replicate"):
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f"crop size must be (h, w) with h, w >= 1, got {size}")
        if pad_mode not in ("replicate", "zero"):
            raise ValueError(f"pad_mode must be 'replicate' or 'zero', got {pad_mode!r}")
        self.size = (int(size[0]), int(size[1]))
        self.pad_mode = pad_mode

    def __call__(self, item: dict, rng) -> dict:
        _check_rng(rng)
        out = dict(item)
        h, w = item["left"].shape[-2:]
        ch, cw = self.size
        ph, pw = max(ch - h, 0), max(cw - w, 0)
        if ph or pw:
            for k in _IMAGES + _MAPS:
                if k not in out:
                    continue
                t = out[k]
                if k in _IMAGES and self.pad_mode == "replicate":
                    t = F.pad(t[None].float(), (0, pw, 0, ph), mode="replicate")[0].to(t.dtype)
                else:
                    t = F.pad(t, (0, pw, 0, ph), value=False if t.dtype == torch.bool else 0)
                out[k] = t
            h, w = h + ph, w + pw
        y0, x0 = _integer(rng, h - ch), _integer(rng, w - cw)
        for k in _IMAGES + _MAPS:
            if k in out:
                out[k] = out[k][..., y0:y0 + ch, x0:x0 + cw].contiguous()
        if isinstance(item.get("calib"), dict):
            calib = dict(item["calib"])
            if "cx" in calib:
                calib["cx"] = calib["cx"] - x0
            if "cy" in calib:
                calib["cy"] = calib["cy"] - y0
            out["calib"] = calib
        return out


class RandomScale:
    """Resize both views and all maps by one factor ``s`` drawn uniformly from ``scale = (low, high)``.

    Images are resampled bilinearly with anti-aliasing (a down-scale averages, as a smaller camera
    would); ``disp``/``valid`` maps by nearest neighbour, so no disparity is blended across a depth
    edge and no invalid pixel leaks into a valid one, and disparities are multiplied by ``s`` (px of
    the new size). ``calib`` ``cx``/``cy``/``focal`` scale with the image; ``doffs`` too.
    """

    def __init__(self, scale: tuple[float, float]):
        if len(scale) != 2 or not 0 < scale[0] <= scale[1]:
            raise ValueError(f"scale must be (low, high) with 0 < low <= high, got {scale}")
        self.scale = (float(scale[0]), float(scale[1]))

    def __call__(self, item: dict, rng) -> dict:
        _check_rng(rng)
        s = _uniform(rng, *self.scale)
        return self.resize(item, s)

    @staticmethod
    def resize(item: dict, s: float) -> dict:
        """``item`` resized by the factor ``s`` (the output size is ``round(s * H) x round(s * W)``)."""
        out = dict(item)
        h, w = item["left"].shape[-2:]
        size = (max(1, round(s * h)), max(1, round(s * w)))
        for k in _IMAGES:
            out[k] = F.interpolate(item[k][None].float(), size=size, mode="bilinear", align_corners=False,
                                   antialias=s < 1)[0].clamp(0, 1)
        sx = size[1] / w  # the factor the columns really got (rounding), applied to the disparities
        for k in _MAPS:
            if k in item:
                t = item[k]
                r = F.interpolate(t[None].float(), size=size, mode="nearest")[0]
                out[k] = r.to(torch.bool) if t.dtype == torch.bool else (r * sx).to(t.dtype)
        if isinstance(item.get("calib"), dict):
            calib = dict(item["calib"])
            for key in ("cx", "focal", "doffs"):
                if key in calib:
                    calib[key] = calib[key] * sx
            if "cy" in calib:
                calib["cy"] = calib["cy"] * size[0] / h
            out["calib"] = calib
        return out


class ColorJitter:
    """Asymmetric photometric jitter: brightness (gain), contrast (about the image mean), saturation
    (about the grey image) and gamma, each sampled **separately for each view** (with probability
    ``asymmetric_prob``; otherwise one draw is shared by both views). Values stay in [0, 1]; only
    ``left``/``right`` change.

    Each range is ``(low, high)`` of the multiplicative factor (gamma: exponent).
    """

    def __init__(self, brightness=(0.7, 1.3), contrast=(0.7, 1.3), saturation=(0.6, 1.4),
                 gamma=(0.8, 1.2), asymmetric_prob: float = 1.0):
        for n, r in (("brightness", brightness), ("contrast", contrast), ("saturation", saturation),
                     ("gamma", gamma)):
            if len(r) != 2 or r[0] <= 0 or r[0] > r[1]:
                raise ValueError(f"{n} range must be (low, high) with 0 < low <= high, got {r}")
        if not 0.0 <= asymmetric_prob <= 1.0:
            raise ValueError(f"asymmetric_prob must be in [0, 1], got {asymmetric_prob}")
        self.brightness, self.contrast, self.saturation, self.gamma = brightness, contrast, saturation, gamma
        self.asymmetric_prob = asymmetric_prob

    def _draw(self, rng) -> tuple[float, float, float, float]:
        return (_uniform(rng, *self.brightness), _uniform(rng, *self.contrast),
                _uniform(rng, *self.saturation), _uniform(rng, *self.gamma))

    @staticmethod
    def apply(img: torch.Tensor, params) -> torch.Tensor:
        """``img`` ``(3, H, W)`` in [0, 1] -> jittered ``(3, H, W)`` in [0, 1]."""
        b, c, s, g = params
        x = img * b
        mean = x.mean()
        x = (x - mean) * c + mean
        grey = (0.299 * x[0] + 0.587 * x[1] + 0.114 * x[2])[None]
        x = (x - grey) * s + grey
        return x.clamp(0, 1) ** g

    def __call__(self, item: dict, rng) -> dict:
        _check_rng(rng)
        out = dict(item)
        pl = self._draw(rng)
        pr = self._draw(rng) if _uniform(rng, 0, 1) < self.asymmetric_prob else pl
        out["left"] = self.apply(item["left"], pl)
        out["right"] = self.apply(item["right"], pr)
        return out


class RandomVerticalFlip:
    """Flip both views and all maps upside down with probability ``p`` (rows stay epipolar lines,
    so the pair remains rectified; ``calib`` ``cy`` is mirrored)."""

    def __init__(self, p: float = 0.5):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"p must be in [0, 1], got {p}")
        self.p = p

    def __call__(self, item: dict, rng) -> dict:
        _check_rng(rng)
        if not _uniform(rng, 0, 1) < self.p:
            return dict(item)
        out = dict(item)
        for k in _IMAGES + _MAPS:
            if k in out:
                out[k] = torch.flip(out[k], dims=(-2,))
        if isinstance(item.get("calib"), dict) and "cy" in item["calib"]:
            calib = dict(item["calib"])
            calib["cy"] = item["left"].shape[-2] - 1 - calib["cy"]
            out["calib"] = calib
        return out
