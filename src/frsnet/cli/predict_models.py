"""Which network ``frsnet predict`` (and ``frsnet export``) runs: a registered model with its weights
(:func:`load_torch_model`: bundled, a file or random, the CLI's options applied), or an ONNX graph on
``--backend onnxruntime|openvino`` (:func:`load_onnx_model`: a given ``--onnx`` file, or the model
exported on the fly), and how ``--max-disp`` picks the number of passes (:func:`apply_max_disp_hint`).
Every failure is a one-line :class:`~.common.CLIError`."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import CLIError, check_model_name, graph_passes, load_options, resolve_weights


def load_torch_model(args, device):
    from frsnet.api import load_model

    check_model_name(args.model)
    weights = resolve_weights(args.weights)
    try:
        model = load_model(args.model, weights, device, **load_options(args))
    except FileNotFoundError as exc:
        if weights == "default":
            raise CLIError(
                f"no bundled weights for {args.model} yet; pass --weights PATH.safetensors, or --weights none "
                "for an untrained (random) model"
            ) from None
        raise CLIError(f"--weights {args.weights}: {exc}") from None
    except Exception as exc:  # unreadable or mismatched weights file, ...
        raise CLIError(f"cannot load model {args.model!r} with weights {args.weights!r}: {exc}") from None
    if weights is None:
        print(f"frsnet: note: {args.model} has random weights (--weights none): its disparity is meaningless",
              file=sys.stderr)
    if getattr(args, "backend", "torch") == "torch":  # bf16 / fp16: channels_last; bf16-native: converted
        from frsnet.precision import as_precision

        model = as_precision(model, getattr(args, "precision", "fp32"))
    return model


def load_onnx_model(args, device):
    """The network as an :class:`~frsnet.deploy.runtimes.OnnxStereo` on ``--backend``."""
    import tempfile

    import torch

    from frsnet.deploy.runtimes import BackendUnavailable, OnnxStereo

    if device.type != "cpu":
        raise CLIError(f"--backend {args.backend} runs on the CPU; drop --device {args.device}")
    if args.precision in ("fp16", "bf16-native") or (args.precision == "bf16" and args.backend == "onnxruntime"):
        raise CLIError(f"--backend {args.backend} has no --precision {args.precision} (openvino takes bf16)")
    path, tmp = args.onnx, None
    try:
        if path is None:
            from frsnet.deploy.onnx_export import export_onnx

            try:
                import onnx  # noqa: F401
            except ImportError:
                raise CLIError(f"--backend {args.backend} needs the onnx package: pip install frsnet[onnx]") from None
            base = load_torch_model(args, "cpu")
            if not hasattr(base, "pad_multiple"):
                raise CLIError(f"--backend {args.backend}: only FRSNet models can be exported")
            apply_max_disp_hint(args, base, most=2)
            tmp = tempfile.TemporaryDirectory(prefix="frsnet_onnx_")
            path = str(Path(tmp.name) / "model.onnx")
            print(f"frsnet: note: exporting {args.model} to ONNX for --backend {args.backend} (save it with "
                  "`frsnet export` and pass --onnx to skip this)", file=sys.stderr)
            export_onnx(base, path, passes=graph_passes(args.passes))
        try:
            fill = None
            if getattr(args, "occlusions", True):  # not in the graph (no ONNX form): in torch, as predict does
                from frsnet.models.occlusion_fill import OcclusionFill

                fill = OcclusionFill()
            median = None
            if getattr(args, "median", True):
                from frsnet.models.guided_median import GuidedMedian

                median = GuidedMedian()
            model = OnnxStereo(path, args.backend, threads=torch.get_num_threads(), precision=args.precision,
                               occlusion_fill=fill, guided_median=median)
        except BackendUnavailable as exc:
            raise CLIError(f"--backend {args.backend}: {exc}") from None
        except ValueError as exc:
            raise CLIError(f"--onnx {path}: {exc}") from None
        except Exception as exc:  # the runtime's own error types
            raise CLIError(f"--onnx {path}: {args.backend} cannot load it: {' '.join(str(exc).split())}") from None
        n_graph = int(model.metadata.get("frsnet.passes", "0"))
        if args.passes is not None and graph_passes(args.passes) != n_graph:
            raise CLIError(f"--passes {args.passes}: the graph {path} runs {n_graph} pass(es); export another")
        return model
    finally:
        if tmp is not None:
            tmp.cleanup()  # the runtime holds the graph in memory


def apply_max_disp_hint(args, model, most: int | None = None) -> None:
    """``--max-disp`` without ``--passes`` (and no ``--seed``): set ``args.passes`` from it, at most
    ``most`` (an exported graph runs two)."""
    if args.max_disp is not None and args.passes is None and args.seed_method == "none":
        from frsnet.api import passes_for_max_disp

        args.passes = passes_for_max_disp(model, args.max_disp)
        if most is not None and isinstance(args.passes, int):
            args.passes = min(args.passes, most)
