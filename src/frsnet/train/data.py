"""Training data from a config section: the data set, its seeded augmentation, and batching.

:func:`build_data` turns a ``data:`` / ``val:`` section (docs/training.md) into a ``Dataset`` of
items ``{"left", "right": [3, H, W] float in [0, 1], "disp": [1, H, W] px (left view), "valid":
[1, H, W] bool, "name": str}``; :func:`collate` stacks them to ``[B, ...]``.
"""
from __future__ import annotations

import os

import numpy as np
import torch
from torch.utils.data import ConcatDataset, Dataset, Subset

_ITEM_KEYS = ("left", "right", "disp", "valid")


class Augmented(Dataset):
    """Applies ``transform(item, rng) -> item`` with ``rng = numpy.random.default_rng([seed, epoch, index])``.

    The augmentation of a sample depends only on ``(seed, epoch, index)``, not on what ran before it
    or in which worker: a resumed run sees the very same batches.
    """

    def __init__(self, base: Dataset, transform, seed: int = 0):
        self.base, self.transform, self.seed, self.epoch = base, transform, int(seed), 0

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, index: int) -> dict:
        rng = np.random.default_rng([self.seed, self.epoch, int(index)])
        return self.transform(self.base[index], rng)


def _make_transform(d: dict, train: bool):
    """Random crop, asymmetric colour jitter, vertical flip (``frsnet.data.transforms``), training only.

    ``color_jitter: null`` means on for real data and off for the synthetic generator (which already
    renders photometric differences between the views).
    """
    if not train:
        return None
    jitter = d.get("color_jitter")
    if jitter is None:
        jitter = str(d["name"]).lower() != "synthetic"
    parts = []
    from frsnet.data import transforms as T

    if d.get("crop") is not None:
        parts.append(T.RandomCrop(tuple(d["crop"])))
    if jitter:
        parts.append(T.ColorJitter())
    if d.get("vflip"):
        parts.append(T.RandomVerticalFlip(float(d["vflip"])))
    return T.Compose(parts) if parts else None


def build_data(d: dict, train: bool = True) -> Dataset:
    """A dataset from a ``data:`` / ``val:`` config section (see docs/training.md)."""
    name = str(d["name"]).lower()
    if name == "synthetic":
        from frsnet.data.synthetic import SyntheticStereoDataset

        ds: Dataset = SyntheticStereoDataset(size=tuple(d["size"]), length=int(d["length"]), seed=int(d["seed"]),
                                             mode=d.get("mode", "mixed"), max_disp=d.get("max_disp"),
                                             **(d.get("options") or {}))
    else:
        from frsnet.data.datasets import build_dataset

        if not d.get("root"):
            raise ValueError(f"data set {name!r} needs a root: set {'data' if train else 'val'}.root=DIR")
        opts = dict(d.get("options") or {})
        split = d.get("split")
        if name == "kitti":  # KITTI 2012 + 2015; root holds both (root/kitti2012, root/kitti2015)
            roots = opts.pop("roots", None) or [os.path.join(d["root"], "kitti2012"), os.path.join(d["root"], "kitti2015")]
            ds = ConcatDataset([build_dataset(f"kitti{y}", r, split=split, **opts) for y, r in zip((2012, 2015), roots)])
        else:
            ds = build_dataset(name, d["root"], split=split, **opts)
        limit = d.get("limit")
        if limit and int(limit) < len(ds):
            step = len(ds) / int(limit)
            ds = Subset(ds, [int(i * step) for i in range(int(limit))])
    transform = _make_transform(d, train)
    if transform is not None:
        ds = Augmented(ds, transform, seed=int(d.get("seed") or 0))
    if train and d.get("real"):
        ds = _mix_real(ds, d)
    return ds


def _mix_real(ds: Dataset, d: dict) -> Dataset:
    """``data.real`` (docs/training.md): a seeded fraction of the items replaced by windows of real pairs
    with ground truth (:class:`frsnet.data.mix.RealMix`), at the items' size (``data.crop`` or ``data.size``)."""
    from frsnet.data.mix import RealMix, real_pairs

    r = dict(d["real"])
    unknown = set(r) - {"sources", "prob", "scale", "top", "max_disp", "jitter"}
    if unknown:
        raise ValueError(f"data.real: unknown keys {sorted(unknown)}; use sources, prob, scale or top, max_disp, jitter")
    if r.get("scale") and r.get("top"):
        raise ValueError("data.real: set scale (resize factors) or top (px of the largest disparity), not both")
    size = d.get("crop") or d.get("size")
    if size is None:
        raise ValueError("data.real needs data.size or data.crop: the size of the real windows")
    max_disp = r.get("max_disp")
    if max_disp is None and d.get("max_disp") is not None:  # the recipe's top: [lo, hi] or one number
        md = d["max_disp"]
        max_disp = float(md[-1] if isinstance(md, (list, tuple)) else md)
    return RealMix(ds, real_pairs(r.get("sources") or ["auto"]), prob=float(r.get("prob", 0.2)), size=size,
                   scale=tuple(r.get("scale") or (0.25, 0.6)), max_disp=max_disp, top=r.get("top"),
                   seed=int(d.get("seed") or 0), jitter=bool(r.get("jitter", True)))


def synthetic_sources(ds: Dataset) -> str:
    """``"photos SRC, objects SRC"`` for a (wrapped) synthetic dataset, ``""`` for any other: what the
    ``auto`` options resolved to (a cache folder, or the fallback when it is missing)."""
    from frsnet.data.mix import RealMix
    from frsnet.data.synthetic import SyntheticStereoDataset

    real = ""
    while not isinstance(ds, SyntheticStereoDataset):
        if isinstance(ds, RealMix):
            real = f", {ds.prob:.0%} real windows of {len(ds.real)} pair(s)"
        inner = getattr(ds, "dataset", None) or getattr(ds, "base", None)
        if inner is None:
            return ""
        ds = inner
    return f"{ds.mode} pairs, photos {ds.photos}, objects {ds.objects}{real}"


def describe_data(d: dict) -> dict:
    keys = ("name", "root", "split", "size", "mode", "length", "seed", "max_disp", "crop", "crops", "limit", "options",
            "real")
    return {k: d.get(k) for k in keys if d.get(k) is not None}


def batch_crop(batch: dict, crops, rng: np.random.Generator) -> dict:
    """``batch`` (:func:`collate`'s ``[B, C, H, W]`` tensors) cut to one shape of ``crops`` (``[[h, w], ...]``,
    each at most ``H x W``), drawn with ``rng``, at one random window shared by the batch's items.

    ``data.crops`` (docs/training.md): the items of a batch must share a shape, so the mix of crop
    shapes is drawn per batch, not per item; the trainer draws ``rng`` from ``(seed, rank, draw)`` so a
    resumed run cuts the same windows.
    """
    h, w = batch["left"].shape[-2:]
    ch, cw = (int(x) for x in crops[int(rng.integers(len(crops)))])
    if ch > h or cw > w:
        raise ValueError(f"data.crops shape {ch}x{cw} does not fit the {h}x{w} items")
    y0, x0 = int(rng.integers(h - ch + 1)), int(rng.integers(w - cw + 1))
    out = dict(batch)
    for k in _ITEM_KEYS:
        out[k] = batch[k][..., y0:y0 + ch, x0:x0 + cw].contiguous()
    return out


def collate(items: list[dict]) -> dict:
    """Stack the tensors the loss needs; every item must have the same size (crop real data)."""
    out = {}
    for k in _ITEM_KEYS:
        shapes = {tuple(it[k].shape) for it in items}
        if len(shapes) > 1:
            raise ValueError(f"batch items differ in {k} shape {sorted(shapes)}: set data.crop=[H, W]")
        out[k] = torch.stack([it[k] for it in items])
    out["name"] = [it.get("name", "") for it in items]
    return out
