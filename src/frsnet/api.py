"""``frsnet.predict``: disparity for one stereo pair given as numpy arrays, PIL images or file paths.

This module also holds the pieces the ``frsnet predict`` command shares with it (model loading and
its options: passes, seeds, the hybrid), so the CLI and the Python API compute exactly the same thing;
the sizes and memory budget are :mod:`frsnet.memory`, the precisions :mod:`frsnet.precision` (both
re-exported here).
"""
from __future__ import annotations

import math
import os

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .models.confidence import WithConfidence
from .models.hybrid import AUTO_MAX_PIXELS, HYBRIDS, resolve_hybrid
from .models.passes import ONE_PASS_MAX_DISP  # noqa: F401  (re-exported: the --max-disp threshold)
from .registry import DEFAULT_MODEL, DEFAULT_PASSES, MAX_PASSES  # noqa: E402  (one definition for API, CLI and demo)

from .memory import (FIXED_BYTES, FULL_RES_BYTES_PER_PIXEL, MIN_TILE_PIXELS,  # noqa: F401 (re-exported)
                     MODEL_BYTES_PER_PIXEL, InsufficientMemoryError, available_memory, check_memory, check_whole,
                     estimate_peak_bytes, model_bytes, parse_size, prediction_size, suggest_max_side)
from .precision import (AUTOCAST_DTYPES, LOW_PRECISIONS, PRECISIONS, as_precision,  # noqa: F401 (re-exported)
                        autocast as _autocast, is_native)


# ------------------------------------------------------------------------------------------ model
def load_model(
    model: str | nn.Module | None = None, weights: str | None = "default", device: torch.device | str = "cpu",
    propagate: tuple[int, ...] | None = None, edges: bool = True, occlusions: bool = True, median: bool = True,
    search: bool = True,
) -> nn.Module:
    """A model in eval mode on ``device``: a registered name (built with ``weights``) or a module as is.

    ``propagate``: iCFR scales that use candidate propagation instead of bilinear up-sampling
    (``(6, 3)``; FRSNet-AA names only, frsnet/models/propagation.py); ``None`` keeps what the weights say.
    ``edges`` (a registered FRSNet name only): finish every prediction with edge propagation on the
    full-resolution images (:class:`~frsnet.models.edge_propagation.EdgePropagation`, no parameters;
    devval better on every family, docs/model-card.md, session 15); ``False``: the network's own map.
    ``search`` (likewise): then move each pixel by up to ±3 px where full-resolution patches match
    better (:class:`~frsnet.models.local_search.LocalSearch`, no parameters; devval better on every
    family, session 18); ``False``: skip it.
    ``occlusions`` (likewise): then give the left border band and the pixels the map says are occluded
    the background's disparity (:class:`~frsnet.models.occlusion_fill.OcclusionFill`, no parameters;
    devval better on every family again, session 16); ``False``: leave them as predicted.
    ``median`` (likewise): last, an image-weighted median filter of the map
    (:class:`~frsnet.models.guided_median.GuidedMedian`, no parameters; devval better on every family,
    session 16); ``False``: skip it (about 0.75x faster).
    """
    from .registry import create_model

    device = torch.device(device)
    if model is None:
        model = DEFAULT_MODEL
    if isinstance(model, str):
        from .models.fuse import fuse_batchnorm

        kw = {} if propagate is None else {"propagate": [int(x) for x in propagate]}
        try:
            model = create_model(model, weights=weights, **kw).eval()
        except TypeError as exc:
            if kw:
                raise ValueError(f"{model} has no candidate propagation (FRSNet-AA models only): {exc}") from None
            raise
        fuse_batchnorm(model)  # ours, built for inference only: fold BN (same outputs, ~15 % faster on CPU)
        if hasattr(model, "edge_propagation"):  # FRSNet: its eval-only final steps
            set_final_steps(model, edges, occlusions, median, search=search)
    elif not isinstance(model, nn.Module):
        raise TypeError(f"model must be None, a registered name or an nn.Module, got {type(model).__name__}")
    return model.to(device).eval()


def set_final_steps(model: nn.Module, edges: bool = True, occlusions: bool = True, median: bool = True,
                    median_options: dict | None = None, search: bool = True) -> nn.Module:
    """Switch an FRSNet's eval-only final steps on or off, in order (what :func:`load_model` does):
    edge propagation (:class:`~frsnet.models.edge_propagation.EdgePropagation`), local search
    (:class:`~frsnet.models.local_search.LocalSearch`), occlusion fill
    (:class:`~frsnet.models.occlusion_fill.OcclusionFill`) and guided median
    (:class:`~frsnet.models.guided_median.GuidedMedian`, built with ``median_options``). Returns ``model``."""
    from .models.edge_propagation import EdgePropagation
    from .models.guided_median import GuidedMedian
    from .models.local_search import LocalSearch
    from .models.occlusion_fill import OcclusionFill

    model.edge_propagation = EdgePropagation() if edges else None
    model.local_search = LocalSearch() if search else None
    model.occlusion_fill = OcclusionFill() if occlusions else None
    model.guided_median = GuidedMedian(**(median_options or {})) if median else None
    return model


def passes_for_max_disp(model: nn.Module, max_disp: float | None) -> int:
    """The number of passes for disparities up to ``max_disp`` px (at the prediction resolution).

    One pass where ``max_disp <= ONE_PASS_MAX_DISP`` (within what one pass was trained to follow; on
    such scenes it is also the more accurate: devval ETH3D bad-3 2.2 % vs 3.2 % with two passes,
    docs/predict.md), :func:`default_passes` above it (three since session 18) — or, beyond
    ``4 × ONE_PASS_MAX_DISP``, as many as bring the first pass's disparities within it
    (``1 + ceil(log2(max_disp / 64))``: 4 passes up to 512 px, 5 up to 1024) — and the default when
    ``max_disp`` is None or the model cannot be seeded.
    """
    if max_disp is None or not hasattr(model, "reach"):
        return default_passes(model)
    if not (math.isfinite(max_disp) and max_disp > 0):
        raise ValueError(f"max_disp must be a positive number of px, got {max_disp}")
    if max_disp <= ONE_PASS_MAX_DISP:
        return 1
    default = default_passes(model)
    if not isinstance(default, int):
        return default
    return min(MAX_PASSES, max(default, 1 + math.ceil(math.log2(max_disp / ONE_PASS_MAX_DISP) - 1e-9)))


def default_passes(model: nn.Module) -> int | str:
    """:data:`~frsnet.registry.DEFAULT_PASSES` for a model that can be seeded (an FRSNet), else 1."""
    return DEFAULT_PASSES if hasattr(model, "reach") else 1


def with_passes(model: nn.Module, passes: int | str = 1, factor: float = 2.0,
                init_scale: int | None = None) -> nn.Module:
    """``model`` for ``passes == 1``; for 2, a :class:`~frsnet.models.passes.TwoPass` around it; for 3 or
    more, a :class:`~frsnet.models.passes.MultiPass` (``factor`` must be 2; one more pass per doubling of
    the pair's longer side beyond :data:`~frsnet.models.passes.GROW_ABOVE_PX`); for ``"auto"``, a
    :class:`~frsnet.models.passes.AutoPasses` (two passes, or one where the half-size pass finds no
    disparity beyond :data:`ONE_PASS_MAX_DISP`)."""
    if passes != "auto" and not (isinstance(passes, int) and not isinstance(passes, bool) and 1 <= passes <= MAX_PASSES):
        raise ValueError(f"passes must be 1 ... {MAX_PASSES} or 'auto', got {passes!r}")
    if passes == 1:
        return model
    if not hasattr(model, "reach"):
        raise ValueError(f"two passes need an FRSNet (seeded iCFR); {type(model).__name__} is not one")
    from .models.passes import AutoPasses, MultiPass, ThreePass, TwoPass

    if passes == "auto":
        return AutoPasses(model, factor=factor, init_scale=init_scale)
    if passes >= 3:
        if factor != 2.0:
            raise ValueError(f"{passes} passes halve the pair {passes - 1} times (factor 2), got factor {factor}")
        return ThreePass(model, init_scale=init_scale) if passes == 3 else MultiPass(model, passes, init_scale=init_scale)
    return TwoPass(model, factor=factor, init_scale=init_scale)


def with_seed(model: nn.Module, seed: str = "sgbm", max_disparity: float = 192.0,
              init_scale: int | None = None) -> nn.Module:
    """``model`` started from a classical disparity map (:class:`~frsnet.models.passes.Seeded`).

    ``seed``: ``"sgbm"`` (OpenCV SGBM 3-way searching ``max_disparity`` px, holes filled).
    """
    if seed != "sgbm":
        raise ValueError(f"unknown seed {seed!r}; choose 'sgbm'")
    if not hasattr(model, "reach"):
        raise ValueError(f"a seed needs an FRSNet (seeded iCFR); {type(model).__name__} is not one")
    from .eval.sgbm import SGBMMatcher, _require_cv2
    from .models.passes import Seeded

    _require_cv2()
    return Seeded(model, SGBMMatcher(max_disparity=int(math.ceil(max_disparity))), init_scale=init_scale)


def with_hybrid(model: nn.Module, method: str = "sgbm", max_disparity: float = 192.0,
                lr_check: bool = False, max_pixels: int | None = None) -> nn.Module:
    """``model`` combined with OpenCV SGBM (docs/predict.md, "Hybrids with SGBM").

    ``method``: ``"sgbm"`` — SGBM where SGBM is sure, ``model`` elsewhere
    (:class:`~frsnet.models.hybrid.SGBMHybrid`; SGBM searches ``max_disparity`` px); ``"gated"`` —
    ``model``'s map, SGBM only where it is sure, contradicts the map by more than 3 px and the
    network's confidence is below 1/e (:class:`~frsnet.models.hybrid.GatedSGBMHybrid`; SGBM's range
    from the map, ``max_disparity`` unused). ``model`` is used as given (wrap it with
    :func:`with_passes` first); ``lr_check``: ``"gated"`` only, the left-right check for the map and
    its confidence (:class:`~frsnet.models.left_right.LeftRightCheck`); ``max_pixels``: ``"gated"`` only,
    larger pairs get ``model``'s own map (what ``hybrid="auto"`` uses, :data:`~frsnet.models.hybrid.AUTO_MAX_PIXELS`).
    """
    if method not in ("sgbm", "gated"):
        raise ValueError(f"unknown hybrid {method!r}; choose 'sgbm' or 'gated'")
    if lr_check and method != "gated":
        raise ValueError("the left-right check goes with hybrid 'gated' only")
    from .eval.sgbm import SGBMMatcher, _require_cv2
    from .models.hybrid import GatedSGBMHybrid, SGBMHybrid

    _require_cv2()
    if method == "gated":
        return GatedSGBMHybrid(model, lr_check=lr_check, max_pixels=max_pixels)
    return SGBMHybrid(model, SGBMMatcher(max_disparity=int(math.ceil(max_disparity)), fill=False))


def with_options(model: nn.Module, passes: int | None = None, seed: str | None = None, factor: float = 2.0,
                 init_scale: int | None = None, seed_max_disparity: float = 192.0) -> nn.Module:
    """``model`` with the inference options of ``frsnet.predict`` / ``frsnet predict`` applied: a
    ``seed`` (:func:`with_seed`), else ``passes`` (``None``: :func:`default_passes`, two where ``factor``
    is not 2; :func:`with_passes`)."""
    if seed:
        return with_seed(model, seed, seed_max_disparity, init_scale)
    return with_passes(model, resolve_passes(model, passes, factor), factor, init_scale)


def resolve_passes(model: nn.Module, passes: int | str | None, factor: float = 2.0) -> int | str:
    """``passes``, or for ``None`` :func:`default_passes` — two where it would be three and the first-pass
    ``factor`` is not 2 (three passes halve by 2)."""
    if passes is not None:
        return passes
    passes = default_passes(model)
    return 2 if isinstance(passes, int) and passes >= 3 and factor != 2.0 else passes


def resolve_device(device: torch.device | str) -> torch.device:
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


_LAYOUT_CHECKED = False
"""Whether :func:`predict` has checked a pair's layout in this process (``check_layout="first"``)."""

MIN_MATCH_SIDE = 8
"""A pair narrower or lower than this (px) has nothing to match: :func:`predict_arrays` returns zeros."""


class DegenerateInputWarning(UserWarning):
    """The pair is too small to match; the disparity returned is 0 everywhere."""


@torch.no_grad()
def predict_arrays(
    model: nn.Module,
    left: np.ndarray,
    right: np.ndarray,
    device: torch.device | str = "cpu",
    precision: str = "fp32",
    max_side: int | None = None,
):
    """Run ``model`` (already in eval mode on ``device``) on one pair.

    Args:
        left, right: float32 ``(H, W, 3)`` in [0, 1] (or uint8 ``(H, W, 3)``), the same size.
        max_side: if the longer side exceeds it, the pair is downscaled (antialiased bilinear) so it
            does not, and the predicted disparity is upsampled back and multiplied by ``W / w``.

    Returns:
        float32 ``(H, W)`` disparity in pixels of the input resolution; for a model that returns
        ``(disp, conf)`` (:class:`~frsnet.models.confidence.WithConfidence`) the pair ``(disparity,
        confidence)``, the confidence float32 ``(H, W)`` in [0, 1] (bilinearly up-sampled).
    """
    with_conf = isinstance(model, WithConfidence)
    if precision == "bf16-native" and not is_native(model):
        raise ValueError("precision 'bf16-native' needs a model converted by frsnet.models.lowp.to_native "
                         "(frsnet.api.as_precision(model, 'bf16-native'); frsnet.predict does it)")
    if left.shape != right.shape:
        raise ValueError(f"left and right images differ in size: {left.shape} vs {right.shape}")
    device = torch.device(device)
    h, w = left.shape[:2]
    if min(h, w) < MIN_MATCH_SIDE:  # nothing to match across: a defined result instead of noise
        import warnings

        warnings.warn(f"a {w}x{h} pair is smaller than {MIN_MATCH_SIDE} px on a side: no disparity can be "
                      "matched, returning 0 everywhere", DegenerateInputWarning, stacklevel=2)
        zeros = np.zeros((h, w), np.float32)
        return (zeros, zeros.copy()) if with_conf else zeros
    ph, pw = prediction_size(h, w, max_side)
    # (1, 3, H, W) views of the arrays (no copy on the CPU: at 16K each float32 view is 1.6 GB)
    xl, xr = (torch.from_numpy(a).permute(2, 0, 1)[None].to(device) for a in (left, right))
    if (ph, pw) != (h, w):
        xl, xr = (F.interpolate(x.float() / 255.0 if x.dtype == torch.uint8 else x, size=(ph, pw), mode="bilinear",
                                align_corners=False, antialias=True).clamp_(0, 1) for x in (xl, xr))
    with _autocast(device, precision):
        out = model(xl, xr)  # (1, 1, ph, pw), px at the prediction resolution (+ confidence)
    disp, conf = (out[0], out[1]) if with_conf else (out, None)
    disp = disp.float()
    if (ph, pw) != (h, w):
        # disparity is a horizontal displacement: its values scale with the width ratio
        disp = F.interpolate(disp, size=(h, w), mode="bilinear", align_corners=False) * (w / pw)
        if conf is not None:
            conf = F.interpolate(conf.float(), size=(h, w), mode="bilinear", align_corners=False).clamp_(0, 1)
    disp = disp[0, 0].cpu().numpy().astype(np.float32, copy=False)
    if conf is None:
        return disp
    return disp, conf.float()[0, 0].cpu().numpy().astype(np.float32)


def as_float_rgb(image, name: str, compact: bool = False) -> np.ndarray:
    """numpy array / PIL image / path → float32 ``(H, W, 3)`` in [0, 1].

    ``compact``: an 8-bit source (file, or a uint8 ``(H, W, 3)`` array, not copied) stays uint8
    ``(H, W, 3)``: a quarter of the memory, the same values once divided by 255 (FRSNet does so).
    """
    from .io.images import pil_to_float_rgb, read_image, to_float_rgb

    if isinstance(image, (str, os.PathLike)):
        return read_image(image, compact)
    if isinstance(image, np.ndarray):
        if compact and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.size:
            return image
        return to_float_rgb(image, name)
    if hasattr(image, "mode") and hasattr(image, "size") and hasattr(image, "getbands"):  # PIL image
        return pil_to_float_rgb(image, name)
    if isinstance(image, torch.Tensor):
        raise TypeError(f"{name}: pass a numpy array (H, W, 3); for tensors call the model directly")
    raise TypeError(f"{name}: expected a numpy array, PIL image or path, got {type(image).__name__}")


def predict(
    left,
    right,
    model: str | nn.Module | None = None,
    weights: str | None = "default",
    device: torch.device | str = "auto",
    precision: str = "fp32",
    max_side: int | None = None,
    passes: int | str | None = None,
    seed: str | None = None,
    return_confidence: bool = False,
    lr_check: bool = False,
    sgbm_check: bool = False,
    max_memory: int | str | None = None,
    hybrid: str | None = "auto",
    hybrid_max_disparity: float = 192.0,
    max_disp: float | None = None,
    check_layout: bool | str = "first",
    rectify=None,
):
    """Disparity of the left view of a rectified stereo pair.

    Args:
        left, right: numpy arrays ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)`` (uint8, uint16, or float in
            [0, 1]; grey is replicated, alpha dropped), PIL images, or image file paths.
        model: ``None`` (:data:`frsnet.registry.DEFAULT_MODEL`, ``"frsnet_aa_fast"``), a registered model
            name, or an ``nn.Module`` (used as is;
            ``weights`` is then ignored and its train/eval mode is restored afterwards).
        weights: for a model name: ``"default"`` (bundled; ``FileNotFoundError`` if there are none),
            ``None`` (random initialisation) or a ``.safetensors`` path.
        device: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``.
        precision: ``"fp32"``, ``"bf16"`` or ``"fp16"`` (torch.autocast), or ``"bf16-native"``: weights
            and activations in bf16 (:func:`frsnet.models.lowp.to_native`; a module passed as ``model``
            is copied first, so it stays as it is).
        max_side: downscale so the longer side is at most this, predict, scale the disparity back.
        passes: 1, or 2 for a half-resolution pass that seeds the full-resolution one
            (:class:`frsnet.models.passes.TwoPass`): reaches about twice the disparities of one pass;
            3: two passes at half resolution seed the full one (:class:`~frsnet.models.passes.ThreePass`,
            for disparities beyond about 128 px), and on a pair longer than 1536 px one more pass per
            doubling (:func:`~frsnet.models.passes.passes_for_size`); 4 ... 8: at least that many; ``"auto"``: the half-resolution pass decides — one full-resolution pass from zero where
            it finds nothing beyond 64 px, else the seeded one (:class:`~frsnet.models.passes.AutoPasses`;
            pairs predicted in tiles always run two).
            ``None``: :data:`frsnet.registry.DEFAULT_PASSES` for an FRSNet, 1 for other networks,
            unless ``max_disp`` is given.
        seed: ``"sgbm"`` to start the network from an OpenCV SGBM map and let it correct it
            (:func:`with_seed`; one network pass).
        return_confidence: also return a per-pixel confidence in [0, 1]
            (:class:`~frsnet.models.confidence.WithConfidence`, docs/confidence.md).
        lr_check: the left-right consistency check (:class:`~frsnet.models.left_right.LeftRightCheck`: a
            second prediction on the mirrored pair, about twice the time): pixels whose views disagree
            are refilled and the final median trusts agreeing neighbours more (more accurate on real
            pairs, docs/predict.md); with ``return_confidence`` it is also the confidence's strongest cue.
            Not with ``hybrid``.
        sgbm_check: with ``return_confidence``, rank the confidence first by OpenCV SGBM's verdict on
            each pixel (agrees within 3 px / rejected it / contradicts), then by the cues
            (:class:`~frsnet.models.confidence.WithConfidence`; needs OpenCV, adds SGBM's time; the
            disparity is unchanged).
        max_memory: bytes (or a size such as ``"8G"``) the prediction may use on the device (the host's
            RAM on a CPU, images included; default: what is free). A pair whose estimate exceeds it is
            predicted in tiles (:class:`~frsnet.models.tiling.Budgeted`; a
            :class:`~frsnet.models.tiling.TiledPredictionNotice` warning says so); a budget too small
            even for tiles raises :class:`InsufficientMemoryError`.
        hybrid: ``"auto"`` (default): ``"gated"`` for an FRSNet on a CPU when OpenCV is importable and
            neither ``seed`` nor ``return_confidence`` is given, for pairs up to
            :data:`~frsnet.models.hybrid.AUTO_MAX_PIXELS` pixels; else ``None``
            (:func:`~frsnet.models.hybrid.resolve_hybrid`); ``None`` / ``"none"``: the network's map;
            ``"sgbm"``: OpenCV SGBM's disparity where SGBM passes its own checks, the network's
            elsewhere (SGBM searches ``hybrid_max_disparity`` px); ``"gated"``: the network's map,
            overruled by SGBM only where SGBM is sure, contradicts it and the network's confidence is
            low (the most accurate on devval; SGBM's range from the map; with ``lr_check`` its
            confidence uses the left-right check). :func:`with_hybrid`, docs/predict.md; needs OpenCV.
            ``"sgbm"`` and ``"gated"`` not with ``seed`` or ``return_confidence``; ``"sgbm"`` not with
            ``lr_check``.
        max_disp: the largest disparity you expect, px at the prediction resolution (after
            ``max_side``): with ``passes=None`` it picks the passes (:func:`passes_for_max_disp`: one
            up to 64 px, else the default three).
        check_layout: match features between the views first (:func:`frsnet.pair_check.check_pair`, tenths
            of a second) and warn with a :class:`~frsnet.pair_check.PairLayoutWarning` when they look
            swapped or not rectified; the disparity is computed all the same. ``"first"`` (default): on
            the first call of the process only (a loop over a video pays it once); ``True``: every call;
            ``False``: never.
        rectify: raw views to rectify first: a :class:`~frsnet.rectify.Rectifier` (or the calibration
            file(s) it reads, :func:`frsnet.rectify.read_rig`; build the Rectifier once for a video:
            its maps are computed once per size) — the disparity is then on the *rectified* left
            view's grid, ``rectifier(left, right)[0]``; or ``"auto"``: no calibration, the right view's
            rows aligned to the left's when the pair check calls them not rectified
            (:func:`frsnet.row_align.align_rows`; the left view and the grid unchanged). ``None``: as given.

    Returns:
        float32 ``(H, W)`` disparity in pixels of the input resolution; with ``return_confidence``
        the pair ``(disparity, confidence)``, both float32 ``(H, W)``.
    """
    if hybrid not in (None, "auto", "none") and (seed is not None or return_confidence
                                                 or (lr_check and hybrid != "gated")):
        raise ValueError("hybrid excludes seed and return_confidence, and hybrid='sgbm' lr_check")
    if hybrid is not None and hybrid not in HYBRIDS:
        raise ValueError(f"unknown hybrid {hybrid!r}; choose from {', '.join(HYBRIDS)} or None")
    if sgbm_check and not return_confidence:
        raise ValueError("sgbm_check ranks the confidence: it needs return_confidence=True")
    left_f = as_float_rgb(left, "left", compact=True)  # uint8 stays uint8 until the network needs floats
    right_f = as_float_rgb(right, "right", compact=True)
    if left_f.shape != right_f.shape:
        raise ValueError(f"left and right images differ in size: {left_f.shape[:2]} vs {right_f.shape[:2]}")
    if rectify is not None:
        if rectify == "auto":
            from .row_align import align_rows

            right_f = align_rows(left_f, right_f)[0]
        else:
            from .rectify import Rectifier

            rect = rectify if callable(rectify) else Rectifier(rectify)
            left_f, right_f = rect(left_f, right_f)
    if check_layout not in (True, False, "first"):
        raise ValueError(f"check_layout must be True, False or 'first', got {check_layout!r}")
    global _LAYOUT_CHECKED
    if check_layout is True or (check_layout == "first" and not _LAYOUT_CHECKED):
        from .pair_check import PairLayoutWarning, check_pair

        _LAYOUT_CHECKED = True
        message = check_pair(left_f, right_f).message()
        if message:
            import warnings

            warnings.warn(message, PairLayoutWarning, stacklevel=2)
    dev = resolve_device(device)
    limit = parse_size(max_memory) if max_memory is not None else None
    budget = check_memory(*left_f.shape[:2], max_side, dev, "left", limit)
    was_training = model.training if isinstance(model, nn.Module) else None
    original = net = load_model(model, weights, dev)
    if model is None or isinstance(model, str):  # built here: ready for the precision in place
        net = as_precision(net, precision)
    elif precision == "bf16-native" and not is_native(net):  # the caller's module stays as it is
        import copy

        net = as_precision(copy.deepcopy(net), precision)
    auto = hybrid == "auto"
    hybrid = resolve_hybrid(hybrid, dev, net, excluded=seed is not None or return_confidence)
    try:
        if passes is None and seed is None and max_disp is not None:
            passes = passes_for_max_disp(net, max_disp)
        wrapped = with_options(net, passes, seed)
        if hasattr(net, "pad_multiple"):  # an FRSNet: tiles when the pair does not fit whole
            from .models.tiling import Budgeted

            wrapped = Budgeted(wrapped, budget)
        else:  # other networks run whole, on floats
            check_whole(*left_f.shape[:2], max_side, budget, "left")
            if left_f.dtype == np.uint8:
                from .io.images import to_float_rgb

                left_f, right_f = to_float_rgb(left_f, "left"), to_float_rgb(right_f, "right")
        if hybrid is not None:
            wrapped = with_hybrid(wrapped, hybrid, hybrid_max_disparity, lr_check=lr_check,
                                  max_pixels=AUTO_MAX_PIXELS if auto else None)
        elif return_confidence:
            wrapped = WithConfidence(wrapped, lr_check=lr_check, sgbm_check=sgbm_check)
        elif lr_check:
            from .models.left_right import LeftRightCheck

            wrapped = LeftRightCheck(wrapped)
        return predict_arrays(wrapped, left_f, right_f, dev, precision, max_side)
    finally:
        if was_training:
            original.train()
