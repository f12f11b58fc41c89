"""Model registry: name → builder. Presets are small registered functions (timm/torchvision style)."""
from __future__ import annotations

import importlib
from typing import Callable

from torch import nn

#: The model that predict, evaluate and the demo use when none is named (docs/model-card.md says why).
DEFAULT_MODEL = "frsnet_aa_fast"
DEFAULT_PASSES = 3
"""Network passes ``frsnet predict``/``evaluate`` and ``frsnet.predict`` use unless told (1 ... 8 or
``"auto"``). Session 11 tried ``"auto"`` as the default (:class:`~frsnet.models.passes.AutoPasses`):
better on devval ETH3D, equal on Middlebury and KITTI, worse on Middlebury 2001 and on Motorcycle
(EPE 2.37 -> 2.85 px at 640 px, where disparities stay below 64 px): two passes stayed the default.
Session 18 made it three (:class:`~frsnet.models.passes.ThreePass`): devval Middlebury bad-3 16.67 ->
15.80 %, KITTI D1 6.09 -> 6.11, ETH3D 1.39 -> 1.42, Middlebury 2001 1.14 -> 0.99; Motorcycle EPE
1.65 -> 1.66 px; synthetic pairs beyond ``max_disparity`` 0.60x -> 0.46x the one-pass EPE
(docs/predict.md). Session 29: three grow by one per doubling of the longer side beyond 1536 px
(:func:`~frsnet.models.passes.passes_for_size`; Motorcycle up-sampled to 2964 px: EPE 11.2 -> 7.8 px
with a fourth). Exported graphs run two (:func:`frsnet.cli.common.graph_passes`)."""

MAX_PASSES = 8
"""The most passes ``--passes`` and :func:`frsnet.api.with_passes` take (the first at 1/128 of the size)."""

_BUILDERS: dict[str, Callable[..., nn.Module]] = {}
_TEST_ONLY: set[str] = set()

# Modules whose import registers presets. Imported lazily on first registry use.
_PRESET_MODULES = (
    "frsnet.models.presets",
    "frsnet.models.presets_ga",
    "frsnet.models.baselines",
)
_loaded = False


def register_model(fn: Callable[..., nn.Module] | None = None, *, name: str | None = None, test_only: bool = False):
    """Decorator registering a builder ``fn(**kwargs) -> nn.Module`` under ``name`` (default: its name)."""

    def deco(f):
        key = name or f.__name__
        if key in _BUILDERS and _BUILDERS[key] is not f:
            raise ValueError(f"model {key!r} is registered twice")
        _BUILDERS[key] = f
        if test_only:
            _TEST_ONLY.add(key)
        return f

    return deco(fn) if fn is not None else deco


def _load_presets() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for mod in _PRESET_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:  # a real missing dependency inside the module: surface it
                raise


def list_models(include_test: bool = False) -> list[str]:
    """Registered model names (sorted). ``include_test`` adds the tiny test-only variants."""
    _load_presets()
    return sorted(n for n in _BUILDERS if include_test or n not in _TEST_ONLY)


def is_test_model(name: str) -> bool:
    _load_presets()
    return name in _TEST_ONLY


def create_model(name: str | None = None, weights: str | None = None, warm_start: bool = False,
                 **overrides) -> nn.Module:
    """Build a registered model, optionally with weights.

    Args:
        name: registered name (``frsnet.list_models()``). May be None when ``weights`` is a file whose
            metadata names the model.
        weights: None (random initialisation), ``"default"`` (the weights bundled with the package for
            this model), or a path to a ``.safetensors`` file written by :func:`frsnet.weights_io.save_weights`.
            The file's stored builder settings are applied before ``overrides``.
        warm_start: let ``weights`` lack the modules the model lists in ``warm_start_missing`` (new
            modules that start as the identity, e.g. ``upsample="guided"`` over a bilinear file); they
            keep their initialisation. Inference loads strictly.
        **overrides: builder keyword arguments (ablation settings, channels, …).
    """
    from . import weights_io

    _load_presets()
    if name is not None and name not in _BUILDERS:  # before any weights lookup: "no weights" would mislead
        raise ValueError(f"unknown model {name!r}; registered: {', '.join(list_models(include_test=True))}")
    path = None
    meta: dict = {}
    if weights is not None:
        if weights == "default":
            if name is None:
                raise ValueError("weights='default' needs a model name")
            path = weights_io.bundled_weights_path(name)
            if path is None:
                raise FileNotFoundError(
                    f"no bundled default weights for model {name!r} (available: "
                    f"{weights_io.list_bundled() or 'none'}); use weights=None for random initialisation "
                    "or pass a .safetensors path"
                )
        else:
            path = weights
        meta = weights_io.read_metadata(path)
        stored = meta.get("model")
        if name is None:
            name = stored
        elif stored and stored != name:
            raise ValueError(f"weights file {path} is for model {stored!r}, not {name!r}")
    if name not in _BUILDERS:
        raise ValueError(f"unknown model {name!r}; registered: {', '.join(list_models(include_test=True))}")
    kwargs = {**meta.get("config", {}), **overrides}
    model = _BUILDERS[name](**kwargs)
    if hasattr(model, "config"):
        model.config = {"name": name, **kwargs}
    if path is not None:
        allow = tuple(getattr(model, "warm_start_missing", ())) if warm_start else ()
        weights_io.load_weights(model, path, allow_missing=allow)
        model.weights_metadata = meta
    return model
