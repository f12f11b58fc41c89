"""Real pairs mixed into a synthetic training stream (``data.real``, docs/training.md).

:class:`RealMix` replaces a seeded fraction of the items of a base dataset (the synthetic generator)
by random windows of real pairs with ground truth: each drawn pair is resized by a random factor (so
its disparities fall in the range the recipe trains, and one pair gives windows at many scales),
cropped to the base items' size and colour-jittered per view. Which items are replaced, and how, is
a function of ``(seed, epoch, index)`` only, like :class:`frsnet.train.data.Augmented`: a resumed
run sees the very same batches.

Where the real pairs come from: :func:`real_pairs` reads every scene folder of
``scripts/fetch_stereo.py``'s cache (``~/.cache/frsnet/stereo``: Middlebury layout, ``im0.png``,
``im1.png``, ``disp0.pfm``), and ``motorcycle`` names scikit-image's pair. None of them may be a
pair of ``../shared/devval`` (validation only): the cache holds Middlebury 2006 *Aloe*, which
devval does not.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from torch.utils.data import ConcatDataset, Dataset

from . import transforms as T


def default_stereo_dir() -> Path:
    """``$FRSNET_STEREO_DIR`` or ``~/.cache/frsnet/stereo`` (outside git; scripts/fetch_stereo.py fills it)."""
    return Path(os.environ.get("FRSNET_STEREO_DIR") or Path.home() / ".cache" / "frsnet" / "stereo")


def default_pseudo_dir() -> Path:
    """``$FRSNET_PSEUDO_DIR`` or ``~/.cache/frsnet/stereo_pseudo``: real pairs whose ground truth is a
    teacher's confident pixels (scripts/pseudo_stereo.py fills it; kept apart from the real ground truth)."""
    return Path(os.environ.get("FRSNET_PSEUDO_DIR") or Path.home() / ".cache" / "frsnet" / "stereo_pseudo")


def default_teacher_dir() -> Path:
    """``$FRSNET_TEACHER_DIR`` or ``~/.cache/frsnet/stereo_teacher``: real pairs labelled by a stronger
    matcher's prediction (scripts/teacher_stereo.py fills it; neither ground truth nor our own labels)."""
    return Path(os.environ.get("FRSNET_TEACHER_DIR") or Path.home() / ".cache" / "frsnet" / "stereo_teacher")


# the named sources of ``data.real``: name -> (its cache folder, the script that fills it)
NAMED_SOURCES = {"auto": (default_stereo_dir, "fetch_stereo.py"), "pseudo": (default_pseudo_dir, "pseudo_stereo.py"),
                 "teacher": (default_teacher_dir, "teacher_stereo.py")}


def real_pairs(sources) -> Dataset:
    """A dataset of real pairs with ground truth from ``sources``: a list whose entries are
    ``"auto"`` (every scene of :func:`default_stereo_dir`), ``"pseudo"`` (every scene of
    :func:`default_pseudo_dir`: pseudo ground truth), ``"teacher"`` (every scene of
    :func:`default_teacher_dir`: a stronger matcher's labels), ``"motorcycle"`` (scikit-image's pair)
    or a folder in the Middlebury layout (any depth; ``frsnet.data.datasets.MiddleburyDataset``)."""
    from .datasets import MiddleburyDataset, MotorcycleDataset

    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    parts: list[Dataset] = []
    for src in sources:
        if str(src) == "motorcycle":
            parts.append(MotorcycleDataset())
            continue
        named = NAMED_SOURCES.get(str(src))
        root = named[0]() if named else Path(src)
        if not root.is_dir():
            raise FileNotFoundError(f"data.real: no real pairs at {str(root)!r}"
                                    + (f": run scripts/{named[1]} first" if named else ""))
        parts.append(MiddleburyDataset(root, split="train"))
    if not parts:
        raise ValueError("data.real.sources is empty")
    return parts[0] if len(parts) == 1 else ConcatDataset(parts)


class RealMix(Dataset):
    """``base`` with a fraction ``prob`` of its items replaced by windows of the pairs of ``real``.

    Args:
        base: the stream to mix into; its items fix the output size (``[3, H, W]`` views).
        real: items ``{"left", "right": [3, H0, W0] in [0, 1], "disp": [1, H0, W0] px, "valid"}``
            of any size (read once per worker and kept).
        prob: the fraction of items replaced, drawn per item.
        size: ``(H, W)`` of the windows (the base's item size).
        scale: ``(low, high)``: the resize factor is uniform in it.
        top: ``(low, high)`` px, instead of ``scale``: the factor makes the pair's largest valid
            disparity uniform in it, so pairs of different sizes give windows of one disparity range.
        max_disp: the factor is then raised to at least what makes the resized pair cover ``size``,
            and capped so that the largest valid disparity is at most ``max_disp`` px (e.g. the
            recipe's ``data.max_disp`` maximum; the cap wins).
        seed: with the epoch and the index, all that decides an item.
        jitter: asymmetric colour jitter (:class:`frsnet.data.transforms.ColorJitter`) on real windows.

    A window whose valid ground truth covers under ``min_valid`` of its pixels is drawn again
    (at most 8 times), so no batch item carries no supervision.
    """

    def __init__(self, base: Dataset, real: Dataset, prob: float, size, scale=(0.25, 0.6),
                 max_disp: float | None = None, seed: int = 0, jitter: bool = True, min_valid: float = 0.3,
                 top=None):
        if not 0.0 <= float(prob) <= 1.0:
            raise ValueError(f"data.real.prob must be in [0, 1], got {prob}")
        if len(real) == 0:
            raise ValueError("data.real: no real pairs")
        self.base, self.real, self.prob = base, real, float(prob)
        self.size = (int(size[0]), int(size[1]))
        self.scale = (float(scale[0]), float(scale[1]))
        if not 0 < self.scale[0] <= self.scale[1]:
            raise ValueError(f"data.real.scale must be (low, high) with 0 < low <= high, got {scale}")
        self.top = None if top is None else (float(top[0]), float(top[1]))
        if self.top is not None and not 0 < self.top[0] <= self.top[1]:
            raise ValueError(f"data.real.top must be (low, high) px with 0 < low <= high, got {top}")
        self.max_disp = None if max_disp is None else float(max_disp)
        self.seed, self._epoch, self.min_valid = int(seed), 0, float(min_valid)
        self.crop = T.RandomCrop(self.size)
        self.jitter = T.ColorJitter() if jitter else None
        self._cache: dict[int, tuple[dict, float]] = {}

    @property
    def epoch(self) -> int:
        return self._epoch

    @epoch.setter
    def epoch(self, value: int) -> None:
        """The trainer sets the epoch; a base that is seeded per epoch too follows it."""
        self._epoch = int(value)
        if hasattr(self.base, "epoch"):
            self.base.epoch = int(value)

    def __len__(self) -> int:
        return len(self.base)

    def _pair(self, j: int) -> tuple[dict, float]:
        """Pair ``j`` of ``real`` and its largest valid disparity (px; 0 without any), read once."""
        if j not in self._cache:
            pair = self.real[j]
            d = pair["disp"][pair["valid"]]
            self._cache[j] = pair, float(d.max()) if d.numel() else 0.0
        return self._cache[j]

    def is_real(self, index: int) -> bool:
        """Whether item ``index`` (this epoch) is a real window."""
        return bool(np.random.default_rng([self.seed, self.epoch, int(index), 1]).random() < self.prob)

    def __getitem__(self, index: int) -> dict:
        if not self.is_real(index):
            return self.base[index]
        rng = np.random.default_rng([self.seed, self.epoch, int(index), 2])
        pair, top = self._pair(int(rng.integers(len(self.real))))
        h, w = pair["left"].shape[-2:]
        fit = max(self.size[0] / h, self.size[1] / w)  # the smallest factor whose image covers a window
        for _ in range(8):
            if self.top is not None and top > 0:
                s = float(rng.uniform(*self.top)) / top
            else:
                s = float(rng.uniform(*self.scale))
            s = max(s, fit)
            if self.max_disp is not None and top * s > self.max_disp:  # whole columns: the resize rounds
                s = max(1, int(self.max_disp / top * w)) / w            # the width, and the factor with it
            item = self.crop(T.RandomScale.resize(pair, s), rng)
            if item["valid"].float().mean() >= self.min_valid:
                break
        if self.jitter is not None:
            item = self.jitter(item, rng)
        out = {k: item[k] for k in ("left", "right", "disp", "valid")}  # disp is 0 where not valid already
        out["name"] = f"real/{pair.get('name', 'pair')}@{s:.3f}"
        return out
