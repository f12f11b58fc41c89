"""SGBM where it is sure, the network everywhere else (``frsnet predict --hybrid sgbm``).

OpenCV's SGBM in 3-way mode rejects pixels that fail its uniqueness test, its left-right check or
its speckle filter (about a quarter of devval's pixels: occlusions, textureless and repetitive
regions); a benchmark fills them row-wise from the background. :class:`SGBMHybrid` keeps SGBM's
value where it did not reject the pixel and takes the network's (three passes by default) where it did::

    out = where(sgbm_rejected, network(left, right), sgbm(left, right))

Measured on ``../shared/devval`` with the round-5 ``frsnet_aa_fast`` (docs/model-card.md, session 6):
KITTI D1 7.0 → 6.1 %, ETH3D bad-3 3.5 → 2.2 % against SGBM with its background fill, Middlebury bad-3
16.0 → 19.4 % (worse: there SGBM's background fill of occlusions beats the network).

:class:`GatedSGBMHybrid` (``--hybrid gated``) turns the roles round: the network's map stays, and SGBM
overrules it only where SGBM accepted the pixel, contradicts the map by more than 3 px, and the
network's own confidence (:class:`~frsnet.models.confidence.WithConfidence`) is below 1/e::

    out = where(sgbm_accepted & (|d − sgbm| > 3 px) & (conf < 1/e), sgbm, d)

SGBM's range comes from the network's estimate (:func:`~frsnet.eval.sgbm.range_for`). On devval with
the round-22 file it is the most accurate map on Middlebury, KITTI and ETH3D at once (docs/predict.md).

``hybrid="auto"`` (the default of ``frsnet predict``, ``frsnet evaluate`` and ``frsnet.predict`` since
session 23) is ``"gated"`` where it costs little and was measured — an FRSNet on a CPU device with
OpenCV importable, and no option that excludes it — and no hybrid elsewhere (:func:`resolve_hybrid`).
"""
from __future__ import annotations

import math

import torch
from torch import Tensor, nn

GATE = math.exp(-1.0)
"""``--hybrid gated``: SGBM may overrule pixels whose confidence is below this — the geometric mean of the
cues at 1/e, i.e. every cue on average at its own 1/e scale (photometric error 0.05, ZNCC 0.37, 1 px of
left-right or two-pass disagreement)."""
TOLERANCE_PX = 3.0
"""``--hybrid gated``: SGBM contradicts the map where they differ by more than this (px, the bad-3 tolerance)."""


AUTO_MAX_PIXELS = 4_000_000
"""``hybrid="auto"``: pairs above this many pixels (about 2600×1500; 1080p is 2.1 M) get the network's map.
The gate was measured on pairs up to 0.5 M pixels (devval, Motorcycle); SGBM's time grows with pixels ×
range, so at 4K it would add a large share of the network's time, and its confidence cues run on the
whole pair, outside the memory bound that tiling keeps (docs/scaling.md)."""

HYBRIDS = ("auto", "none", "sgbm", "gated")
"""The values of ``--hybrid`` / ``hybrid=`` (``None`` is ``"none"`` in the API)."""


def opencv_available() -> bool:
    """Whether ``cv2`` (opencv-python-headless, a dependency) can be imported, without importing it."""
    import importlib.util

    return importlib.util.find_spec("cv2") is not None


def resolve_hybrid(hybrid: str | None, device: torch.device, model: nn.Module | None, *,
                   excluded: bool = False) -> str | None:
    """The hybrid that runs: ``None`` (the network's map), ``"sgbm"`` or ``"gated"``.

    ``"auto"`` is ``"gated"`` when all of these hold, else ``None``:

    * ``device`` is a CPU: there SGBM and the confidence cues add at most ~7 % to the network's time
      (Motorcycle, 500×741, one thread: 4.77 → 5.09 s and 4.65 → 4.44 s in two runs; docs/predict.md),
      where on a GPU the CPU-bound SGBM would take several times the network's milliseconds;
    * ``model`` is an FRSNet (``pad_multiple``; inside pass or tiling wrappers too): the gate's
      threshold was measured with FRSNet's confidence cues only;
    * OpenCV is importable (:func:`opencv_available`);
    * nothing the caller asked for excludes it (``excluded``: a seed, a returned confidence, a video
      sequence, an exported-graph backend).

    Pairs above :data:`AUTO_MAX_PIXELS` then get the network's map: build the hybrid with
    ``max_pixels=AUTO_MAX_PIXELS`` when ``hybrid`` was ``"auto"`` (:func:`frsnet.api.with_hybrid`).

    Any other value is returned as given (``"none"`` as ``None``); unknown values raise ``ValueError``.
    """
    if hybrid is None or hybrid == "none":
        return None
    if hybrid not in HYBRIDS:
        raise ValueError(f"unknown hybrid {hybrid!r}; choose from {', '.join(HYBRIDS)}")
    if hybrid != "auto":
        return hybrid
    if excluded or device.type != "cpu" or model is None:  # None: no torch model (an exported graph)
        return None
    frsnet = any(hasattr(m, "pad_multiple") for m in model.modules())
    return "gated" if frsnet and opencv_available() else None


class SGBMHybrid(nn.Module):
    """Per pixel: SGBM's disparity where SGBM kept it, ``model``'s where SGBM rejected it.

    Args:
        model: any disparity network in inference convention (``(B,3,H,W) x2 -> (B,1,H,W)`` px),
            e.g. a :class:`~frsnet.models.passes.TwoPass`.
        matcher: a :class:`~frsnet.eval.sgbm.SGBMMatcher` (its search range bounds what SGBM can keep).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] (or uint8) → ``(B, 1, H, W)`` px (eval mode only).
    ``last_kept``: ``(B, 1, H, W)`` bool, where the last call kept SGBM's value.
    """

    def __init__(self, model: nn.Module, matcher) -> None:
        super().__init__()
        self.model, self.matcher = model, matcher
        self.last_kept: Tensor | None = None
        self.train(model.training)

    @property
    def max_disparity(self) -> float:
        return max(float(getattr(self.model, "max_disparity", 0.0)), float(self.matcher.num_disparities))

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        if self.training:
            raise RuntimeError("SGBMHybrid is an inference wrapper; train the wrapped model itself")
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        sgbm, kept = [], []
        for lft, rgt in zip(left, right):  # SGBM first: a too-narrow pair fails before the network runs
            d, invalid = self.matcher.compute(lft, rgt)
            sgbm.append(torch.from_numpy(d))
            kept.append(torch.from_numpy(~invalid))
        s = torch.stack(sgbm)[:, None].to(left.device)
        k = torch.stack(kept)[:, None].to(left.device)
        net = self.model(left, right).float()
        self.last_kept = k
        return torch.where(k, s, net)


class GatedSGBMHybrid(nn.Module):
    """The network's map, overruled by SGBM where SGBM is sure, disagrees and the network is unsure.

    Args:
        model: any disparity network in inference convention (e.g. three passes).
        lr_check: wrap it in :class:`~frsnet.models.left_right.LeftRightCheck` (unless it is one
            already), so the map uses the check and the confidence its left-right term.
        gate: confidence below which SGBM may overrule (:data:`GATE`).
        tolerance: px; SGBM contradicts where ``|d − sgbm|`` exceeds it (:data:`TOLERANCE_PX`).
        max_pixels: pairs with more pixels (``H × W``) get the model's own map, without the cues or
            SGBM (``None``: no limit; ``hybrid="auto"`` uses :data:`AUTO_MAX_PIXELS`).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] (or uint8) → ``(B, 1, H, W)`` px (eval mode only).
    ``last_overruled``: ``(B, 1, H, W)`` bool, where the last call took SGBM's value.
    """

    def __init__(self, model: nn.Module, lr_check: bool = False, gate: float = GATE,
                 tolerance: float = TOLERANCE_PX, max_pixels: int | None = None) -> None:
        super().__init__()
        from frsnet.eval.sgbm import _require_cv2

        from .confidence import WithConfidence

        _require_cv2()
        if not 0.0 <= gate <= 1.0 or not tolerance >= 0.0:
            raise ValueError(f"gate must lie in [0, 1] and tolerance be >= 0 px, got {gate} and {tolerance}")
        self.confidence = WithConfidence(model, lr_check=lr_check)  # in eval mode
        self.gate, self.tolerance = float(gate), float(tolerance)
        self.max_pixels = None if max_pixels is None else int(max_pixels)
        self.last_overruled: Tensor | None = None
        self.train(False)

    @property
    def model(self) -> nn.Module:
        """The wrapped network (a :class:`~frsnet.models.left_right.LeftRightCheck` with ``lr_check``)."""
        return self.confidence.model

    @property
    def max_disparity(self) -> float:
        return float(getattr(self.model, "max_disparity", 0.0))

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        if self.training:
            raise RuntimeError("GatedSGBMHybrid is an inference wrapper; train the wrapped model itself")
        from frsnet.eval.sgbm import sgbm_opinion

        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        if self.max_pixels is not None and left.shape[-2] * left.shape[-1] > self.max_pixels:
            disp = self.model(left, right).float()  # too large for the gate: the network's own map
            self.last_overruled = torch.zeros_like(disp, dtype=torch.bool)
            return disp
        disp, conf = self.confidence(left, right)
        other, accepted = sgbm_opinion(left, right, disp)
        overrule = accepted & ((disp - other).abs() > self.tolerance) & (conf < self.gate)
        self.last_overruled = overrule
        return torch.where(overrule, other, disp)
