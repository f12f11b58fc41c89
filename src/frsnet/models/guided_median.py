"""Guided median: an image-weighted median filter of the final disparity map.

The classical last step of local stereo pipelines (e.g. cost-volume filtering, Hosni et al. 2013; the
weighted median of Ma et al. 2013): each pixel takes the **weighted median** of the disparities in a
window around it, each neighbour weighted by how alike it looks to the centre in the left image and how
near it is, so a disparity edge snaps to the colour edge, streaks and islands smaller than half a
segment vanish, and the values stay ones the map already has (a median, not a mean: no blur across
edges). ``disp (B, 1, H, W)`` px, ``image (B, C, H, W)`` the left view in [0, 1]:

    window    q = p + dilation · (dy, dx),  dy, dx in {−radius … radius}       (2·radius+1)² neighbours
    weight    w(p, q) = exp(−|I(p) − I(q)|² / (2 σ_c²)) · exp(−|p − q|² / (2 σ_s²))   (σ_s in px)
    d'(p)     = the smallest d(q) whose weights, summed over the window's values ≤ it, reach half the total

The median is found without sorting: bisection on the value (the cumulative weight below a threshold
is one compare-and-sum per step) until the bracket is narrower than ``precision`` px, then the smallest
window value above the bracket's lower end — the exact weighted median whenever no two window values
lie within ``precision`` of each other, and within ``precision`` of it otherwise. Rows are processed in
strips of about ``STRIP_PIXELS`` pixels, so the extra memory is a few ``(2·radius+1)² · 4``-byte arrays
per pixel of a strip (tens of MiB), whatever the image size. No parameters to learn; the value chosen carries the gradient, the choice does not.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .edge_propagation import dilated_window, window_offsets

STRIP_PIXELS = 65536  # pixels per strip when ``strip`` is None: 64 rows of a 1024-px-wide map


def window_weights(image: Tensor, radius: int, dilation: int, sigma_color: float, sigma_space: float) -> Tensor:
    """``image (B, C, H, W)`` → ``(K, B, 1, H, W)`` weights of the ``K = (2·radius+1)²`` window
    neighbours (row-major offsets, edges replicated), as in the module doc. The exponents are written
    into the output plane by plane through one reused difference buffer, then exponentiated in place."""
    h, w = image.shape[-2:]
    p = radius * dilation
    padded = F.pad(image, [p] * 4, mode="replicate")
    offsets = list(zip(*(o.long().tolist() for o in window_offsets(2 * radius + 1, dilation, image))))
    out = torch.empty((len(offsets), image.shape[0], 1, h, w), dtype=image.dtype, device=image.device)
    diff = torch.empty_like(image)
    for k, (dy, dx) in enumerate(offsets):
        torch.sub(padded[..., p + dy:p + dy + h, p + dx:p + dx + w], image, out=diff)
        diff.square_()
        torch.sum(diff, 1, keepdim=True, out=out[k])
        out[k].mul_(-1.0 / (2 * sigma_color ** 2)).sub_((dy * dy + dx * dx) / (2 * sigma_space ** 2))
    return out.exp_()


def weighted_median(values: Tensor, weights: Tensor, precision: float) -> Tensor:
    """The weighted median over dim 0 of ``values`` / ``weights (K, ...)`` (weights > 0) → ``(...)``:
    bisection on the value down to ``precision``, then the smallest value above the bracket.

    Each step writes into buffers made once (compare into a float buffer, multiply by the weights in
    place, sum into a second buffer): fresh ``K``-plane temporaries per step cost about 5× as much on a
    CPU (each one a new large allocation, page-faulted in)."""
    lo = values.amin(0) - precision  # F(lo) = 0 < half
    hi = values.amax(0)  # F(hi) = total >= half
    half = weights.sum(0) / 2
    steps = max(0, math.ceil(math.log2(max(float((hi - lo).max()), precision) / precision)))
    buf = torch.empty_like(weights)
    below, mid = torch.empty_like(half), torch.empty_like(half)
    reached = torch.empty(half.shape, dtype=torch.bool, device=half.device)
    for _ in range(steps):
        torch.add(lo, hi, out=mid).mul_(0.5)
        torch.le(values, mid, out=buf)  # 1.0 where the value is at most mid
        buf.mul_(weights)
        torch.sum(buf, 0, out=below)
        torch.ge(below, half, out=reached)
        hi = torch.where(reached, mid, hi)
        lo = torch.where(reached, lo, mid)
    above = torch.where(values > lo, values, torch.full_like(values, float("inf")))
    return above.amin(0)


def guided_median(disp: Tensor, image: Tensor, radius: int = 3, dilation: int = 3, sigma_color: float = 0.1,
                  sigma_space: float = 7.0, precision: float = 0.05, strip: int | None = None,
                  neighbour_weight: Tensor | None = None) -> Tensor:
    """``disp (B, 1, H, W)`` px, ``image (B, C, H, W)`` in [0, 1] → ``(B, 1, H, W)`` px (the module doc),
    ``strip`` rows at a time (each with its window's rows above and below; None: about
    :data:`STRIP_PIXELS` pixels per strip). ``neighbour_weight (B, 1, H, W)`` > 0, optional: each
    neighbour's weight is also multiplied by its value there (e.g. a confidence: trusted neighbours
    count more)."""
    if disp.dim() != 4 or disp.shape[1] != 1 or image.dim() != 4 or image.shape[-2:] != disp.shape[-2:] \
            or image.shape[0] != disp.shape[0]:
        raise ValueError(f"guided_median expects disp (B, 1, H, W) and image (B, C, H, W) of one size, got "
                         f"{tuple(disp.shape)} and {tuple(image.shape)}")
    if neighbour_weight is not None and neighbour_weight.shape != disp.shape:
        raise ValueError(f"guided_median's neighbour_weight must have disp's shape {tuple(disp.shape)}, got "
                         f"{tuple(neighbour_weight.shape)}")
    dtype = torch.promote_types(disp.dtype, torch.float32)
    disp, image = disp.to(dtype), image.to(dtype)
    h, w = disp.shape[-2:]
    p = radius * dilation
    if strip is None:
        strip = max(1, STRIP_PIXELS // (w * disp.shape[0]))
    out = []
    for y0 in range(0, h, strip):
        y1 = min(h, y0 + strip)
        a, b = max(0, y0 - p), min(h, y1 + p)  # the strip with its window's context rows
        # (K, B, 1, rows, W): the window's values in the weights' layout
        vals = dilated_window(disp[..., a:b, :], 2 * radius + 1, dilation).transpose(0, 1).unsqueeze(2)
        vals = vals[..., y0 - a:y1 - a, :]
        with torch.no_grad():
            wts = window_weights(image[..., a:b, :], radius, dilation, sigma_color, sigma_space)[..., y0 - a:y1 - a, :]
            if neighbour_weight is not None:
                nw = dilated_window(neighbour_weight[..., a:b, :].to(dtype), 2 * radius + 1, dilation)
                wts = wts * nw.transpose(0, 1).unsqueeze(2)[..., y0 - a:y1 - a, :].clamp(min=1e-6)
            med = weighted_median(vals.detach(), wts, precision)
        # the chosen value keeps its gradient: pick the window value equal to the median
        pick = (vals.detach() == med.unsqueeze(0)).float().argmax(0, keepdim=True)
        out.append(vals.gather(0, pick).squeeze(0))
    return torch.cat(out, -2)


class GuidedMedian(nn.Module):
    """:func:`guided_median` as a module (no parameters): ``(disp (B,1,H,W) px, left (B,C,H,W) in [0, 1]
    [, neighbour_weight (B,1,H,W)]) → (B,1,H,W) px``. :class:`~frsnet.models.frsnet.FRSNet` applies it last, in eval mode."""

    def __init__(self, radius: int = 3, dilation: int = 3, sigma_color: float = 0.1, sigma_space: float = 7.0,
                 precision: float = 0.05, strip: int | None = None) -> None:
        super().__init__()
        if radius < 1 or dilation < 1 or (strip is not None and strip < 1):
            raise ValueError(f"guided median needs radius, dilation and strip >= 1, got radius={radius}, "
                             f"dilation={dilation}, strip={strip}")
        if not sigma_color > 0 or not sigma_space > 0 or not precision > 0:
            raise ValueError(f"guided median needs sigma_color, sigma_space and precision > 0, got "
                             f"{sigma_color}, {sigma_space}, {precision}")
        self.radius, self.dilation, self.strip = int(radius), int(dilation), None if strip is None else int(strip)
        self.sigma_color, self.sigma_space, self.precision = float(sigma_color), float(sigma_space), float(precision)

    def forward(self, disp: Tensor, left: Tensor, neighbour_weight: Tensor | None = None) -> Tensor:
        return guided_median(disp, left, self.radius, self.dilation, self.sigma_color, self.sigma_space,
                             self.precision, self.strip, neighbour_weight)

    def extra_repr(self) -> str:
        return (f"radius={self.radius}, dilation={self.dilation}, sigma_color={self.sigma_color}, "
                f"sigma_space={self.sigma_space}, precision={self.precision}")
