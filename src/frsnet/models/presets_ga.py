"""Registered guided-aggregation models: FRSNet-GA (paper Table 3) and the GANet-deep baseline."""
from __future__ import annotations

from collections.abc import Sequence

from frsnet.registry import register_model

from .baselines_ga import GANetDeepHead
from .features import FeatureExtractor
from .frsnet import FRSNet
from .heads.ga import GAHead
from .presets import _per_scale, icfr_scales
from .refinement import HourglassRefinement


def build_frsnet_ga(
    scales: Sequence[int] = (48, 24, 12, 6, 3),
    num_disp: int | Sequence[int] = 4,
    symmetric: bool = True,
    refinement: bool = True,
    channels: Sequence[int] = (32, 48, 64, 96, 128),
    head_channels: int | Sequence[int] = 16,
    num_sga: int = 2,
    extra_sga: bool = True,
    lga_iterations: int = 3,
    guidance_hidden: int = 32,
    deformable_features: bool = False,
    deformable_refinement: bool = True,
    refinement_channels: Sequence[int] = (16, 32, 48, 64, 96),
    guidance_groups: int | None = None,
    guidance_kernel: int = 3,
) -> FRSNet:
    """FRSNet with GAHeads (paper §3.5). ``scales``: any subset of 3, 6, 12, 24, 48 (coarse → fine
    order is taken care of); ``num_disp``: D_cv per scale (int or one per scale); ``head_channels``:
    the 3D aggregation width (int or one per scale, coarse → fine);
    ``guidance_groups`` / ``guidance_kernel``: the guidance weight heads (``GAHead``);
    ``extra_sga`` / ``lga_iterations``: the paper's two improvements (on by default).
    The extractor is GANet's (no deformable convs, ``deformable_features=False``); the refinement
    is FRSNet's AANet+-style hourglass (deformable)."""
    scales = icfr_scales(scales)
    ds = _per_scale(num_disp, scales, "num_disp")
    hcs = _per_scale(head_channels, scales, "head_channels")
    extractor = FeatureExtractor(tuple(channels), deformable=deformable_features)
    heads = {
        s: GAHead(extractor.channels[s], d, symmetric=symmetric, channels=hc, num_sga=num_sga,
                  extra_sga=extra_sga, lga_iterations=lga_iterations, guidance_hidden=guidance_hidden,
                  guidance_groups=guidance_groups, guidance_kernel=guidance_kernel)
        for s, d, hc in zip(scales, ds, hcs)
    }
    ref = HourglassRefinement(tuple(refinement_channels), deformable=deformable_refinement) if refinement else None
    return FRSNet(extractor, heads, ref)


def build_ganet_deep(
    num_disp: int = 64,
    channels: Sequence[int] = (32, 48, 64, 96, 128),
    aggregation_channels: Sequence[int] = (32, 48, 64, 96),
    guidance_hidden: Sequence[int] = (32, 48),
    refinement: bool = False,
    deformable_features: bool = False,
    refinement_channels: Sequence[int] = (16, 32, 48, 64, 96),
) -> FRSNet:
    """GANet-deep as a one-scale FRSNet: ``num_disp`` hypotheses ``0 … D−1`` at 1/3 (64 → 189 px
    reach, GANet's 192 px range), GANet-deep's aggregation, then bilinear ×3 (``refinement=False``,
    as in GANet) or FRSNet's refinement."""
    extractor = FeatureExtractor(tuple(channels), deformable=deformable_features)
    head = GANetDeepHead(extractor.channels[3], num_disp, symmetric=False, channels=tuple(aggregation_channels),
                         guidance_hidden=tuple(guidance_hidden))
    ref = HourglassRefinement(tuple(refinement_channels), deformable=False) if refinement else None
    return FRSNet(extractor, {3: head}, ref)


@register_model
def frsnet_ga(**kwargs) -> FRSNet:
    """FRSNet-GA, paper Table 3: scales 1/48 … 1/3, D_cv = 4, D_max = 186 px, refinement on."""
    return build_frsnet_ga(**kwargs)


_GA_FAST = dict(
    guidance_groups=4,
    head_channels=(16, 16, 16, 8, 8),
    deformable_refinement=False,
    refinement_channels=(8, 16, 24, 32, 48),
)


@register_model
def frsnet_ga_fast(**kwargs) -> FRSNet:
    """CPU-first FRSNet-GA: the same five GAHeads and D_max = 186 px, with four SGA weight sets per
    layer (each shared by 4 of the 16 aggregation channels, or 2 of the 8), an 8-channel aggregation at
    1/6 and 1/3, and ``frsnet_aa_fast``'s narrow non-deformable refinement. Its time and accuracy
    against ``frsnet_ga`` and ``ganet_deep``: docs/ga.md.
    """
    return build_frsnet_ga(**{**_GA_FAST, **kwargs})


@register_model(test_only=True)
def frsnet_ga_fast_tiny(**kwargs) -> FRSNet:
    """Tiny ``frsnet_ga_fast`` for tests (groups of 2 of its 4 aggregation channels, 2 at the fine scales)."""
    tiny = dict(channels=(8, 8, 12, 12, 16), guidance_hidden=8, head_channels=(4, 4, 4, 2, 2), guidance_groups=2,
                refinement_channels=(8, 8, 8, 8, 8))
    return build_frsnet_ga(**{**_GA_FAST, **tiny, **kwargs})


@register_model(test_only=True)
def frsnet_ga_tiny(**kwargs) -> FRSNet:
    """A tiny FRSNet-GA for tests (same structure, small widths)."""
    tiny = dict(channels=(8, 8, 12, 12, 16), head_channels=4, guidance_hidden=8, refinement_channels=(8, 8, 8, 8, 8))
    return build_frsnet_ga(**{**tiny, **kwargs})


@register_model
def ganet_deep(**kwargs) -> FRSNet:
    """GANet-deep baseline: single scale 1/3, D = 64 (192 px), 7 SGA blocks, LGA regression."""
    return build_ganet_deep(**kwargs)


@register_model(test_only=True)
def ganet_deep_tiny(**kwargs) -> FRSNet:
    """A tiny GANet-deep for tests (D = 8 at 1/3, small widths)."""
    tiny = dict(num_disp=8, channels=(8, 8, 12, 12, 16), aggregation_channels=(4, 6, 8, 8), guidance_hidden=(8, 8))
    return build_ganet_deep(**{**tiny, **kwargs})
