"""Export an FRSNet (one or two passes) to ONNX with dynamic height and width (docs/deploy.md).

The graph's contract, stored in its metadata (``frsnet.*`` keys):

* inputs ``left``, ``right``: float32 ``(1, 3, H, W)`` in [0, 1], H and W multiples of
  ``frsnet.size_multiple`` (the model's pad multiple; twice it for two passes, whose first pass runs
  at half size) — :class:`~frsnet.deploy.runtimes.OnnxStereo` pads bottom/right by replication and
  crops, as FRSNet does itself;
* output ``disparity``: float32 ``(1, 1, H, W)`` px.

Everything is standard ONNX (opset 17): the deformable convolutions and the warp are GridSample,
the anti-aliased 2x down-sampling a fixed convolution (:mod:`frsnet.ops.resample`). Exported with the
TorchScript-based exporter (``dynamo=False``): tracing takes seconds, where the dynamo exporter spent
more than 10 minutes in decompositions on this model.
"""
from __future__ import annotations

import json
import os
import warnings

import torch
from torch import nn

OPSET = 17


class _Graph(nn.Module):
    """What is traced: ``(left, right) (1, 3, H, W)`` in [0, 1] → ``(1, 1, H, W)`` px."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, left, right):
        return self.net(left, right).float()


def size_multiple(model: nn.Module, passes: int) -> int:
    """Multiple of which the graph's H and W must be (the runtime pads to it)."""
    return int(model.pad_multiple) * (2 if passes == 2 else 1)


def export_onnx(model: nn.Module, path: str | os.PathLike, passes: int = 2, size: tuple[int, int] | None = None,
                dynamic: bool = True, metadata: dict | None = None) -> dict:
    """Write ``model`` (an FRSNet in eval mode, BatchNorm folded or not) as ONNX to ``path``.

    Args:
        passes: 1, or 2 (:class:`~frsnet.models.passes.TwoPass` with factor 2, the predict default).
        size: ``(H, W)`` traced (multiples of :func:`size_multiple`); default the smallest such
            size twice as wide as high.
        dynamic: dynamic H and W (else the graph is fixed to ``size``).
        metadata: extra ``{key: value}`` stored (JSON for non-strings), e.g. the weights' metadata.

    Returns the metadata written. Checks the file with ``onnx.checker``.
    """
    import onnx

    if not hasattr(model, "pad_multiple"):
        raise ValueError(f"ONNX export needs an FRSNet, got {type(model).__name__}")
    if passes not in (1, 2):
        raise ValueError(f"passes must be 1 or 2, got {passes}")
    m = size_multiple(model, passes)
    h, w = size or (m, 2 * m)
    if h % m or w % m or h < 1 or w < 1:
        raise ValueError(f"the traced size {h}x{w} must be multiples of {m}")
    from frsnet.models.passes import TwoPass, without_postprocessing

    model = model.eval()
    net = model
    if passes == 2:
        net = TwoPass(model, factor=2.0)
    graph = _Graph(net).eval()
    # candidate propagation: the sparse path picks its pixels with data-dependent shapes, which a
    # trace would freeze; the dense path (the same result, tests/test_propagation.py) traces as is
    props = list((getattr(model, "propagation", None) or {}).values())
    if getattr(model, "edge_propagation", None) is not None and hasattr(model.edge_propagation, "sparse"):
        props.append(model.edge_propagation)  # the same for the final edge propagation
    sparse = [p.sparse for p in props]
    for p in props:
        p.sparse = False
    # the occlusion fill's row scans (cummin / cummax) have no ONNX operator and the guided median's
    # strips and bisection steps depend on the size and the values: both stay out of the graph, and
    # OnnxStereo(occlusion_fill=..., guided_median=...) runs them in torch on the runtime's output
    g = torch.Generator().manual_seed(0)
    example = (torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g))
    axes = {"left": {2: "height", 3: "width"}, "right": {2: "height", 3: "width"},
            "disparity": {2: "height", 3: "width"}} if dynamic else None
    try:
        with torch.no_grad(), warnings.catch_warnings(), \
                without_postprocessing(model, ("occlusion_fill", "guided_median")):
            warnings.simplefilter("ignore")  # tracer warnings about Python-side shape arithmetic
            torch.onnx.export(graph, example, os.fspath(path), dynamo=False, opset_version=OPSET,
                              input_names=["left", "right"], output_names=["disparity"], dynamic_axes=axes,
                              do_constant_folding=True)
    finally:  # the caller's model keeps its own setting, whether or not the export worked
        for p, sp in zip(props, sparse):
            p.sparse = sp
    meta = {
        "frsnet.model": (model.config or {}).get("name", type(model).__name__),
        "frsnet.config": json.dumps(model.config or {}, sort_keys=True),
        "frsnet.passes": str(passes),
        "frsnet.size_multiple": str(m),
        "frsnet.max_disparity": f"{float(net.max_disparity):g}",
        "frsnet.dynamic": str(bool(dynamic)).lower(),
        "frsnet.traced_size": f"{h}x{w}",
    }
    for k, v in (metadata or {}).items():
        meta[k] = v if isinstance(v, str) else json.dumps(v, sort_keys=True)
    proto = onnx.load(os.fspath(path))
    del proto.metadata_props[:]
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    proto.producer_name = "frsnet"
    onnx.save(proto, os.fspath(path))
    onnx.checker.check_model(os.fspath(path))
    return meta


def read_onnx_metadata(path: str | os.PathLike) -> dict:
    """The ``frsnet.*`` metadata of an exported file (``ValueError`` naming the file if unreadable)."""
    import onnx

    try:
        proto = onnx.load(os.fspath(path), load_external_data=False)
    except Exception as exc:  # onnx raises DecodeError, OSError, ...
        raise ValueError(f"{path} is not a readable ONNX file: {' '.join(str(exc).split()) or type(exc).__name__}") \
            from None
    meta = {p.key: p.value for p in proto.metadata_props}
    if "frsnet.size_multiple" not in meta:
        raise ValueError(f"{path} was not exported by `frsnet export` (no frsnet.size_multiple metadata)")
    return meta
