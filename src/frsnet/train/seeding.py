"""Seeded training: start the iCFR loop from a corrupted ground truth (the ``seeding:`` config section).

At inference a seeded loop (two passes, an SGBM seed; ``frsnet.models.passes``) starts at scale
``init_scale`` from a disparity that is roughly right; the finer heads must *correct* it. A network
trained only from zero learns something else at its finer scales: on pairs whose disparities fill the
coarse heads' reach, every finer head learns to push its residual to the positive end as well. With
probability ``prob`` a training batch therefore starts from the ground truth spoiled the way seeds are
spoiled (:func:`corrupt_seed`); the loss then covers the heads that ran (``init_scale`` and finer) and
the refinement.

Corruptions, drawn per sample (all px at the input resolution):

* **resolution**: area down-sampling by an integer factor in ``[1, max_down]`` and bilinear
  up-sampling back (soft, displaced edges: what a low-resolution pass gives);
* **scale**: the whole map multiplied by ``1 + u``, ``|u| <= scale_error``;
* **noise**: a smooth random field (drawn on a 1/8 grid, up-sampled) of standard deviation up to
  ``noise_px``;
* **outliers**: up to a fraction ``outliers`` of the pixels replaced by uniform values in
  ``[0, max_disp]``;
* **holes**: up to ``holes`` rectangles (each up to 1/4 of the side) set to one random value in
  ``[0, max_disp]`` (a region the seed knows nothing about).

Pixels without ground truth take the mean valid disparity of their sample first. The result is
clamped to ``[0, max_disp]``. Every draw comes from the ``generator`` given, so a resumed run draws
the same seeds.

``source: two_pass`` replaces the corrupted ground truth with what inference's default two passes do
(:class:`~frsnet.models.passes.TwoPass`, factor 2): the batch is halved (:func:`~frsnet.models.passes.half_view`),
the network predicts it from zero and is supervised there against the halved ground truth (weight
``pass1_weight``), and its result, up-sampled and detached, seeds the full-resolution pass at
``init_scale`` (:func:`two_pass_loss`). The first pass sees disparities half as large, so pairs up to
twice the one-pass reach train both passes without pushing the heads to their positive end (the
campaign's round-9 finding: one-pass pairs beyond ~64 px teach a positive bias).

``source: multi_pass`` trains inference's default three passes (``passes: 3``; any number ≥ 2) the
same way, recursively (:func:`multi_pass_loss`): the batch at half size runs ``passes − 1`` passes,
every one supervised at its own size, and the last of them seeds the full-size pass. Its views are
padded and halved exactly as :class:`~frsnet.models.passes.MultiPass` does (multiples of four times
the pad multiple at the outer levels, twice at the innermost two), so with ``passes: 2`` it is
``two_pass`` exactly.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

DEFAULTS = {
    "prob": 0.0,          # fraction of training batches that start from a corrupted ground truth
    "init_scale": None,   # iCFR scale where a seeded batch starts (default: the second-coarsest, as TwoPass)
    "max_down": 4,        # resolution loss: area down-sampling by 1 ... max_down, then up again
    "scale_error": 0.05,  # |relative scale error| of the whole map
    "noise_px": 2.0,      # largest standard deviation of the smooth noise field (px)
    "outliers": 0.05,     # largest fraction of pixels replaced by uniform random disparities
    "holes": 3,           # largest number of rectangles with a constant random disparity
    "source": "corrupt",  # "corrupt": the corrupted ground truth above; "two_pass": the network's own
                          # half-size pass, as inference's two passes (two_pass_loss)
    "pass1_weight": 1.0,  # two_pass / multi_pass: weight of the reduced passes' loss beside the full-size one's
    "passes": 3,          # multi_pass: the passes of a batch (two_pass: always 2)
}
SOURCES = ("corrupt", "two_pass", "multi_pass")


def seeded_draw(seed: int, step: int, prob: float) -> torch.Generator | None:
    """Whether training step ``step`` is seeded: ``None`` if not, else the generator (from
    ``(seed, step)``) that :func:`corrupt_seed` then draws from — a resumed run seeds the same batches
    the same way, and BatchNorm re-estimation (``scripts/bn_recalibrate.py``) mixes them alike."""
    if prob <= 0:
        return None
    gen = torch.Generator().manual_seed(seed * 1_000_003 + step)
    return gen if bool(torch.rand((), generator=gen) < prob) else None


def _uniform(generator: torch.Generator, n: int, lo: float, hi: float) -> Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=generator)


def corrupt_seed(gt: Tensor, valid: Tensor | None, generator: torch.Generator, max_disp: float,
                 max_down: int = 4, scale_error: float = 0.05, noise_px: float = 2.0, outliers: float = 0.05,
                 holes: int = 3) -> Tensor:
    """A spoiled copy of ``gt`` to seed the iCFR loop with (see the module doc).

    Args:
        gt: ``(B, 1, H, W)`` px ground truth. valid: bool like ``gt`` or None (all valid).
        generator: a CPU ``torch.Generator`` (every random draw).
        max_disp: px, the range outliers and holes draw from and the clamp.

    Returns:
        ``(B, 1, H, W)`` float32 px on ``gt``'s device, in ``[0, max_disp]``.
    """
    if gt.dim() != 4 or gt.shape[1] != 1:
        raise ValueError(f"corrupt_seed expects a (B, 1, H, W) ground truth, got {tuple(gt.shape)}")
    b, _, h, w = gt.shape
    dev = gt.device
    d = gt.float()
    if valid is not None:
        v = valid.bool()
        count = v.flatten(1).sum(1).clamp(min=1).view(b, 1, 1, 1)
        mean = (torch.where(v, d, torch.zeros_like(d)).flatten(1).sum(1).view(b, 1, 1, 1) / count)
        d = torch.where(v, d, mean.expand_as(d))
    out = []
    downs = torch.randint(1, max(1, int(max_down)) + 1, (b,), generator=generator).tolist()
    scales = 1.0 + _uniform(generator, b, -scale_error, scale_error)
    sigmas = _uniform(generator, b, 0.0, noise_px)
    fracs = _uniform(generator, b, 0.0, outliers)
    n_holes = torch.randint(0, max(0, int(holes)) + 1, (b,), generator=generator).tolist()
    for i in range(b):
        x = d[i : i + 1]
        f = downs[i]
        if f > 1 and h >= f and w >= f:
            small = F.adaptive_avg_pool2d(x, (max(1, h // f), max(1, w // f)))
            x = F.interpolate(small, size=(h, w), mode="bilinear", align_corners=False)
        x = x * float(scales[i])
        field = torch.randn(1, 1, max(1, h // 8), max(1, w // 8), generator=generator).to(dev)
        field = F.interpolate(field, size=(h, w), mode="bilinear", align_corners=False)
        x = x + float(sigmas[i]) * field / field.std().clamp(min=1e-6)
        pick = torch.rand(1, 1, h, w, generator=generator).to(dev) < float(fracs[i])
        x = torch.where(pick, torch.rand(1, 1, h, w, generator=generator).to(dev) * max_disp, x)  # a new tensor:
        # the holes below write into it, never into gt
        for _ in range(n_holes[i]):
            hh = int(torch.randint(1, max(2, h // 4 + 1), (1,), generator=generator))
            ww = int(torch.randint(1, max(2, w // 4 + 1), (1,), generator=generator))
            y0 = int(torch.randint(0, h - hh + 1, (1,), generator=generator))
            x0 = int(torch.randint(0, w - ww + 1, (1,), generator=generator))
            x[..., y0 : y0 + hh, x0 : x0 + ww] = float(torch.rand(1, generator=generator)) * max_disp
        out.append(x)
    return torch.cat(out).clamp_(0.0, float(max_disp))


def two_pass_loss(model, left: Tensor, right: Tensor, gt: Tensor, valid: Tensor | None, loss_fn,
                  init_scale: int, pass1_weight: float = 1.0, pad_multiple: int = 1):
    """The training loss of inference's two passes (factor 2) on one batch.

    Args:
        model: the FRSNet in training mode (returns its list of Predictions).
        left, right: ``(B, 3, H, W)`` in [0, 1]. gt: ``(B, 1, H, W)`` px; valid: bool like ``gt`` or None.
        loss_fn: a :class:`~frsnet.train.loss.MultiScaleLoss`.
        init_scale: iCFR scale where the full-size pass starts.
        pass1_weight: weight of the half-size pass's loss. pad_multiple: the model's ``pad_multiple``.

    Returns:
        ``(loss, preds)``: ``loss1 * pass1_weight + loss2`` (scalar) and the full-size pass's
        Predictions. The half-size pass is supervised with the ground truth padded like its views
        (padding invalid) and halved as the loss halves it for a factor-2 prediction
        (:func:`~frsnet.train.loss.resize_ground_truth`), i.e. in px of the half-size views; its
        result seeds the second pass without a gradient (inference's seed is a constant too).
    """
    return multi_pass_loss(model, left, right, gt, valid, loss_fn, init_scale, 2, pass1_weight, pad_multiple)


def multi_pass_loss(model, left: Tensor, right: Tensor, gt: Tensor, valid: Tensor | None, loss_fn,
                    init_scale: int, passes: int = 3, pass1_weight: float = 1.0, pad_multiple: int = 1):
    """The training loss of inference's ``passes`` passes (factor 2 each; :class:`~frsnet.models.passes.MultiPass`).

    Args: as :func:`two_pass_loss`; ``passes`` ≥ 1 (1: the network once from zero).

    Returns:
        ``(loss, preds)``: ``loss_full + pass1_weight * loss_half`` where ``loss_half`` is this same loss
        of ``passes − 1`` passes on the halved batch (ground truth padded invalid and halved, px of
        the half-size views), and the full-size pass's Predictions; each seed is detached.
    """
    from frsnet.models.passes import half_view, upsample_half_seed
    from frsnet.train.loss import resize_ground_truth, valid_mask

    if int(passes) != passes or passes < 1:
        raise ValueError(f"passes must be a positive integer, got {passes!r}")
    if passes == 1:
        preds = model(left, right)
        return loss_fn(preds, gt, valid)[0], preds
    h, w = left.shape[-2:]
    m = int(pad_multiple) * (2 if passes >= 3 else 1)  # as MultiPass.seed / TwoPass.seed pad
    small_l, small_r = half_view(left, m), half_view(right, m)
    mask = valid_mask(gt, valid, loss_fn.max_disp)
    mode = loss_fn.resize_mode(mask)
    ph, pw = 2 * small_l.shape[-2] - h, 2 * small_l.shape[-1] - w
    gt_p = F.pad(gt.float(), (0, pw, 0, ph))
    mask_p = F.pad(mask, (0, pw, 0, ph), value=False)
    gt_half, mask_half = resize_ground_truth(gt_p, mask_p, 2, mode)
    loss1, preds1 = multi_pass_loss(model, small_l, small_r, gt_half, mask_half, loss_fn, init_scale,
                                    passes - 1, pass1_weight, pad_multiple)
    seed = upsample_half_seed(preds1[-1].disp.detach().float(), h, w).clamp_(min=0.0)
    preds2 = model(left, right, init_disp=seed, init_scale=init_scale)
    loss2, _ = loss_fn(preds2, gt, valid, allow_missing=True)
    return loss2 + float(pass1_weight) * loss1, preds2


def check_config(sec: dict) -> None:
    """``ValueError`` naming the key for a bad ``seeding:`` section."""
    # unknown keys are refused when the config is merged (frsnet.train.config.deep_update)
    p = sec.get("prob")
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
        raise ValueError(f"seeding.prob must be a number in [0, 1], got {p!r}")
    for key in ("max_down", "holes"):
        v = sec.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "max_down" else 0):
            raise ValueError(f"seeding.{key} must be an integer >= {1 if key == 'max_down' else 0}, got {v!r}")
    for key in ("scale_error", "noise_px", "outliers"):
        v = sec.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or v != v:
            raise ValueError(f"seeding.{key} must be a number >= 0, got {v!r}")
    if sec.get("outliers", 0) > 1:
        raise ValueError(f"seeding.outliers must be a fraction in [0, 1], got {sec['outliers']!r}")
    if sec.get("source") not in SOURCES:
        raise ValueError(f"seeding.source must be one of {SOURCES}, got {sec.get('source')!r}")
    pw = sec.get("pass1_weight")
    if isinstance(pw, bool) or not isinstance(pw, (int, float)) or not pw >= 0:
        raise ValueError(f"seeding.pass1_weight must be a number >= 0, got {pw!r}")
    n = sec.get("passes")
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ValueError(f"seeding.passes must be an integer >= 2, got {n!r}")
    s = sec.get("init_scale")
    if s is not None and (isinstance(s, bool) or not isinstance(s, int) or s < 1):
        raise ValueError(f"seeding.init_scale must be an iCFR scale (a positive integer) or null, got {s!r}")
