"""Registered FRSNet-AA presets. Each is a few lines over :func:`build_frsnet_aa`."""
from __future__ import annotations

from collections.abc import Sequence

from frsnet.registry import register_model

from .features import FeatureExtractor
from .frsnet import FRSNet
from .heads.aa import AAHead
from .propagation import Propagation
from .refinement import HourglassRefinement
from .upsample import GuidedUpsample

UPSAMPLE_MODES = ("bilinear", "guided")


def _per_scale(value, scales: Sequence[int], what: str) -> list[int]:
    if isinstance(value, int):
        return [value] * len(scales)
    value = list(value)
    if len(value) != len(scales):
        raise ValueError(f"{what} needs one entry per scale {tuple(scales)}, got {value}")
    return [int(v) for v in value]


def icfr_scales(scales: Sequence[int]) -> list[int]:
    """Distinct iCFR scales, coarse → fine; ``ValueError`` for one the extractor does not produce."""
    scales = sorted({int(s) for s in scales}, reverse=True)
    bad = [s for s in scales if s not in FeatureExtractor.scales]
    if bad:
        raise ValueError(f"scales {bad} are not extractor scales {FeatureExtractor.scales}")
    return scales


def build_frsnet_aa(
    scales: Sequence[int] = (24, 12, 6, 3),
    num_disp: int | Sequence[int] = 8,
    symmetric: bool = True,
    refinement: bool = True,
    channels: Sequence[int] = (32, 48, 64, 96, 128),
    pyramid_channels: Sequence[int] = (32, 64, 128),
    num_modules: int = 6,
    num_deformable: int = 3,
    deformable_features: bool = True,
    deformable_refinement: bool = True,
    refinement_channels: Sequence[int] = (16, 32, 48, 64, 96),
    deformable_refinement_start: bool = False,
    upsample: str = "bilinear",
    propagate: Sequence[int] = (),
    zero_init_residual: bool = False,
) -> FRSNet:
    """FRSNet with AAHeads (paper §3.6).

    ``scales``: iCFR scales as down-sampling factors (any subset of 3, 6, 12, 24; AA drops 48 because
    its nested pyramid needs two levels below). ``num_disp``: D_cv per scale (int or one per scale).
    ``upsample``: how the loop brings a disparity to the next finer scale, ``"bilinear"`` (the paper)
    or ``"guided"`` (a learnt convex combination of the coarse neighbours, frsnet/models/upsample.py).
    ``propagate``: scales (below the coarsest) that bring the coarser map to their grid by candidate
    propagation instead (no parameters, frsnet/models/propagation.py), e.g. ``(6, 3)``; with bilinear
    up-sampling only. ``zero_init_residual``: the heads' aggregation modules start as (nearly) the
    identity (:class:`~frsnet.models.heads.aa.AdaptiveAggregation`); only a fresh model's initial weights change.
    """
    if upsample not in UPSAMPLE_MODES:
        raise ValueError(f"upsample must be one of {UPSAMPLE_MODES}, got {upsample!r}")
    scales = icfr_scales(scales)
    ds = _per_scale(num_disp, scales, "num_disp")
    extractor = FeatureExtractor(tuple(channels), deformable=deformable_features)
    heads = {
        s: AAHead(extractor.channels[s], d, pyramid_channels=tuple(pyramid_channels), num_modules=num_modules,
                  num_deformable=num_deformable, symmetric=symmetric, zero_init_residual=zero_init_residual)
        for s, d in zip(scales, ds)
    }
    ref = (
        HourglassRefinement(tuple(refinement_channels), deformable=deformable_refinement,
                            deformable_start=deformable_refinement_start)
        if refinement
        else None
    )
    ups = {s: GuidedUpsample(extractor.channels[s]) for s in scales[1:]} if upsample == "guided" else None
    if propagate and upsample != "bilinear":
        raise ValueError(f"propagate replaces bilinear up-sampling: it needs upsample='bilinear', got {upsample!r}")
    prop = {int(s): Propagation() for s in propagate} or None
    return FRSNet(extractor, heads, ref, upsamplers=ups, propagation=prop)


@register_model
def frsnet_aa(**kwargs) -> FRSNet:
    """FRSNet-AA, paper Table 3: scales 1/24 … 1/3, D_cv = 8, D_max = 180 px."""
    return build_frsnet_aa(**kwargs)


_TINY = dict(
    channels=(8, 8, 12, 12, 16),
    pyramid_channels=(8, 8, 8),
    num_disp=4,
    num_modules=2,
    num_deformable=1,
    refinement_channels=(8, 8, 8, 8, 8),
)


@register_model(test_only=True)
def frsnet_aa_tiny(**kwargs) -> FRSNet:
    """A few-thousand-parameter FRSNet-AA for tests (same structure, tiny widths)."""
    return build_frsnet_aa(**{**_TINY, **kwargs})


_FAST = dict(
    refinement_channels=(8, 16, 24, 32, 48),
    deformable_features=False,
    deformable_refinement=False,
    num_deformable=0,
)


@register_model
def frsnet_aa_fast(**kwargs) -> FRSNet:
    """CPU-first FRSNet-AA: same iCFR heads and D_cv (D_max = 180 px), no deformable convs and a
    narrow refinement hourglass. On 2 CPU cores at 384×1248 it runs about 2× faster than
    ``frsnet_aa`` (docs/foundation.md); deformable sampling and the full-resolution refinement are
    where a CPU spends its time.
    """
    return build_frsnet_aa(**{**_FAST, **kwargs})


@register_model(test_only=True)
def frsnet_aa_fast_tiny(**kwargs) -> FRSNet:
    """Tiny ``frsnet_aa_fast`` for tests."""
    return build_frsnet_aa(**{**_TINY, **_FAST, "refinement_channels": (8, 8, 8, 8, 8), **kwargs})
