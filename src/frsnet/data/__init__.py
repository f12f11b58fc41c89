"""Datasets (SceneFlow, KITTI, Middlebury, folders, index manifests, Motorcycle), the synthetic stereo
generator and augmentation. Items are dicts as fixed in docs/contracts.md.

Names are resolved lazily so that ``import frsnet.data`` stays cheap.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "build_dataset": "datasets",
    "SceneFlowDataset": "datasets",
    "KITTIDataset": "datasets",
    "MiddleburyDataset": "datasets",
    "FolderDataset": "datasets",
    "MotorcycleDataset": "datasets",
    "IndexDataset": "index",
    "DATASETS": "datasets",
    "SyntheticStereoDataset": "synthetic",
    "Compose": "transforms",
    "RandomCrop": "transforms",
    "ColorJitter": "transforms",
    "RandomVerticalFlip": "transforms",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
