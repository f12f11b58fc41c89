"""Predictors: what turns one dataset item into a disparity map to score.

A *predictor* turns one dataset item (see ``docs/contracts.md``: ``left``/``right`` ``(3, H, W)`` in
[0, 1], ``disp``/``valid`` ``(1, H, W)``, ``name``) into an ``(H, W)`` float32 disparity in pixels of
the ground truth's resolution. Four kinds:

* :class:`NetworkPredictor` — any callable ``(B, 3, H, W), (B, 3, H, W) -> (B, 1, H, W)`` px (our
  models in eval mode, or :class:`frsnet.eval.sgbm.SGBMMatcher`), with optional downscaling
  (``max_side``), a device and an autocast precision;
* :class:`HintedPasses` — one or two passes per pair, from a disparity-range hint;
* :class:`SGBMPredictor` — OpenCV SGBM, its disparity range set per pair;
* :class:`FilePredictor` — disparity files another program saved (16-bit KITTI PNG or PFM).

A pair that cannot be predicted raises :class:`PairError` (message naming the file). The loop that
scores them is :func:`frsnet.eval.evaluate.evaluate`.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

class PairError(Exception):
    """One stereo pair cannot be scored (missing / unreadable / mis-sized file). Message names it."""


def safe_stem(name: str) -> str:
    """A file-name stem for a pair name (path separators become ``_``)."""
    return str(name).replace("\\", "/").strip("/").replace("/", "_") or "pair"


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def scaled_size(h: int, w: int, max_side: int | None) -> tuple[int, int]:
    """``(h', w')`` with the longer side at most ``max_side`` (aspect kept; unchanged if it fits)."""
    if max_side is None or max(h, w) <= max_side:
        return h, w
    s = max_side / max(h, w)
    return max(1, round(h * s)), max(1, round(w * s))


def resize_images(img: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``(B, 3, H, W)`` -> ``(B, 3, *size)``: bilinear with antialiasing (unchanged if the size is the same)."""
    if tuple(img.shape[-2:]) == tuple(size):
        return img
    return F.interpolate(img, size=size, mode="bilinear", align_corners=False, antialias=True)


def resize_disparity(disp: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``(B, 1, h, w)`` px at that width -> ``(B, 1, H, W)`` px at the new width (values scaled by W/w)."""
    h, w = disp.shape[-2:]
    if (h, w) == tuple(size):
        return disp
    out = F.interpolate(disp, size=size, mode="bilinear", align_corners=False)
    return out * (size[1] / w)


class NetworkPredictor:
    """Run a ``(B,3,H,W) x2 -> (B,1,H,W)`` px callable on one item at a time.

    Args:
        net: the model (put into eval mode here) or any callable with that convention.
        device: where to run.
        dtype: autocast dtype (``None`` = fp32).
        max_side: downscale inputs whose longer side exceeds it, then scale the disparity back
            (bilinear, values times the width ratio) to the ground truth's resolution.
    """

    def __init__(self, net, device: torch.device | str = "cpu", dtype: torch.dtype | None = None,
                 max_side: int | None = None) -> None:
        self.device = torch.device(device)
        self.net = net.to(self.device).eval() if hasattr(net, "eval") else net
        self.dtype = dtype
        self.max_side = max_side
        self.last_confidence: np.ndarray | None = None  # (H, W) in [0, 1] when net returns (disp, conf)

    @property
    def last_passes(self) -> int | None:
        """The passes an :class:`~frsnet.models.passes.AutoPasses` inside ``net`` (through wrappers'
        ``inner`` / ``model``) chose for the last pair; ``None`` for any other network."""
        net = self.net
        for _ in range(6):
            if net is None:
                return None
            if getattr(net, "last_passes", None) is not None:
                return int(net.last_passes)
            net = getattr(net, "inner", None) or getattr(net, "model", None)
        return None

    def _forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            if self.dtype is not None:
                with torch.autocast(device_type=self.device.type, dtype=self.dtype):
                    return self.net(left, right)
            return self.net(left, right)

    def __call__(self, item: dict) -> np.ndarray:
        left = item["left"].unsqueeze(0).to(self.device, torch.float32)
        right = item["right"].unsqueeze(0).to(self.device, torch.float32)
        h, w = left.shape[-2:]
        small = scaled_size(h, w, self.max_side)
        left, right = resize_images(left, small), resize_images(right, small)
        out = self._forward(left, right)
        disp, conf = (out[0], out[1]) if isinstance(out, tuple) else (out, None)
        disp = resize_disparity(disp.float(), (h, w))
        _sync(self.device)
        if conf is not None:  # a WithConfidence model: (disp, conf)
            conf = F.interpolate(conf.float(), size=(h, w), mode="bilinear", align_corners=False).clamp(0, 1)
            self.last_confidence = conf[0, 0].cpu().numpy().astype(np.float32)
        return disp[0, 0].cpu().numpy().astype(np.float32)


class HintedPasses:
    """One pass or several per pair, from the disparity range it is expected to have (``--max-disp``).

    Args:
        one, two: :class:`NetworkPredictor` of the model alone and of its seeded passes (two or three).
        max_disp_for: ``item -> px`` at the pair's full resolution (a fixed hint or the GT maximum,
            the range SGBM is given too).
        pick: ``px at the prediction resolution -> passes`` (:func:`frsnet.api.passes_for_max_disp`):
            1 runs ``one``, more runs ``two`` (its own number of passes, which ``pick`` should return).

    ``last_passes``: the passes used for the last pair (a per-pair report column).
    """

    def __init__(self, one: NetworkPredictor, two: NetworkPredictor, max_disp_for, pick) -> None:
        self.one, self.two, self.max_disp_for, self.pick = one, two, max_disp_for, pick
        self.last_passes: int | None = None
        self.last_confidence: np.ndarray | None = None

    def __call__(self, item: dict) -> np.ndarray:
        h, w = item["left"].shape[-2:]
        _, ws = scaled_size(h, w, self.one.max_side)
        self.last_passes = self.pick(float(self.max_disp_for(item)) * ws / w)
        chosen = self.one if self.last_passes == 1 else self.two
        out = chosen(item)
        self.last_confidence = chosen.last_confidence
        return out


def gt_max_disparity(item: dict) -> float | None:
    """The largest valid ground-truth disparity of an item (px), ``None`` when it has no valid pixel."""
    d = item["disp"][item["valid"]]
    return float(d.max()) if d.numel() else None


class SGBMPredictor:
    """OpenCV SGBM with a per-pair disparity range.

    Args:
        max_disparity: fixed range in px at the pair's full resolution, or a callable ``item -> px``.
        max_side: as in :class:`NetworkPredictor` (the range is scaled with the image).
        sgbm_kwargs: passed to :class:`~frsnet.eval.sgbm.SGBMMatcher`.

    ``last_num_disparities``: the ``numDisparities`` used for the last pair (a per-pair report column).
    """

    def __init__(self, max_disparity: float | Callable[[dict], float] = 192, max_side: int | None = None,
                 confidence: bool = False, **sgbm_kwargs) -> None:
        self.max_disparity = max_disparity
        self.confidence = bool(confidence)
        self.last_confidence: np.ndarray | None = None  # with confidence: 1 where SGBM kept the pixel
        self.max_side = max_side
        self.sgbm_kwargs = sgbm_kwargs
        self._matchers: dict[int, object] = {}
        self.used_ranges: set[int] = set()
        self.last_num_disparities: int | None = None

    def matcher(self, max_disparity: float):
        from .sgbm import SGBMMatcher

        n = int(-(-math.ceil(max_disparity) // 16) * 16)
        if n not in self._matchers:
            self._matchers[n] = SGBMMatcher(max_disparity=n, **self.sgbm_kwargs)
        self.used_ranges.add(n)
        self.last_num_disparities = n
        return self._matchers[n]

    def params(self) -> dict:
        from .sgbm import SGBMMatcher

        p = SGBMMatcher(max_disparity=16, **self.sgbm_kwargs).params
        p["numDisparities"] = sorted(self.used_ranges) or "per pair"
        return p

    def __call__(self, item: dict) -> np.ndarray:
        dmax = self.max_disparity(item) if callable(self.max_disparity) else self.max_disparity
        h, w = item["left"].shape[-2:]
        small = scaled_size(h, w, self.max_side)
        # a range beyond the image width finds nothing more and only costs memory: capped there
        matcher = self.matcher(min(max(1.0, dmax * small[1] / w), small[1]))
        out = NetworkPredictor(matcher, "cpu", None, self.max_side)(item)
        if self.confidence:  # SGBM's own validity (uniqueness, left-right check, speckle filter)
            valid = torch.from_numpy(~matcher.last_invalid).float()[None, None]
            self.last_confidence = F.interpolate(valid, size=(h, w), mode="nearest")[0, 0].numpy()
        return out


PREDICTION_PATTERNS = ("{}_disp.pfm", "{}_disp.png", "{}.pfm", "{}.png")
"""Names tried in ``--predictions DIR`` for a pair, in order (PFM first: it is lossless)."""


class FilePredictor:
    """Read another method's saved disparities, matched to pairs by the left image's name stem.

    For a pair named ``name`` the files ``PREDICTION_PATTERNS`` are tried with the stem ``name``
    (which may contain sub-folders), ``name`` with ``/`` -> ``_``, and ``name``'s last component.
    KITTI PNGs store 0 where the method gave no value, PFMs non-finite values; such holes are filled
    row-wise with the background neighbour (:func:`~frsnet.eval.sgbm.fill_invalid_background`), as the
    KITTI devkit interpolates sparse submissions; the fraction that was filled is reported as
    ``pred_holes``.
    """

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise PairError(f"predictions directory {self.directory} does not exist")
        self.last_holes = 0.0
        self.last_path: Path | None = None

    @staticmethod
    def stems(name: str) -> list[str]:
        out: list[str] = []
        for s in (str(name).replace("\\", "/").strip("/"), safe_stem(name), Path(str(name)).name):
            if s and s not in out:
                out.append(s)
        return out

    def find(self, name: str) -> Path | None:
        for s in self.stems(name):
            for pattern in PREDICTION_PATTERNS:
                p = self.directory / pattern.format(s)
                if p.is_file():
                    return p
        return None

    def read(self, path: Path) -> np.ndarray:
        from ..io.pfm import read_pfm
        from ..io.png16 import read_disparity_png
        from .sgbm import fill_invalid_background

        try:
            if path.suffix.lower() == ".pfm":
                disp = read_pfm(path)
                if disp.ndim == 3:
                    raise ValueError(f"{path}: a 3-channel PFM is not a disparity map")
                holes = ~np.isfinite(disp)
            else:
                disp, valid = read_disparity_png(path)
                holes = ~valid
        except (OSError, ValueError) as exc:
            msg = str(exc)
            raise PairError(msg if str(path) in msg else f"{path}: unreadable prediction ({msg})") from None
        self.last_holes = float(holes.mean())
        if holes.any():
            disp = fill_invalid_background(np.where(holes, 0, disp), holes)
        return disp.astype(np.float32)

    def __call__(self, item: dict) -> np.ndarray:
        path = self.find(item["name"])
        self.last_path = path
        if path is None:
            kinds = "|".join(p.format("") for p in PREDICTION_PATTERNS)
            stems = ", ".join(self.stems(item["name"])[::-1])
            raise PairError(f"no prediction for pair {item['name']!r} in {self.directory} "
                            f"(looked for STEM{{{kinds}}} with STEM = {stems})")
        return self.read(path)
