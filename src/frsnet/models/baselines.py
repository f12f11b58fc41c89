"""Single-scale baselines built from FRSNet's own parts, for side-by-side efficiency comparisons.

``aanet`` is AANet+ (Xu & Zhang, CVPR 2020; the "AANet" row of the paper's Table 3, 8.4 M
parameters there) expressed as an FRSNet with **one** iCFR scale, 1/3:

* features: our :class:`FeatureExtractor` (GANet-style stacked hourglass, AANet+'s choice); only its
  1/3 output is used. As in AANet+'s feature pyramid, the 1/6 and 1/12 features are *derived from the
  1/3 features* by the head (1×1 conv to 32 channels, then 3×3 stride-2 convs to 64 and 128 channels),
  not taken from the extractor's own 1/6 / 1/12 outputs.
* cost volumes: plain (non-symmetric, non-residual) correlation at 1/3, 1/6, 1/12 with
  hypotheses ``0 … D−1``, ``D = 64 / 32 / 16`` (192 px at full resolution).
* aggregation: six adaptive-aggregation modules (ISA + CSA), the last three with modulated
  deformable ISA convolutions (:class:`~frsnet.models.heads.aa.AAHead`), soft-argmin at each level.
* refinement: the same two-stage :class:`HourglassRefinement` as FRSNet-AA (AANet+'s).

With a single scale the iCFR loop starts from ``disp = 0`` and does not warp the right features, so
the head's output *is* the absolute disparity — exactly AANet's single-scale matching.
``max_disparity`` by FRSNet's formula is ``(64 − 1) · 3 = 189`` px (the largest hypothesis; AANet
quotes its ``max_disp = 192`` = 64 · 3).
"""
from __future__ import annotations

from collections.abc import Sequence

from frsnet.registry import register_model

from .features import FeatureExtractor
from .frsnet import FRSNet
from .heads.aa import AAHead
from .refinement import HourglassRefinement

#: AANet's only matching scale (1/3 of the input).
AANET_SCALE = 3


def build_aanet(
    num_disp: int = 64,
    refinement: bool = True,
    channels: Sequence[int] = (32, 48, 64, 96, 128),
    pyramid_channels: Sequence[int] = (32, 64, 128),
    num_modules: int = 6,
    num_deformable: int = 3,
    deformable_features: bool = True,
    deformable_refinement: bool = True,
    refinement_channels: Sequence[int] = (16, 32, 48, 64, 96),
    deformable_refinement_start: bool = False,
) -> FRSNet:
    """AANet(+) from our parts: one AAHead at 1/3 with ``num_disp`` (D at 1/3; 1/6 and 1/12 get D/2, D/4).

    ``refinement_channels`` defaults to FRSNet-AA's so that both models share the identical refinement.
    """
    if num_disp < 4 or num_disp % 4:
        raise ValueError(f"num_disp must be a positive multiple of 4 (levels use D, D/2, D/4), got {num_disp}")
    extractor = FeatureExtractor(tuple(channels), deformable=deformable_features)
    head = AAHead(
        extractor.channels[AANET_SCALE],
        num_disp,
        pyramid_channels=tuple(pyramid_channels),
        num_modules=num_modules,
        num_deformable=num_deformable,
        symmetric=False,  # hypotheses 0 … D−1: absolute disparity, nothing to be residual to
    )
    ref = (
        HourglassRefinement(tuple(refinement_channels), deformable=deformable_refinement,
                            deformable_start=deformable_refinement_start)
        if refinement
        else None
    )
    return FRSNet(extractor, {AANET_SCALE: head}, ref)


@register_model
def aanet(**kwargs) -> FRSNet:
    """AANet+ baseline (paper Table 3 "AANet"): single scale 1/3, D = 64/32/16, max_disparity 189 px."""
    return build_aanet(**kwargs)


_TINY = dict(
    num_disp=8,
    channels=(8, 8, 12, 12, 16),
    pyramid_channels=(8, 8, 8),
    num_modules=2,
    num_deformable=1,
    refinement_channels=(8, 8, 8, 8, 8),
)


@register_model(test_only=True)
def aanet_tiny(**kwargs) -> FRSNet:
    """A tiny AANet for tests (same structure, tiny widths, D = 8/4/2)."""
    return build_aanet(**{**_TINY, **kwargs})
