"""FRSNet: the iCFR loop (paper Alg. 1, §3.3), generic over prediction heads.

::

    feats_l, feats_r = extractor(left), extractor(right)
    disp = 0 at the coarsest scale
    for s in scales (coarse -> fine):
        disp = upsample(disp) * (s_prev / s)        # values scale with resolution (bilinear, or
                                                    # guided by the left features: upsample.py)
        residual = head[s](feats_l[s], warp(feats_r[s], disp))
        disp = disp + residual
    disp_full = refinement(disp, left, right)       # 1/3 -> 1/2 -> full
"""
from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from frsnet.ops.cost_volume import hypotheses
from frsnet.ops.strips import use_strips
from frsnet.ops.tracing import is_tracing
from frsnet.ops.warp import warp

from .refinement import upsample_disparity

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class Prediction(NamedTuple):
    """One training-time output.

    ``disp``: ``(B, 1, ceil(H/factor), ceil(W/factor))`` float32 absolute disparity in pixels of that
    resolution. ``factor``: down-sampling factor w.r.t. the input. ``kind``: ``"head"``,
    ``"head_final"`` (the finest iCFR scale's own output), ``"up"`` (a guided up-sampler's output,
    before that scale's head adds its residual) or ``"refine"``. ``tag``: unique label.

    A head's outputs also carry what their residual was regressed from (``None`` elsewhere, and for
    heads without ``returns_scores``): ``scores`` ``(B, D, h, w)`` float32 logits over the head's
    hypotheses (softmax over ``D`` gives their probabilities), ``offsets`` ``(D,)`` the hypotheses in
    px of that resolution, ``prior`` ``(B, 1, h, w)`` the disparity the residual is added to (px of
    that resolution), so that ``disp = prior + sum(softmax(scores) * offsets)``. The loss's
    distribution term (``MultiScaleLoss(ce_weight=...)``) supervises ``scores`` directly.
    """

    disp: Tensor
    factor: int
    kind: str
    tag: str
    scores: Tensor | None = None
    offsets: Tensor | None = None
    prior: Tensor | None = None


def _score_fields(scores: list[Tensor] | None, level: int, prior: Tensor, symmetric: bool) -> dict:
    """The :class:`Prediction` fields of a head's ``level``-th output (``{}`` without ``scores``)."""
    if scores is None:
        return {}
    v = scores[level].float()
    return {"scores": v, "offsets": hypotheses(v.shape[1], symmetric, device=v.device), "prior": prior}


def _crop_prediction(p: Prediction, h: int, w: int) -> Prediction:
    """``p`` with its maps cut to ``h x w`` cells (the model pads bottom/right)."""
    crop = {k: getattr(p, k)[..., :h, :w] for k in ("disp", "scores", "prior") if getattr(p, k) is not None}
    return p._replace(**crop)


def _resize_disparity(disp: Tensor, size: tuple[int, int]) -> Tensor:
    """Resize a disparity map to ``size`` (area when shrinking), values scaled with the width."""
    if tuple(disp.shape[-2:]) == tuple(size):
        return disp
    if size[0] <= disp.shape[-2] and size[1] <= disp.shape[-1]:
        h, w = disp.shape[-2:]
        k = h // size[0]
        if h == k * size[0] and w == k * size[1]:  # whole blocks: the same mean, and size-generic when traced
            return F.avg_pool2d(disp, k) * (1.0 / k)
        out = F.adaptive_avg_pool2d(disp, size)
        return out * (size[1] / disp.shape[-1])
    return upsample_disparity(disp, size)


class FRSNet(nn.Module):
    """Multi-scale iterative residual stereo network.

    Args:
        extractor: module mapping a normalised image ``(B, 3, H, W)`` to ``{factor: (B, C_s, H/s, W/s)}``.
        heads: ``{factor: head}`` for each iCFR scale; the loop runs coarse → fine.
        refinement: module ``(disp (B,1,H/3,W/3), left, right) -> [per-stage disparities]`` with a
            ``factors`` attribute (e.g. ``(2, 1)``), or None to up-sample the 1/3 result bilinearly.
        config: the builder's name and keyword arguments (stored with weights).
        upsamplers: ``{s: module}`` mapping ``(disp (B,1,h,w) px, left features at s (B,C,2h,2w))`` to
            ``(B,1,2h,2w)`` px, used to bring the coarser scale's disparity to scale ``s``
            (:class:`~frsnet.models.upsample.GuidedUpsample`); scales without one up-sample bilinearly.
        propagation: ``{s: module}`` mapping ``(disp (B,1,h,w) px, left, right features (B,C,2h,2w))``
            to ``(B,1,2h,2w)`` px (:class:`~frsnet.models.propagation.Propagation`, no parameters):
            candidate propagation instead of bilinear up-sampling at scale ``s``; the features are the
            head's first projection when it has one (``head.pyramid[0]``, the AA head's).
        edge_propagation: a module ``(disp (B,1,H,W) px, left, right (B,3,H,W)) -> (B,1,H,W) px``
            applied to the final full-resolution map in eval mode only
            (:class:`~frsnet.models.edge_propagation.EdgePropagation`, no parameters; training
            supervises the network's own map). Settable later: ``model.edge_propagation = ...``.
        local_search: a module ``(disp (B,1,H,W) px, left, right (B,3,H,W) in [0, 1]) -> (B,1,H,W) px``
            applied after it, in eval mode only (:class:`~frsnet.models.local_search.LocalSearch`: up to
            ±3 px towards the best-matching full-resolution patches). Settable later.
        occlusion_fill: a module ``(disp (B,1,H,W) px) -> (B,1,H,W) px`` applied after it, in eval mode
            only (:class:`~frsnet.models.occlusion_fill.OcclusionFill`: the left border band and the
            pixels the map itself says are occluded take the background's disparity). Settable later.
        guided_median: a module ``(disp (B,1,H,W) px, left (B,3,H,W) in [0, 1]) -> (B,1,H,W) px`` applied
            last, in eval mode only (:class:`~frsnet.models.guided_median.GuidedMedian`: an image-weighted
            median filter). Settable later.

    ``max_disparity = Σ_s reach(D_s) · s`` px at full resolution, with ``reach = D/2`` for the
    symmetric volume (paper Eq. 2) and ``D − 1`` for the plain ``0 … D−1`` volume.
    """

    def __init__(self, extractor: nn.Module, heads: dict[int, nn.Module], refinement: nn.Module | None = None,
                 config: dict | None = None, upsamplers: dict[int, nn.Module] | None = None,
                 propagation: dict[int, nn.Module] | None = None,
                 edge_propagation: nn.Module | None = None, occlusion_fill: nn.Module | None = None,
                 guided_median: nn.Module | None = None, local_search: nn.Module | None = None) -> None:
        super().__init__()
        if not heads:
            raise ValueError("FRSNet needs at least one prediction head")
        self.extractor = extractor
        self.scales = tuple(sorted(heads, reverse=True))  # coarse -> fine
        self.heads = nn.ModuleDict({str(s): heads[s] for s in self.scales})
        self.refinement = refinement
        self.config = dict(config or {})
        bad = sorted(set(upsamplers or {}) - set(self.scales[1:]))
        if bad:
            raise ValueError(f"upsamplers {bad} are not iCFR scales below the coarsest {self.scales[1:]}")
        self.upsamplers = nn.ModuleDict({str(s): m for s, m in sorted((upsamplers or {}).items())}) \
            if upsamplers else None
        bad = sorted(set(propagation or {}) - set(self.scales[1:]))
        if bad:
            raise ValueError(f"propagation {bad} is not at iCFR scales below the coarsest {self.scales[1:]}")
        both = sorted(set(propagation or {}) & set(upsamplers or {}))
        if both:
            raise ValueError(f"scales {both} have both a guided up-sampler and propagation: choose one")
        self.propagation = nn.ModuleDict({str(s): m for s, m in sorted((propagation or {}).items())}) \
            if propagation else None
        self.edge_propagation = edge_propagation
        self.local_search = local_search
        self.occlusion_fill = occlusion_fill
        self.guided_median = guided_median
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        deepest = max(s * max(h.level_factors) for s, h in zip(self.scales, self.heads.values()))
        self.pad_multiple = math.lcm(48, deepest, 32 if refinement is not None else 1)

    @property
    def warm_start_missing(self) -> tuple[str, ...]:
        """State-dict prefixes a warm start may leave at their initialisation: modules that start as the
        identity of the network without them (the guided up-samplers start as bilinear up-sampling)."""
        return ("upsamplers.",) if self.upsamplers is not None else ()

    @staticmethod
    def _uses(modules: nn.ModuleDict | None, s: int, disp: Tensor, fl: Tensor) -> bool:
        """Whether scale ``s`` brings ``disp`` to its grid with its module in ``modules`` (the guided
        up-samplers or the propagation): it has one, and the coarser map is exactly half the size of
        the scale's features ``fl`` (not a seed on its own grid)."""
        return modules is not None and str(s) in modules \
            and tuple(fl.shape[-2:]) == (2 * disp.shape[-2], 2 * disp.shape[-1])

    def _propagate(self, s: int, disp: Tensor, fl: Tensor, fr: Tensor) -> Tensor:
        proj = getattr(self.heads[str(s)], "pyramid", None)
        if proj is not None:
            fl, fr = proj[0](fl), proj[0](fr)
        return self.propagation[str(s)](disp, fl, fr)

    @property
    def max_disparity(self) -> float:
        total = 0.0
        for s, head in zip(self.scales, self.heads.values()):
            reach = head.num_disp / 2 if head.symmetric else head.num_disp - 1
            total += reach * s
        return total

    # ------------------------------------------------------------------ input handling
    def _prepare(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor]:
        for name, x in (("left", left), ("right", right)):
            if not isinstance(x, Tensor):
                raise ValueError(f"{name} image must be a torch.Tensor, got {type(x).__name__}")
            if x.dim() != 4:
                raise ValueError(f"{name} image must be (B, 3, H, W), got shape {tuple(x.shape)}")
            if x.shape[1] != 3:
                raise ValueError(f"{name} image must have 3 channels, got {x.shape[1]} (shape {tuple(x.shape)})")
            if x.numel() == 0:
                raise ValueError(f"{name} image is empty (shape {tuple(x.shape)})")
        if left.shape != right.shape:
            raise ValueError(f"left and right images differ in shape: {tuple(left.shape)} vs {tuple(right.shape)}")
        out = []
        for name, x in (("left", left), ("right", right)):
            if x.dtype == torch.uint8:
                x = x.float() / 255.0
            elif x.is_floating_point():
                x = x.float()
                if not is_tracing():  # torch.export / ONNX / compile: no data-dependent checks
                    self._check_range(x, name)
            else:
                raise ValueError(f"{name} image must be uint8 or float, got {x.dtype}")
            out.append((x - self.mean) / self.std)
        return out[0], out[1]

    @staticmethod
    def _check_range(x: Tensor, name: str) -> None:
        if not torch.isfinite(x).all():
            raise ValueError(f"{name} image contains NaN or inf values")
        lo, hi = float(x.detach().min()), float(x.detach().max())
        if lo < -1e-3 or hi > 1 + 1e-3:
            raise ValueError(f"{name} float image must be in [0, 1], got range [{lo:.3g}, {hi:.3g}] "
                             "(pass uint8 or divide by 255)")

    def _pad(self, x: Tensor) -> Tensor:
        h, w = x.shape[-2:]
        m = self.pad_multiple
        ph, pw = (-h) % m, (-w) % m
        if ph == 0 and pw == 0:
            return x
        # Replicate at bottom/right keeps the top-left pixel grid of every scale aligned with the input.
        return F.pad(x, (0, pw, 0, ph), mode="replicate")

    # ------------------------------------------------------------------ forward
    def reach(self, init_scale: int | None = None) -> tuple[float, float]:
        """``(negative, positive)`` px at full resolution by which the heads at ``init_scale`` and finer
        can move a disparity (all heads when None): ``Σ_s h_min·s`` and ``Σ_s h_max·s`` over their
        hypotheses ``h``. Soft-argmin only approaches the extreme candidates, so these are bounds.
        A seed further than this from the truth cannot be corrected.
        """
        neg = pos = 0.0
        for s, head in zip(self.scales, self.heads.values()):
            if init_scale is None or s <= init_scale:
                hyp = hypotheses(head.num_disp, head.symmetric)
                neg += float(hyp[0]) * s
                pos += float(hyp[-1]) * s
        return neg, pos

    def _seed(self, init_disp: Tensor, b: int, size: tuple[int, int], padded: tuple[int, int],
              grid: tuple[int, int]) -> Tensor:
        """``init_disp (B, 1, h, w)`` px of its own width → ``(B, 1, *grid)`` px on the seeded scale's grid."""
        if not isinstance(init_disp, Tensor) or init_disp.dim() != 4 or init_disp.shape[1] != 1 \
                or init_disp.shape[0] != b or init_disp.numel() == 0:
            shape = tuple(init_disp.shape) if isinstance(init_disp, Tensor) else type(init_disp).__name__
            raise ValueError(f"init_disp must be a (B={b}, 1, h, w) tensor, got {shape}")
        d = init_disp.float()
        if not is_tracing() and not torch.isfinite(d).all():
            raise ValueError("init_disp contains NaN or inf values")
        d = _resize_disparity(d, size)  # px of the input width
        d = F.pad(d, (0, padded[1] - size[1], 0, padded[0] - size[0]), mode="replicate")
        return _resize_disparity(d, grid)

    def forward(self, left: Tensor, right: Tensor, init_disp: Tensor | None = None,
                init_scale: int | None = None):
        """``(B, 3, H, W)`` pair → eval: ``(B, 1, H, W)`` px; train: ``list[Prediction]`` coarse → fine.

        Seeded iCFR: with ``init_disp`` ``(B, 1, h, w)`` (px of its own width, any resolution; it is
        resized to scale ``init_scale`` and its values scaled with the width), the heads coarser than
        ``init_scale`` are skipped and the loop starts from the seed (``init_scale`` defaults to the
        coarsest scale). The remaining heads can move it by at most :meth:`reach` ``(init_scale)``.
        """
        left, right = self._prepare(left, right)
        h, w = left.shape[-2:]
        lp, rp = self._pad(left), self._pad(right)
        b = lp.shape[0]
        if use_strips(self):  # eval: one view at a time halves the extractor's peak memory
            feats_l, feats_r = self.extractor(lp), self.extractor(rp)
        else:  # both views in one pass
            feats = self.extractor(torch.cat([lp, rp], dim=0))
            feats_l, feats_r = {}, {}
            for s, f in feats.items():  # split, not [:b] / [b:], whose backward is NCHW (frsnet/ops/layout.py)
                feats_l[s], feats_r[s] = f.split(b, dim=0)
            del feats, f
        preds: list[Prediction] = []
        disp = None
        scales = self.scales
        if init_disp is not None:
            init_scale = self.scales[0] if init_scale is None else int(init_scale)
            if init_scale not in self.scales:
                raise ValueError(f"init_scale must be one of the iCFR scales {self.scales}, got {init_scale}")
            disp = self._seed(init_disp, b, (h, w), tuple(lp.shape[-2:]), tuple(feats_l[init_scale].shape[-2:]))
            scales = tuple(s for s in self.scales if s <= init_scale)
        elif init_scale is not None:
            raise ValueError("init_scale needs init_disp")
        for s in scales:
            fl, fr = feats_l.pop(s), feats_r.pop(s)  # released after their scale
            if disp is None:
                disp = fl.new_zeros(b, 1, *fl.shape[-2:], dtype=torch.float32)
                fr_w = fr
            else:
                if self._uses(self.upsamplers, s, disp, fl):
                    disp = self.upsamplers[str(s)](disp, fl)
                    if self.training:  # supervised directly (loss weight of kind "up")
                        preds.append(Prediction(disp, s, "up", f"up@{s}"))
                elif self._uses(self.propagation, s, disp, fl):
                    disp = self._propagate(s, disp, fl, fr)
                else:  # bilinear; a no-op for a seed on this scale's grid
                    disp = upsample_disparity(disp, tuple(fl.shape[-2:]))
                fr_w, _ = warp(fr, disp)
                fr_w = fr_w.to(fr.dtype)
            head = self.heads[str(s)]
            scores = None
            if self.training and getattr(head, "returns_scores", False):
                residuals, scores = head(fl, fr_w, image=lp, return_scores=True)
            else:
                residuals = head(fl, fr_w, image=lp)
            for i, (lf, r) in enumerate(zip(head.level_factors, residuals)):
                if lf == 1:
                    continue
                if self.training:
                    prior = _resize_disparity(disp, tuple(r.shape[-2:]))
                    preds.append(Prediction(prior + r.float(), s * lf, "head", f"head@{s}/l{lf}",
                                            **_score_fields(scores, i, prior, head.symmetric)))
            fields = _score_fields(scores, -1, disp, head.symmetric)  # the prior: disp before the residual
            disp = disp + residuals[-1].float()
            last = s == self.scales[-1]
            if self.training:
                preds.append(Prediction(disp, s, "head_final" if last else "head", f"head@{s}", **fields))
        del feats_l, feats_r, fl, fr, fr_w, residuals
        if self.refinement is not None:
            outs = self.refinement(disp, lp, rp)
            for factor, d in zip(self.refinement.factors, outs):
                if self.training:
                    preds.append(Prediction(d, factor, "refine", f"refine@{factor}"))
            final = outs[-1]
        else:
            final = upsample_disparity(disp, tuple(lp.shape[-2:]))
            if self.training:
                preds.append(Prediction(final, 1, "refine", "upsample@1"))
        if self.training:
            return [_crop_prediction(p, -(-h // p.factor), -(-w // p.factor)) for p in preds]
        final = final[..., :h, :w]
        if self.edge_propagation is None and self.local_search is None and self.occlusion_fill is None \
                and self.guided_median is None:
            return final
        views = [x[..., :h, :w] * self.std + self.mean for x in (lp, rp)]  # the input's own pixels, [0, 1]
        if self.edge_propagation is not None:
            final = self.edge_propagation(final, *views)
        if self.local_search is not None:
            final = self.local_search(final, *views)
        if self.occlusion_fill is not None:
            final = self.occlusion_fill(final)
        if self.guided_median is not None:
            final = self.guided_median(final, views[0])
        return final
