"""Occlusion fill: give the pixels that have no match in the right view the background's disparity.

A left pixel ``x`` with disparity ``d`` is matched at ``x − d`` in the right image. Two kinds of pixel
have no match there, and a matcher (network or SGBM) can only guess their value:

* **outside**: ``x − d < 0``, the match falls left of the right image (the left border band, up to the
  scene's largest disparity wide);
* **occluded**: a nearer surface to the right of ``x`` covers ``x − d`` in the right view (the band to
  the left of every foreground object).

Classical pipelines invalidate them (SGBM's left-right check and its leftmost ``numDisparities``
columns) and fill each from its row's nearest valid pixels, taking the **background** (smaller)
disparity (:func:`frsnet.eval.sgbm.fill_invalid_background`). This step does the same from the map's
own geometry, with no second pass and no parameters to learn (``disp (B, 1, H, W)`` px at full
resolution, ``x`` the column index):

    border:    x0(row) = the first column with x − d(x) ≥ margin;     d(x) ← d(x0) for x < x0
    occluded:  min_{x' > x} (x' − d(x')) < x − d(x) − tol              (a pixel to the right lands left of it)
    mask:      occluded, dilated by ``dilation`` px along the row      (the map's edges are a few px soft)
    fill:      d(x) ← min(d(nearest unmasked left), d(nearest unmasked right))   on the mask

Rows without any pixel that is inside by ``margin`` are left unchanged, and so is a masked pixel with
no unmasked pixel in its row. On the real validation pairs, after the edge propagation
(docs/model-card.md, session 16): Middlebury's outside band (8 % of its pixels) and occluded band (5 %)
held about half the network's gap to SGBM. The fill selects values, so gradients flow to the chosen
pixel (not through the choice).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _columns(disp: Tensor) -> Tensor:
    """``(1, 1, 1, W)`` column index ``x`` of ``disp (B, 1, H, W)``, in its dtype."""
    return torch.arange(disp.shape[-1], device=disp.device, dtype=disp.dtype).view(1, 1, 1, -1)


def fill_left_border(disp: Tensor, margin: float = 10.0) -> Tensor:
    """``disp (B, 1, H, W)`` px → the same, each row's pixels left of its first column ``x0`` with
    ``x0 − d(x0) ≥ margin`` set to ``d(x0)`` (rows without such a column unchanged)."""
    inside = (_columns(disp) - disp) >= margin
    x0 = inside.to(torch.uint8).argmax(-1, keepdim=True)  # the first True (argmax returns the first maximum)
    any_inside = inside.any(-1, keepdim=True)
    fill = disp.gather(-1, x0)
    x = torch.arange(disp.shape[-1], device=disp.device).view(1, 1, 1, -1)
    return torch.where((x < x0) & any_inside, fill, disp)


def occlusion_mask(disp: Tensor, tol: float = 0.5) -> Tensor:
    """``disp (B, 1, H, W)`` px → ``(B, 1, H, W)`` bool: pixels ``x`` for which some pixel to their right
    lands further left in the right view, ``min_{x' > x} (x' − d(x')) < x − d(x) − tol``."""
    xr = _columns(disp) - disp
    suffix_min = xr.flip(-1).cummin(-1).values.flip(-1)  # min over x' >= x
    after = F.pad(suffix_min[..., 1:], (0, 1), value=float("inf"))  # min over x' > x
    return after < xr - tol


def dilate_rows(mask: Tensor, radius: int) -> Tensor:
    """``mask (B, 1, H, W)`` bool, grown by ``radius`` px to the left and right along each row."""
    if radius <= 0:
        return mask
    grown = F.max_pool2d(mask.float(), (1, 2 * radius + 1), stride=1, padding=(0, radius))
    return grown > 0


def fill_background(disp: Tensor, mask: Tensor) -> Tensor:
    """``disp (B, 1, H, W)`` px, ``mask`` bool of the same shape → ``disp`` with each masked pixel set to
    the smaller of its row's nearest unmasked values to the left and to the right (whichever exist;
    unchanged if neither does)."""
    w = disp.shape[-1]
    x = torch.arange(w, device=disp.device).view(1, 1, 1, -1).expand_as(mask)
    left = torch.where(mask, torch.full_like(x, -1), x).cummax(-1).values  # nearest unmasked at or left of x
    right = torch.where(mask, torch.full_like(x, w), x).flip(-1).cummin(-1).values.flip(-1)
    inf = torch.full_like(disp, float("inf"))
    left_val = torch.where(left >= 0, disp.gather(-1, left.clamp(0, w - 1)), inf)
    right_val = torch.where(right < w, disp.gather(-1, right.clamp(0, w - 1)), inf)
    fill = torch.minimum(left_val, right_val)
    return torch.where(mask & torch.isfinite(fill), fill, disp)


def fill_occlusions(disp: Tensor, margin: float = 10.0, tol: float = 0.5, dilation: int = 1) -> Tensor:
    """``disp (B, 1, H, W)`` px → ``(B, 1, H, W)`` px: :func:`fill_left_border`, then the pixels of
    :func:`occlusion_mask` (grown by ``dilation`` px along the row) filled by :func:`fill_background`."""
    disp = fill_left_border(disp, margin)
    return fill_background(disp, dilate_rows(occlusion_mask(disp, tol), dilation))


class OcclusionFill(nn.Module):
    """:func:`fill_occlusions` as a module (no parameters): ``disp (B, 1, H, W) px → (B, 1, H, W) px``.
    :class:`~frsnet.models.frsnet.FRSNet` applies it to its final map in eval mode, after the edge
    propagation."""

    def __init__(self, margin: float = 10.0, tol: float = 0.5, dilation: int = 1) -> None:
        super().__init__()
        if not margin >= 0 or not tol >= 0 or dilation < 0:
            raise ValueError(f"occlusion fill needs margin >= 0, tol >= 0 and dilation >= 0, got margin={margin}, "
                             f"tol={tol}, dilation={dilation}")
        self.margin, self.tol, self.dilation = float(margin), float(tol), int(dilation)

    def forward(self, disp: Tensor) -> Tensor:
        return fill_occlusions(disp, self.margin, self.tol, self.dilation)

    def extra_repr(self) -> str:
        return f"margin={self.margin}, tol={self.tol}, dilation={self.dilation}"
