"""Left-right check: predict both views, and let their agreement steer the occlusion fill and the median.

A classical matcher's left-right check (SGBM's ``disp12MaxDiff``) predicts the right view's disparity
too and distrusts a left pixel whose match in the right view does not point back:

    d_R       = the model on the mirrored pair (:func:`~frsnet.models.confidence.right_disparity`)   (B, 1, H, W) px
    diff(x)   = |d_L(x) − d_R(x − d_L(x))|    (bilinear look-up; ∞ where the match leaves the image)
    fill      = each row's left border band (:func:`~frsnet.models.occlusion_fill.fill_left_border`),
                then the pixels with ``diff > tol``, grown along the row, take the smaller of their
                row's nearest trusted values (:func:`~frsnet.models.occlusion_fill.fill_background`)
    median    = the guided median with each neighbour's weight times ``exp(−diff / scale)`` (diff of
                the filled map): neighbours both views agree on count more

The same two steps as the default pipeline's :class:`~frsnet.models.occlusion_fill.OcclusionFill` and
:class:`~frsnet.models.guided_median.GuidedMedian` (their settings are taken from the wrapped
FRSNet; a step that is off there stays off here), with the independent evidence of the second view
in place of the left map's own visibility. About twice the time of the model alone. On devval
(docs/model-card.md, session 17) it lowers Middlebury bad-3, KITTI D1 and ETH3D bad-3 together;
``tol = 3 px`` and ``scale = 8 px`` were chosen there, one setting for every pair.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from .confidence import lr_difference, right_disparity
from .occlusion_fill import dilate_rows, fill_background, fill_left_border
from .passes import without_postprocessing

LR_TOLERANCE_PX = 3.0
"""Left-right difference (px) above which a pixel is refilled from its row's trusted neighbours."""
LR_WEIGHT_SCALE_PX = 8.0
"""Left-right difference (px) at which a neighbour's weight in the median drops to 1/e."""
MAX_DIFF_PX = 50.0
"""Differences are capped here before the weight (a match that leaves the image weighs ``exp(−50/scale)``)."""


def find_frsnet(model) -> nn.Module | None:
    """The first module inside ``model`` (itself included) with the FRSNet final steps, or ``None``
    (also for a matcher that is not an ``nn.Module``)."""
    if not isinstance(model, nn.Module):
        return None
    for m in model.modules():
        if hasattr(m, "guided_median") and hasattr(m, "occlusion_fill"):
            return m
    return None


def lr_fill(disp: Tensor, disp_right: Tensor, margin: float = 10.0, tol: float = LR_TOLERANCE_PX,
            dilation: int = 1) -> Tensor:
    """``disp, disp_right (B, 1, H, W)`` px → ``(B, 1, H, W)`` px: the left border band filled, then the
    pixels whose left-right difference exceeds ``tol`` (or whose match leaves the image), grown by
    ``dilation`` px along the row, filled from their row's background (the module doc)."""
    diff, _ = lr_difference(disp, disp_right)
    disp = fill_left_border(disp, margin)
    return fill_background(disp, dilate_rows(diff > tol, dilation))


def lr_weight(disp: Tensor, disp_right: Tensor, scale: float = LR_WEIGHT_SCALE_PX) -> Tensor:
    """``(B, 1, H, W)`` in (0, 1]: ``exp(−min(diff, MAX_DIFF_PX) / scale)`` of the two maps."""
    diff, _ = lr_difference(disp, disp_right)
    return torch.exp(-diff.clamp(max=MAX_DIFF_PX) / scale)


class LeftRightCheck(nn.Module):
    """Wrap a stereo model (an FRSNet, its two passes, its tiles) so that its map is checked against the
    right view's (the module doc).

    Args:
        model: ``(B,3,H,W) x2 -> (B,1,H,W)`` px, in eval mode. Inside it, the FRSNet's occlusion fill
            and guided median (if on) are replaced by their left-right versions; a model without
            them returns its own map (and the right view's, for a confidence).
        tol: :data:`LR_TOLERANCE_PX`. scale: :data:`LR_WEIGHT_SCALE_PX`.

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] → ``(B, 1, H, W)`` px.
    """

    def __init__(self, model: nn.Module, tol: float = LR_TOLERANCE_PX, scale: float = LR_WEIGHT_SCALE_PX) -> None:
        super().__init__()
        if not tol > 0 or not scale > 0:
            raise ValueError(f"left-right check needs tol > 0 and scale > 0 px, got tol={tol}, scale={scale}")
        self.model, self.tol, self.scale = model, float(tol), float(scale)
        self.train(False)

    def forward_all(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor | None, Tensor]:
        """``(disp, seed, disp_right)``: the checked left map, the seed it started from (``None`` for a
        model without one) and the right view's map, each ``(B, 1, H, W)`` px."""
        if self.training:
            raise RuntimeError("LeftRightCheck is an inference wrapper; train the wrapped model itself")
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        net = find_frsnet(self.model)
        fill = getattr(net, "occlusion_fill", None)
        median = getattr(net, "guided_median", None)
        with without_postprocessing(net, ("occlusion_fill", "guided_median")):
            if hasattr(self.model, "forward_with_seed"):
                disp, seed = self.model.forward_with_seed(left, right)
            else:
                disp, seed = self.model(left, right), None
            disp_right = right_disparity(self.model, left, right).float()
        disp = disp.float()
        if fill is not None:
            disp = lr_fill(disp, disp_right, fill.margin, self.tol, fill.dilation)
        if median is not None:
            disp = median(disp, left, neighbour_weight=lr_weight(disp, disp_right, self.scale))
        return disp, seed, disp_right

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        return self.forward_all(left, right)[0]

    def extra_repr(self) -> str:
        return f"tol={self.tol}, scale={self.scale}"
