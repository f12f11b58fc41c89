"""Functional kernels. Each has a slow explicit-loop reference in ``tests/``."""
from .cost_volume import concat_volume, correlation_volume, hypotheses
from .regression import soft_argmin
from .warp import warp

__all__ = ["hypotheses", "correlation_volume", "concat_volume", "soft_argmin", "warp"]
