"""Evaluation: disparity metrics and their aggregation, KITTI-style error maps, the OpenCV SGBM
baseline, and the loop behind ``frsnet evaluate``.

``from frsnet.eval import compute_metrics, MetricAccumulator`` is cheap; SGBM (``frsnet.eval.sgbm``)
imports OpenCV only when it runs.
"""
from __future__ import annotations

from .metrics import METRICS, ErrorCounts, MetricAccumulator, compute_metrics, error_counts, error_map

__all__ = ["METRICS", "ErrorCounts", "MetricAccumulator", "compute_metrics", "error_counts", "error_map"]
