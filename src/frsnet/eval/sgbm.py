"""OpenCV semi-global block matching (``cv2.StereoSGBM``) as a classical baseline.

:class:`SGBMMatcher` has the network's calling convention — ``matcher(left, right)`` with
``(B, 3, H, W)`` float in [0, 1] (or uint8) returns ``(B, 1, H, W)`` float32 disparity in pixels —
so ``frsnet evaluate --method sgbm`` scores it exactly like a model.

Parameters (OpenCV's meaning, our defaults):

* ``numDisparities`` = ``max_disparity`` rounded **up** to a multiple of 16 (OpenCV requires it);
  ``minDisparity`` = 0;
* ``blockSize`` = ``block_size`` (odd, default 5);
* ``P1 = 8 * 3 * blockSize**2``, ``P2 = 32 * 3 * blockSize**2`` (smoothness penalties for a
  ±1 px / larger disparity change, scaled by the 3 colour channels as OpenCV's docs suggest);
* ``uniquenessRatio`` = 10 (%), ``disp12MaxDiff`` = 1 px (left-right check), ``preFilterCap`` = 63;
* speckle filter: ``speckleWindowSize`` = 100 px, ``speckleRange`` = 2 (OpenCV multiplies it by 16 internally: 2 px of
  disparity variation within a connected component);
* ``mode`` = ``StereoSGBM_MODE_SGBM_3WAY`` (8-direction-quality, faster 3-pass variant).

OpenCV returns fixed-point disparity x16 (``int16``), so we divide by 16; pixels it rejects
(uniqueness, left-right check, speckles, the leftmost ``numDisparities`` columns) come back as
``(minDisparity - 1) * 16 < 0``. A benchmark needs a dense map, so those are filled by
:func:`fill_invalid_background`: along each row, an invalid pixel takes the **smaller** of the nearest
valid disparities to its left and to its right (occlusions belong to the farther, background surface),
or the only one that exists; a row without any valid pixel becomes 0.
"""
from __future__ import annotations

import math

import numpy as np
import torch


def _require_cv2():
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "SGBM needs OpenCV: pip install opencv-python-headless (or frsnet[eval])"
        ) from exc
    return cv2


def fill_invalid_background(disp: np.ndarray, invalid: np.ndarray) -> np.ndarray:
    """Fill ``invalid`` pixels of ``(H, W)`` ``disp`` row-wise with the background (smaller) neighbour.

    Each invalid pixel takes ``min(nearest valid to the left, nearest valid to the right)``, whichever
    exist; rows with no valid pixel are set to 0. Returns a new float32 array.
    """
    disp = np.asarray(disp, dtype=np.float32)
    invalid = np.asarray(invalid, dtype=bool)
    if disp.shape != invalid.shape or disp.ndim != 2:
        raise ValueError(f"disp {disp.shape} and invalid {invalid.shape} must be the same (H, W)")
    h, w = disp.shape
    valid = ~invalid
    cols = np.broadcast_to(np.arange(w), (h, w))
    # index of the nearest valid pixel at or left of x (-1 if none), and at or right of x (w if none)
    left_idx = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right_idx = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    left_val = np.where(left_idx >= 0, disp[rows, np.clip(left_idx, 0, w - 1)], np.inf)
    right_val = np.where(right_idx < w, disp[rows, np.clip(right_idx, 0, w - 1)], np.inf)
    fill = np.minimum(left_val, right_val)
    fill[~np.isfinite(fill)] = 0.0
    return np.where(valid, disp, fill).astype(np.float32)


def _to_uint8_hwc(img) -> np.ndarray:
    """``(3, H, W)`` tensor/array (float [0, 1] or uint8) or ``(H, W, 3)`` uint8 -> ``(H, W, 3)`` uint8."""
    if isinstance(img, torch.Tensor):
        img = img.detach().cpu()
        if img.dtype != torch.uint8:
            img = (img.float().clamp(0, 1) * 255.0).round().to(torch.uint8)
        img = img.numpy()
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[0] in (1, 3) and a.shape[-1] not in (1, 3):
        a = np.transpose(a, (1, 2, 0))
    if a.dtype != np.uint8:
        a = (np.clip(a.astype(np.float32), 0, 1) * 255.0).round().astype(np.uint8)
    if a.ndim == 2:
        a = np.stack([a] * 3, axis=-1)
    if a.ndim != 3 or a.shape[-1] != 3:
        raise ValueError(f"expected an RGB image (3, H, W) or (H, W, 3), got shape {np.shape(img)}")
    return np.ascontiguousarray(a)


class SGBMMatcher:
    """``cv2.StereoSGBM`` with documented defaults (see the module doc) and background hole filling.

    Args:
        max_disparity: largest disparity searched (px); rounded up to a multiple of 16.
        block_size: matching block side (odd, >= 1).
        uniqueness_ratio, speckle_window, speckle_range, disp12_max_diff, pre_filter_cap: OpenCV's.
        mode: ``"sgbm_3way"`` (default), ``"sgbm"``, ``"hh"`` or ``"hh4"``.
        fill: fill rejected pixels (``True``) or leave them at ``-1`` (``False``).
    """

    def __init__(
        self,
        max_disparity: int = 192,
        block_size: int = 5,
        uniqueness_ratio: int = 10,
        speckle_window: int = 100,
        speckle_range: int = 2,
        disp12_max_diff: int = 1,
        pre_filter_cap: int = 63,
        mode: str = "sgbm_3way",
        fill: bool = True,
    ) -> None:
        if max_disparity < 1:
            raise ValueError(f"max_disparity must be >= 1, got {max_disparity}")
        if block_size < 1 or block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {block_size}")
        if mode not in ("sgbm_3way", "sgbm", "hh", "hh4"):
            raise ValueError(f"unknown SGBM mode {mode!r}")
        self.num_disparities = int(-(-int(max_disparity) // 16) * 16)
        self.max_disparity = self.num_disparities
        self.block_size = int(block_size)
        self.uniqueness_ratio = int(uniqueness_ratio)
        self.speckle_window = int(speckle_window)
        self.speckle_range = int(speckle_range)
        self.disp12_max_diff = int(disp12_max_diff)
        self.pre_filter_cap = int(pre_filter_cap)
        self.mode = mode
        self.fill = bool(fill)
        self.last_invalid: np.ndarray | None = None  # (H, W) bool of the last compute()
        self._matcher = None

    @property
    def params(self) -> dict:
        """The OpenCV parameters actually used (for reports)."""
        bs = self.block_size
        return {
            "minDisparity": 0,
            "numDisparities": self.num_disparities,
            "blockSize": bs,
            "P1": 8 * 3 * bs * bs,
            "P2": 32 * 3 * bs * bs,
            "disp12MaxDiff": self.disp12_max_diff,
            "preFilterCap": self.pre_filter_cap,
            "uniquenessRatio": self.uniqueness_ratio,
            "speckleWindowSize": self.speckle_window,
            "speckleRange": self.speckle_range,
            "mode": {"sgbm_3way": "MODE_SGBM_3WAY", "sgbm": "MODE_SGBM", "hh": "MODE_HH", "hh4": "MODE_HH4"}[
                self.mode
            ],
            "invalid_fill": "row-wise background (min of nearest valid left/right)" if self.fill else "none (-1)",
        }

    def _cv_matcher(self):
        if self._matcher is None:
            cv2 = _require_cv2()
            p = self.params
            self._matcher = cv2.StereoSGBM_create(
                minDisparity=0,
                numDisparities=p["numDisparities"],
                blockSize=p["blockSize"],
                P1=p["P1"],
                P2=p["P2"],
                disp12MaxDiff=p["disp12MaxDiff"],
                preFilterCap=p["preFilterCap"],
                uniquenessRatio=p["uniquenessRatio"],
                speckleWindowSize=p["speckleWindowSize"],
                speckleRange=p["speckleRange"],
                mode=getattr(cv2, "StereoSGBM_" + p["mode"]),
            )
        return self._matcher

    def compute(self, left, right) -> tuple[np.ndarray, np.ndarray]:
        """One pair -> ``(disp (H, W) float32 px, invalid (H, W) bool before filling)``.

        ``left``/``right``: ``(3, H, W)`` float [0, 1] / uint8, or ``(H, W, 3)`` uint8.
        """
        lft, rgt = _to_uint8_hwc(left), _to_uint8_hwc(right)
        if lft.shape != rgt.shape:
            raise ValueError(f"left {lft.shape} and right {rgt.shape} images differ in size")
        w = lft.shape[1]
        if w <= self.num_disparities + self.block_size // 2:  # OpenCV fails (or asserts) below this
            raise ValueError(
                f"image {w} px wide is too narrow for SGBM with numDisparities={self.num_disparities} and "
                f"blockSize={self.block_size}: it needs > {self.num_disparities + self.block_size // 2} px "
                "(lower the disparity range)"
            )
        cv2 = _require_cv2()
        try:
            raw = self._cv_matcher().compute(lft, rgt)  # int16, disparity x16
        except cv2.error as exc:
            raise ValueError(f"OpenCV StereoSGBM failed: {exc}") from None
        invalid = raw < 0
        self.last_invalid = invalid  # SGBM's rejections of the last pair (uniqueness, LR check, speckles)
        disp = raw.astype(np.float32) / 16.0
        if self.fill:
            disp = fill_invalid_background(disp, invalid)
        else:
            disp[invalid] = -1.0
        return disp, invalid

    def __call__(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` -> ``(B, 1, H, W)`` float32 disparity (px), on ``left``'s device."""
        if left.dim() != 4 or left.shape != right.shape or left.shape[1] != 3:
            raise ValueError(f"expected left/right (B, 3, H, W) of one shape, got {tuple(left.shape)}"
                             f" and {tuple(right.shape)}")
        out = [torch.from_numpy(self.compute(lft, rgt)[0]) for lft, rgt in zip(left, right)]
        return torch.stack(out)[:, None].to(left.device)

    # parity with nn.Module for code that calls .eval() / .to()
    def eval(self) -> "SGBMMatcher":
        return self

    def to(self, *args, **kwargs) -> "SGBMMatcher":
        return self


def range_for(disp_max: float, width: int, block_size: int = 5) -> int | None:
    """SGBM's search range for a pair whose largest expected disparity is ``disp_max`` px: ``disp_max``
    × 1.1 rounded up to a multiple of 16 (at least 16), capped so that the image stays wider than the
    range (:meth:`SGBMMatcher.compute` needs ``width > range + block_size // 2``). ``None`` when even 16
    does not fit (an image at most ``16 + block_size // 2`` px wide)."""
    cap = (int(width) - block_size // 2 - 1) // 16 * 16
    if cap < 16:
        return None
    want = -(-int(math.ceil(max(float(disp_max), 0.0) * 1.1)) // 16) * 16
    return max(16, min(want, cap))


def sgbm_opinion(left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """OpenCV SGBM's disparity for the pairs that ``disp`` describes, as an independent second opinion.

    The search range comes from the estimate itself (:func:`range_for` of each pair's largest
    disparity; no ground truth), holes are not filled. Args: ``left, right (B, 3, H, W)`` float in
    [0, 1]; ``disp (B, 1, H, W)`` px. Returns ``(other (B, 1, H, W) float32 px, accepted (B, 1, H, W)
    bool)`` on ``disp``'s device: ``accepted`` is False where SGBM rejected the pixel (its uniqueness,
    left-right and speckle checks) and everywhere in a pair too narrow for SGBM to run.
    """
    if left.dim() != 4 or left.shape != right.shape or disp.shape[0] != left.shape[0] or disp.shape[1] != 1:
        raise ValueError(f"expected left/right (B, 3, H, W) and disp (B, 1, H, W), got {tuple(left.shape)}, "
                         f"{tuple(right.shape)} and {tuple(disp.shape)}")
    others, accepted = [], []
    for lft, rgt, d in zip(left, right, disp):
        rng = range_for(float(d.max()), lft.shape[-1])
        if rng is None:
            others.append(torch.zeros(d.shape[-2:]))
            accepted.append(torch.zeros(d.shape[-2:], dtype=torch.bool))
            continue
        s, invalid = SGBMMatcher(max_disparity=rng, fill=False).compute(lft.float().cpu(), rgt.float().cpu())
        others.append(torch.from_numpy(s))
        accepted.append(torch.from_numpy(~invalid))
    return torch.stack(others)[:, None].to(disp.device), torch.stack(accepted)[:, None].to(disp.device)
