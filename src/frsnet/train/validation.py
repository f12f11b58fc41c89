"""Validation during training: the held-out set of the ``val:`` section, and real pairs (``val_real:``).

:func:`validate` scores the final output on a loader (synthetic or real data with a fixed size).

:class:`RealValidation` scores a fixed subset of the pairs of an index manifest
(:mod:`frsnet.data.index`, e.g. ``../shared/devval/INDEX.tsv``) at reduced size, pooled per value of
the manifest's ``dataset`` column, so checkpoints can be chosen on real images. Validation only:
nothing of it reaches the training data. How it is measured, and what it costs:

* **subset** — at most ``limit`` pairs, fixed for the run: the limit is shared out round-robin between
  the groups in manifest order (so a group of one pair is not crowded out by a group of 23), and the
  pairs of each group are evenly spaced within it (:func:`stratified_subset`);
* **size** — each pair is scaled so its longer side is at most ``max_side`` (bilinear with
  antialiasing, aspect kept); the network predicts at that size, the disparity is scaled back to the
  full resolution (bilinear, values times the width ratio) and compared with the **full-resolution**
  ground truth over all its valid pixels. The figures are in full-resolution px and equal what
  ``frsnet evaluate --dataset index --max-side N`` reports for the same pairs (same code:
  :func:`~frsnet.eval.evaluate.resize_images`, :func:`~frsnet.eval.evaluate.resize_disparity`);
* **cost** — the pairs are read and scaled once, when the run starts, and kept in memory (8 devval
  pairs at 384 px: 14 MB of inputs and 15 MB of full-resolution ground truth, read in 0.9 s); each
  validation is then ``limit`` forward passes at ≤ ``max_side`` px, one pair at a time, with no
  gradients (``frsnet_aa_fast``, fp32, one thread: 6.6–7.3 s for those 8 pairs); the seconds are
  logged (``time_s``).
"""
from __future__ import annotations

import time
from contextlib import nullcontext

import numpy as np
import torch

from .loss import valid_mask

VAL_REAL_METRICS = ("epe", "bad2", "bad3", "d1")
ALL_GROUPS = "(all)"
"""Group label of the figures pooled over every pair of the subset (in ``val_real.csv``)."""


def autocast(device: torch.device, dtype):
    """Autocast context for ``dtype`` on ``device`` (``None`` = fp32, no autocast)."""
    if dtype is None:
        return nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


@torch.no_grad()
def validate(model: torch.nn.Module, loader, device: torch.device, amp_dtype, max_disp: float | None) -> dict:
    """Pooled EPE (px), >1px and >3px (%) of the final output over a held-out set."""
    from frsnet.eval.metrics import MetricAccumulator

    was_training = model.training
    model.eval()
    acc = MetricAccumulator()
    for batch in loader:
        left, right = batch["left"].to(device), batch["right"].to(device)
        with autocast(device, amp_dtype):
            pred = model(left, right).float()
        mask = valid_mask(batch["disp"], batch["valid"], max_disp)
        for i in range(pred.shape[0]):
            acc.add(batch["name"][i], pred[i, 0].cpu(), batch["disp"][i, 0], mask[i, 0])
    model.train(was_training)
    m = acc.pooled("all")
    return {"epe": m["epe"], "bad1": m["bad1"], "bad3": m["bad3"], "n_pairs": len(acc.rows)}


def stratified_subset(groups: list[str], limit: int | None) -> list[int]:
    """Indices of at most ``limit`` items (all when ``None``), in their original order.

    ``groups[i]`` is item ``i``'s group. The limit is shared out one pair per group at a time, groups
    in order of first appearance, until it is spent or every group is exhausted; within a group of
    ``n`` items, ``k`` are taken evenly spaced: positions ``floor(j * n / k)``, ``j = 0 … k-1``.
    """
    members: dict[str, list[int]] = {}
    for i, g in enumerate(groups):
        members.setdefault(g, []).append(i)
    if limit is None or limit >= len(groups):
        return list(range(len(groups)))
    take = dict.fromkeys(members, 0)
    left = int(limit)
    while left > 0:
        grew = False
        for g, idx in members.items():
            if left > 0 and take[g] < len(idx):
                take[g] += 1
                left -= 1
                grew = True
        if not grew:
            break
    chosen = [idx[(j * len(idx)) // take[g]] for g, idx in members.items() for j in range(take[g])]
    return sorted(chosen)


class RealValidation:
    """A fixed, downscaled subset of an index manifest's pairs, scored per group (module doc).

    Args:
        root: data root holding the manifest (``root/manifest``).
        manifest: the manifest's file name (default ``INDEX.tsv``).
        limit: at most this many pairs (``None``: all of them).
        max_side: longer image side the network sees (``None``: full size — costly on large pairs).
        passes: 1, or 2 for the two-pass inference (:class:`~frsnet.models.passes.TwoPass`, the default
            of ``frsnet predict`` for FRSNets) — what the shipped weights are judged by; a model that
            cannot be seeded runs one pass.
    """

    def __init__(self, root, manifest: str = "INDEX.tsv", limit: int | None = 8, max_side: int | None = 384,
                 passes: int = 1):
        from frsnet.data.index import IndexDataset
        from frsnet.eval.evaluate import resize_images, scaled_size

        ds = IndexDataset(root, manifest)
        if passes not in (1, 2):
            raise ValueError(f"val_real.passes must be 1 or 2, got {passes!r}")
        self.manifest, self.limit, self.max_side, self.passes = str(ds.manifest), limit, max_side, passes
        self.pairs: list[dict] = []
        for i in stratified_subset(ds.groups, limit):
            item = ds[i]
            h, w = item["left"].shape[-2:]
            small = scaled_size(h, w, max_side)
            self.pairs.append({
                "name": item["name"], "group": item["group"],
                "left": resize_images(item["left"][None], small),    # (1, 3, h', w') in [0, 1]
                "right": resize_images(item["right"][None], small),
                "disp": item["disp"][0].numpy(),                      # (H, W) px, full resolution
                "valid": item["valid"][0].numpy(),                    # (H, W) bool
            })

    def describe(self) -> dict:
        """What is measured (stored with exported weights): manifest, limit, max_side, pair names."""
        return {"manifest": self.manifest, "limit": self.limit, "max_side": self.max_side,
                "passes": self.passes, "pairs": [p["name"] for p in self.pairs]}

    @torch.no_grad()
    def run(self, model: torch.nn.Module, device: torch.device, amp_dtype=None) -> dict:
        """Score ``model`` (its train/eval mode is restored afterwards).

        Returns:
            ``{"groups": {group: {epe px, bad2/bad3/d1 %, pixels, pairs}}, "all": {the same over every
            pair}, "n_pairs", "time_s"}``, pooled over valid full-resolution GT pixels.
        """
        from frsnet.eval.evaluate import resize_disparity
        from frsnet.eval.metrics import MetricAccumulator

        t0 = time.perf_counter()
        was_training = model.training
        model.eval()
        net = model
        if self.passes == 2 and hasattr(model, "reach"):
            from frsnet.models.passes import TwoPass

            net = TwoPass(model)
        acc = MetricAccumulator()
        try:
            for p in self.pairs:
                with autocast(device, amp_dtype):
                    pred = net(p["left"].to(device), p["right"].to(device)).float()
                pred = resize_disparity(pred, p["disp"].shape)[0, 0].cpu().numpy().astype(np.float32)
                acc.add(p["name"], pred, p["disp"], p["valid"], group=p["group"])
        finally:
            model.train(was_training)
        keep = VAL_REAL_METRICS + ("pixels", "pairs")
        groups = {g: {k: m[k] for k in keep} for g, m in acc.summary().get("groups", {}).items()}
        total = acc.pooled("all") if acc.rows else {k: float("nan") for k in VAL_REAL_METRICS}
        n = sum(g["pixels"] for g in groups.values())
        return {"groups": groups,
                "all": {**{k: total[k] for k in VAL_REAL_METRICS}, "pixels": n, "pairs": len(acc.rows)},
                "n_pairs": len(acc.rows), "time_s": time.perf_counter() - t0}

    @staticmethod
    def rows(step: int, result: dict) -> list[dict]:
        """``val_real.csv`` rows (long format): one per group, then the ``(all)`` row."""
        items = list(result["groups"].items()) + [(ALL_GROUPS, result["all"])]
        return [{"step": step, "group": g, **m, "time_s": result["time_s"]} for g, m in items]


def build_real_validation(section: dict | None) -> RealValidation | None:
    """A :class:`RealValidation` from the ``val_real:`` config section; ``None`` when disabled
    (the section is null or its ``root`` is null)."""
    if not section or not section.get("root"):
        return None
    return RealValidation(section["root"], manifest=section.get("manifest") or "INDEX.tsv",
                          limit=section.get("limit"), max_side=section.get("max_side"),
                          passes=section.get("passes") or 1)
