"""Per-pixel confidence cues from what a stereo network already computes.

All maps are ``(B, 1, H, W)`` at the resolution of the disparity they describe; disparities are px of
that resolution, images float in [0, 1].

* :func:`lr_difference`: left-right consistency. The right view's disparity is predicted by the same
  network on the mirrored pair (:func:`right_disparity`); a left pixel ``x`` whose match ``x − d(x)``
  sees another disparity in the right map is inconsistent (occluded, or wrong in one view).
* :func:`photometric_error`: the mean absolute colour difference between the left image and the right
  image warped by the disparity, box-filtered. Low where the match is plausible, but also low on
  textureless surfaces, where any disparity fits.
* :func:`zncc`: zero-mean normalised cross-correlation of grey patches of the left image and the
  warped right image: high only where there is texture *and* it matches; ~0 on flat patches.
* agreement of the two passes (:class:`~frsnet.models.passes.TwoPass`): ``|d − seed|``, how far the
  full-resolution pass had to move the half-resolution answer.
* :class:`HeadDistribution`: the finest iCFR head's distribution over its hypotheses (a forward hook
  on the scoring convolution of the head's finest level); :func:`peak_mass` is the probability within
  ±1 hypothesis of its mode. Measured on devval it ranks errors *worse than random* (the finest head
  is sure of itself whether or not the coarser scales put it in the right place), so
  :class:`WithConfidence` does not use it; it stays for analysis.

:class:`WithConfidence` combines the cues into one confidence in [0, 1] (docs/confidence.md): the
geometric mean of the terms

    exp(−photo / 0.05),  max(zncc, 0.01),  exp(−|d − seed| / 1 px),  exp(−lr / 1 px)

the agreement term only for a seeded model, the left-right term only with ``lr_check`` (it costs a
second prediction). The scales (0.05 of the colour range, 1 px) were fixed before measuring, not
fitted; of five fixed forms compared on the validation pairs (scripts/confidence_forms.py), this one
(ZNCC clamped at 0 rather than mapped to [0, 1], so a flat or anti-correlated patch has no support)
ranked errors best on every dataset. The ranking is that of the product, so a pixel that fails any one check loses its
confidence; the geometric mean keeps the values on one scale whatever the number of terms. It is a
ranking score, not a calibrated probability.

With ``sgbm_check`` a second, independent matcher (OpenCV SGBM) votes first (:func:`opinion_tier`):
pixels where it agrees within 3 px rank above those it rejects, which rank above those it
contradicts; the geometric mean orders the pixels within each group. Two matchers that fail in
different places rarely agree on a wrong disparity (docs/confidence.md, "A second opinion").
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.warp import warp


def right_disparity(model: nn.Module, left: Tensor, right: Tensor) -> Tensor:
    """Disparity of the right view, ``(B, 1, H, W)`` px: ``model`` on the mirrored pair.

    Mirroring both views horizontally and swapping them gives a rectified pair whose "left" view is
    the right image, with the same sign convention, so any stereo network applies unchanged.
    """
    return model(torch.flip(right, dims=[-1]), torch.flip(left, dims=[-1])).flip(dims=[-1])


def lr_difference(disp_left: Tensor, disp_right: Tensor) -> tuple[Tensor, Tensor]:
    """``|d_L(x) − d_R(x − d_L(x))|`` px (bilinear look-up) and whether ``x − d_L(x)`` lies in the image.

    Args:
        disp_left, disp_right: ``(B, 1, H, W)`` px, the left and the right view's disparity.

    Returns:
        ``(diff, inside)``: ``(B, 1, H, W)`` float px (``inf`` where the match leaves the image) and bool.
    """
    if disp_left.shape != disp_right.shape or disp_left.dim() != 4 or disp_left.shape[1] != 1:
        raise ValueError(f"lr_difference expects two (B, 1, H, W) maps of one shape, got "
                         f"{tuple(disp_left.shape)} and {tuple(disp_right.shape)}")
    dl, dr = disp_left.float(), disp_right.float()
    seen, inside = warp(dr, dl)
    diff = (dl - seen).abs()
    inside = inside > 0.5
    return torch.where(inside, diff, torch.full_like(diff, float("inf"))), inside


def box_replicate(x: Tensor, window: int) -> Tensor:
    """Mean of ``x (B, C, H, W)`` over ``window × window`` neighbourhoods, edges replicated (unlike
    :func:`~frsnet.models.propagation.box_mean`, which leaves outside pixels out); separable: a row
    mean, then a column mean. Same shape."""
    if window <= 1:
        return x
    r = window // 2
    x = F.avg_pool2d(F.pad(x, (r, r, 0, 0), mode="replicate"), (1, window), stride=1)
    return F.avg_pool2d(F.pad(x, (0, 0, r, r), mode="replicate"), (window, 1), stride=1)


def patch_stats(a: Tensor, window: int) -> tuple[Tensor, Tensor]:
    """Mean and variance of ``a (B, 1, H, W)`` over ``window × window`` patches (:func:`box_replicate`)."""
    ma = box_replicate(a, window)
    return ma, (box_replicate(a * a, window) - ma * ma).clamp(min=0)


def zncc_patches(a: Tensor, stats: tuple[Tensor, Tensor], b: Tensor, window: int, eps: float = 1e-4) -> Tensor:
    """ZNCC in [−1, 1] of ``window × window`` patches of ``a`` and ``b`` (both ``(B, 1, H, W)``), given
    ``stats = patch_stats(a, window)`` (so that many ``b`` can be scored against one ``a``); products whose
    ``sqrt(var_a · var_b)`` is below ``eps`` are divided by ``eps`` (flat patches score about 0), the floor
    taken under the root (no infinite gradient there). Returns ``(B, 1, H, W)``."""
    ma, va = stats
    mb, mbb, mab = box_replicate(torch.cat([b, b * b, a * b], dim=1), window).split(1, dim=1)  # one filter pass
    vb = (mbb - mb * mb).clamp(min=0)
    return ((mab - ma * mb) / (va * vb).clamp(min=eps * eps).sqrt()).clamp(-1.0, 1.0)


def photometric_error(left: Tensor, right: Tensor, disp: Tensor, window: int = 5) -> Tensor:
    """Mean absolute RGB difference (in [0, 1]) of ``left`` and ``right`` warped by ``disp``, averaged over
    a ``window × window`` box; 1 where the match leaves the image.

    Args:
        left, right: ``(B, 3, H, W)`` float in [0, 1]. disp: ``(B, 1, H, W)`` px.
    """
    warped, inside = warp(right.float(), disp.float())
    err = (left.float() - warped).abs().mean(dim=1, keepdim=True)
    err = torch.where(inside > 0.5, err, torch.ones_like(err))
    return box_replicate(err, window)


def zncc(left: Tensor, right: Tensor, disp: Tensor, window: int = 7, eps: float = 1e-4) -> Tensor:
    """ZNCC in [−1, 1] of grey ``window × window`` patches of ``left`` and of ``right`` warped by ``disp``.

    Patches whose contrast (standard deviation) is below about ``sqrt(eps)`` score about 0: nothing to
    match. Args: ``left, right (B, 3, H, W)`` in [0, 1], ``disp (B, 1, H, W)`` px. Returns ``(B, 1, H, W)``.
    """
    a = left.float().mean(dim=1, keepdim=True)
    b, _ = warp(right.float().mean(dim=1, keepdim=True), disp.float())
    return zncc_patches(a, patch_stats(a, window), b, window, eps)


def rival_zncc(left: Tensor, right: Tensor, disp: Tensor, exclude: float = 1.5, window: int = 7,
               eps: float = 1e-4, max_disp: int | None = None) -> Tensor:
    """The best ZNCC of any *other* disparity: ``max_k z_k(x)`` over the integers ``k = 0 … max_disp``
    with ``|k − disp(x)| > exclude`` px (the estimate's own peak left out), ``z_k`` the ZNCC of grey
    ``window × window`` patches of ``left`` and of ``right`` shifted by ``k`` (columns beyond the
    border replicated). ``−1`` where no candidate remains.

    With :func:`zncc` at the estimate it is SGBM's uniqueness test in correlation form: a disparity
    that another one matches as well is ambiguous (a repeated or flat texture, or a wrong surface).
    Args: ``left, right (B, 3, H, W)`` in [0, 1], ``disp (B, 1, H, W)`` px; ``max_disp`` default: the
    largest of ``disp`` + 8. Cost: one ZNCC per candidate (no warps). Returns ``(B, 1, H, W)``.
    """
    dtype = torch.promote_types(disp.dtype, torch.float32)  # float32, or float64 kept (the tests' loops)
    a = left.to(dtype).mean(dim=1, keepdim=True)
    b = right.to(dtype).mean(dim=1, keepdim=True)
    d = disp.to(dtype)
    w = a.shape[-1]
    top = int(torch.ceil(d.max()).item()) + 8 if max_disp is None else int(max_disp)
    top = max(0, min(top, w - 1))
    stats = patch_stats(a, window)
    best = torch.full_like(d, -1.0)
    for k in range(top + 1):
        bk = F.pad(b[..., : w - k], (k, 0, 0, 0), mode="replicate") if k else b  # bk[x] = b[x - k]
        z = zncc_patches(a, stats, bk, window, eps)
        best = torch.where((d - k).abs() > exclude, torch.maximum(best, z), best)
    return best


def peak_mass(logits: Tensor, radius: int = 1) -> Tensor:
    """Probability within ``±radius`` hypotheses of the mode of ``softmax(logits)``: ``(B, 1, h, w)``
    in ``(0, 1]``.

    Args:
        logits: ``(B, D, h, w)`` scores, larger = more likely (a similarity volume; negate a cost).
    """
    if logits.dim() != 4:
        raise ValueError(f"peak_mass expects (B, D, h, w) logits, got {tuple(logits.shape)}")
    prob = torch.softmax(logits.float(), dim=1)
    # Σ over a window of 2·radius+1 hypotheses centred on each one, then read it at the mode.
    window = F.avg_pool1d(prob.permute(0, 2, 3, 1).reshape(-1, 1, prob.shape[1]), 2 * radius + 1, stride=1,
                          padding=radius, count_include_pad=True) * (2 * radius + 1)
    window = window.reshape(prob.shape[0], prob.shape[2], prob.shape[3], -1).permute(0, 3, 1, 2)
    mode = prob.argmax(dim=1, keepdim=True)
    return window.gather(1, mode)


class HeadDistribution:
    """Context manager that records the logits of a network's finest iCFR head.

    With an :class:`~frsnet.models.frsnet.FRSNet`, ``heads[finest].final[0]`` (AAHead: the finest
    level's scoring 1×1 conv, a similarity volume) is hooked; GAHead scores costs in a way that is not
    one module's output, so it is not supported here (``supported`` is False and ``logits`` stays None).
    A model called more than once inside the block (two passes) leaves the last call's logits.

    ``logits``: ``(B, D, h, w)`` on the finest head's grid (the padded input / scale).
    """

    def __init__(self, model: nn.Module) -> None:
        net = getattr(model, "model", model)  # through a Seeded / TwoPass wrapper
        self.logits: Tensor | None = None
        self.scale = None
        self._target = None
        heads = getattr(net, "heads", None)
        if heads is not None and hasattr(net, "scales"):
            head = heads[str(net.scales[-1])]
            final = getattr(head, "final", None)
            if isinstance(final, nn.ModuleList) and len(final):
                self._target, self.scale = final[0], int(net.scales[-1])
        self._handle = None

    @property
    def supported(self) -> bool:
        return self._target is not None

    def _hook(self, module, inputs, output) -> None:
        self.logits = output.detach()

    def __enter__(self) -> "HeadDistribution":
        if self._target is not None:
            self._handle = self._target.register_forward_hook(self._hook)
        return self

    def __exit__(self, *exc) -> None:
        if self._handle is not None:
            self._handle.remove()
            self._handle = None


def opinion_tier(disp: Tensor, other: Tensor, accepted: Tensor, tolerance: float) -> Tensor:
    """How a second, independent matcher sides with ``disp``: 1 where it accepted its pixel and agrees
    within ``tolerance`` px, 0.5 where it rejected the pixel (no opinion), 0 where it contradicts.

    Args: ``disp, other (B, 1, H, W)`` px of one resolution; ``accepted (B, 1, H, W)`` bool. Returns
    ``(B, 1, H, W)`` float32 in {0, 0.5, 1}.
    """
    if disp.shape != other.shape or disp.shape != accepted.shape:
        raise ValueError(f"opinion_tier expects three maps of one shape, got {tuple(disp.shape)}, "
                         f"{tuple(other.shape)} and {tuple(accepted.shape)}")
    agree = (disp.float() - other.float()).abs() <= tolerance
    return torch.where(accepted, agree.float(), torch.full_like(disp, 0.5, dtype=torch.float32))


ZNCC_FLOOR = 0.01
"""Smallest ZNCC term: a flat or anti-correlated patch keeps a trace of confidence for the other terms to rank."""
PHOTO_SCALE = 0.05
"""Photometric error (fraction of the colour range) at which its confidence term is 1/e."""
DISP_SCALE_PX = 1.0
"""Left-right / two-pass disagreement (px of the prediction resolution) at which a term is 1/e."""
SGBM_TOLERANCE_PX = 3.0
"""``sgbm_check``: the network and SGBM agree where they differ by at most this (px of the prediction
resolution): the bad-3 threshold, the tolerance within which a disparity is counted right."""


class WithConfidence(nn.Module):
    """Wrap a stereo model so that it also returns a per-pixel confidence in [0, 1].

    Args:
        model: any ``(B,3,H,W) x2 -> (B,1,H,W)`` px network; a :class:`~frsnet.models.passes.Seeded`
            model (two passes, an SGBM seed) adds the agreement of the result with its seed.
        lr_check: also predict the right view on the mirrored pair and use left-right consistency
            (about twice the time; the strongest cue where the network is wrong in one view). The
            model is then wrapped in :class:`~frsnet.models.left_right.LeftRightCheck` (unless it is
            one already, which implies ``lr_check``), so the disparity uses the check too.

        sgbm_check: also ask OpenCV SGBM (an independent classical matcher, :func:`~frsnet.eval.sgbm.sgbm_opinion`,
            its range from the network's own estimate) and rank by its verdict first: the confidence
            lies in [2/3, 1] where SGBM accepted the pixel and agrees within ``sgbm_tolerance`` px, in
            [1/3, 2/3) where SGBM rejected it, in [0, 1/3) where it contradicts; the cues above rank
            the pixels within each third (:func:`opinion_tier`). Needs OpenCV; SGBM's time on top.
        sgbm_tolerance: px of the prediction resolution (:data:`SGBM_TOLERANCE_PX`).

    Forward: ``left, right (B, 3, H, W)`` in [0, 1] → ``(disp (B, 1, H, W) px, conf (B, 1, H, W))``;
    with ``cues=True`` a third item, ``{name: (B, 1, H, W)}`` of each term in [0, 1] (with
    ``sgbm_check``, ``"sgbm"``: the tier 0 / 0.5 / 1).
    """

    def __init__(self, model: nn.Module, lr_check: bool = False, sgbm_check: bool = False,
                 sgbm_tolerance: float = SGBM_TOLERANCE_PX) -> None:
        super().__init__()
        from .left_right import LeftRightCheck

        if lr_check and not isinstance(model, LeftRightCheck):
            model = LeftRightCheck(model)
        if sgbm_check:
            from frsnet.eval.sgbm import _require_cv2

            _require_cv2()
        if not sgbm_tolerance >= 0:
            raise ValueError(f"sgbm_tolerance must be >= 0 px, got {sgbm_tolerance}")
        self.model, self.lr_check = model, isinstance(model, LeftRightCheck)
        self.sgbm_check, self.sgbm_tolerance = bool(sgbm_check), float(sgbm_tolerance)
        self.train(False)

    def forward(self, left: Tensor, right: Tensor, cues: bool = False):
        if left.dtype == torch.uint8:
            left, right = left.float() / 255.0, right.float() / 255.0
        disp_right = None
        if self.lr_check:
            disp, seed, disp_right = self.model.forward_all(left, right)
        elif hasattr(self.model, "forward_with_seed"):
            disp, seed = self.model.forward_with_seed(left, right)
        else:
            disp, seed = self.model(left, right), None
        disp = disp.float()
        terms = {
            "photometric": torch.exp(-photometric_error(left, right, disp) / PHOTO_SCALE),
            "zncc": zncc(left, right, disp).clamp(min=ZNCC_FLOOR),
        }
        if seed is not None:
            terms["two_pass"] = torch.exp(-(disp - seed.float()).abs() / DISP_SCALE_PX)
        if disp_right is not None:
            diff, _ = lr_difference(disp, disp_right.float())
            terms["left_right"] = torch.exp(-diff / DISP_SCALE_PX)  # 0 where the match leaves the image
        # geometric mean: the ranking of the product, on a scale that does not shrink with the number of cues
        log = sum(torch.log(t.clamp(min=1e-12)) for t in terms.values()) / len(terms)
        conf = torch.where(torch.stack(list(terms.values())).amin(dim=0) > 0, torch.exp(log), torch.zeros_like(log))
        if self.sgbm_check:
            from frsnet.eval.sgbm import sgbm_opinion

            other, accepted = sgbm_opinion(left, right, disp)
            terms["sgbm"] = opinion_tier(disp, other, accepted, self.sgbm_tolerance)
            conf = torch.where(conf > 0, (2.0 * terms["sgbm"] + conf) / 3.0, conf)  # the verdict first, cues within
        conf = conf.clamp(0.0, 1.0)
        return (disp, conf, terms) if cues else (disp, conf)
