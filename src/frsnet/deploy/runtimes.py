"""Run an exported FRSNet graph with onnxruntime or OpenVINO, behind the torch model's interface.

``OnnxStereo(path, backend)`` is called like the network: ``left, right (1, 3, H, W)`` tensors
(uint8, or float in [0, 1]) → ``(1, 1, H, W)`` px. It pads bottom/right by replication to the graph's
size multiple and crops the result, as FRSNet does inside.
"""
from __future__ import annotations

import os

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

BACKENDS = ("torch", "onnxruntime", "openvino")
EXTRA = {"onnxruntime": "onnx", "openvino": "openvino"}


class BackendUnavailable(ImportError):
    """The backend's package is not installed (the message names the extra)."""


def _session(path: str, backend: str, threads: int | None, precision: str):
    if backend == "onnxruntime":
        try:
            import onnxruntime as ort
        except ImportError:
            raise BackendUnavailable("the onnxruntime backend needs `pip install frsnet[onnx]`") from None
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
        return lambda l, r: sess.run(None, {"left": l, "right": r})[0]
    if backend == "openvino":
        try:
            import openvino as ov
        except ImportError:
            raise BackendUnavailable("the openvino backend needs `pip install frsnet[openvino]`") from None
        config = {"INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32"}
        if threads:
            config["INFERENCE_NUM_THREADS"] = int(threads)
        compiled = ov.Core().compile_model(path, "CPU", config)
        return lambda l, r: compiled({"left": l, "right": r})[compiled.output(0)]
    raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS[1:])}")


class OnnxStereo(nn.Module):
    """An exported graph (:func:`~frsnet.deploy.onnx_export.export_onnx`) on ``backend``.

    Args:
        path: the ``.onnx`` file.
        backend: ``"onnxruntime"`` or ``"openvino"``.
        threads: intra-op threads (None: the runtime's default).
        precision: ``"fp32"``, or ``"bf16"`` (OpenVINO's inference precision on AMX/AVX-512 CPUs).
        occlusion_fill: a module ``(disp (1,1,H,W) px) -> (1,1,H,W) px`` run in torch on the graph's output
            (:class:`~frsnet.models.occlusion_fill.OcclusionFill`: it has no ONNX form, so
            :func:`~frsnet.deploy.onnx_export.export_onnx` leaves it out of the graph); None: the graph's map.
        guided_median: a module ``(disp (1,1,H,W) px, left (1,3,H,W) in [0, 1]) -> (1,1,H,W) px`` run after
            it, likewise (:class:`~frsnet.models.guided_median.GuidedMedian`, not in the graph either).
    """

    def __init__(self, path: str | os.PathLike, backend: str = "onnxruntime", threads: int | None = None,
                 precision: str = "fp32", occlusion_fill: nn.Module | None = None,
                 guided_median: nn.Module | None = None) -> None:
        super().__init__()
        self.occlusion_fill, self.guided_median = occlusion_fill, guided_median
        from .onnx_export import read_onnx_metadata

        self.path, self.backend = os.fspath(path), backend
        self.metadata = read_onnx_metadata(self.path)
        self.multiple = int(self.metadata["frsnet.size_multiple"])
        self.fixed = None
        if self.metadata.get("frsnet.dynamic") == "false":
            self.fixed = tuple(int(v) for v in self.metadata["frsnet.traced_size"].split("x"))
        self.max_disparity = float(self.metadata.get("frsnet.max_disparity", "nan"))
        self._run = _session(self.path, backend, threads, precision)
        self.train(False)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        if left.shape != right.shape or left.dim() != 4 or left.shape[:2] != (1, 3):
            raise ValueError(f"expected left and right (1, 3, H, W), got {tuple(left.shape)} and {tuple(right.shape)}")
        h, w = left.shape[-2:]
        m = self.multiple
        ph, pw = (self.fixed[0] - h, self.fixed[1] - w) if self.fixed else ((-h) % m, (-w) % m)
        if ph < 0 or pw < 0:
            raise ValueError(f"this graph is fixed to {self.fixed[1]}x{self.fixed[0]}; the pair is {w}x{h}")
        views = []
        for x in (left, right):
            x = x.float() / 255.0 if x.dtype == torch.uint8 else x.float()
            if ph or pw:
                x = F.pad(x, (0, pw, 0, ph), mode="replicate")
            views.append(np.ascontiguousarray(x.cpu().numpy(), dtype=np.float32))
        out = np.asarray(self._run(*views))
        disp = torch.from_numpy(np.ascontiguousarray(out[..., :h, :w], dtype=np.float32))
        if self.occlusion_fill is not None:
            disp = self.occlusion_fill(disp)
        if self.guided_median is not None:
            disp = self.guided_median(disp, torch.from_numpy(views[0][..., :h, :w]))
        return disp
