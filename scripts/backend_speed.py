"""Torch against the exported graph on onnxruntime and OpenVINO: time at a size, and agreement on
scikit-image's Motorcycle pair (docs/deploy.md).

    python scripts/backend_speed.py --model frsnet_aa_fast --size 384 1248 --threads 2 --repeats 3

Every backend runs the same two-pass prediction on the same random pair: the graph's (local search in,
edge propagation out, as ``frsnet export`` writes it by default), then the occlusion fill and the guided
median in torch, as ``frsnet predict --backend`` does — against torch's ``frsnet predict --no-edges``.
The median of ``--repeats`` timed runs after one warm-up. Run it on a quiet machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--size", type=int, nargs=2, default=[384, 1248], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backends", nargs="+", default=["torch", "onnxruntime", "openvino", "openvino-bf16"],
                    help="torch, torch-bf16 (autocast), torch-bf16-native (frsnet/models/lowp.py), onnxruntime, "
                         "openvino, openvino-bf16")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from skimage import data

    from frsnet.api import load_model, with_passes
    from frsnet.deploy.onnx_export import export_onnx
    from frsnet.deploy.runtimes import OnnxStereo

    from frsnet.models.guided_median import GuidedMedian
    from frsnet.models.occlusion_fill import OcclusionFill

    net = load_model(args.model, edges=False)  # the graph leaves the edge propagation out (docs/deploy.md)
    tmp = tempfile.TemporaryDirectory()
    path = Path(tmp.name) / "m.onnx"
    t0 = time.perf_counter()
    export_onnx(net, path, passes=2)
    export_s = time.perf_counter() - t0
    g = torch.Generator().manual_seed(0)
    h, w = args.size
    pair = (torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g))
    ml, mr, _ = data.stereo_motorcycle()
    moto = tuple(torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255 for x in (ml, mr))
    torch_net = with_passes(net, 2)
    with torch.no_grad():
        ref = torch_net(*moto)
    rows = {"model": args.model, "size": args.size, "threads": args.threads, "export_s": export_s, "backends": {}}
    for name in args.backends:
        t0 = time.perf_counter()
        if name == "torch":
            run = torch_net
        elif name == "torch-bf16":
            def run(left, right):
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    return torch_net(left, right)
        elif name == "torch-bf16-native":
            import copy

            from frsnet.models.lowp import to_native

            run = with_passes(to_native(copy.deepcopy(net)), 2)
        else:
            backend, _, prec = name.partition("-")
            run = OnnxStereo(path, backend, threads=args.threads, precision=prec or "fp32",
                             occlusion_fill=OcclusionFill(), guided_median=GuidedMedian())
        load_s = time.perf_counter() - t0
        times = []
        with torch.no_grad():
            run(*pair)  # warm-up
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                run(*pair)
                times.append(time.perf_counter() - t0)
            diff = (run(*moto) - ref).abs()
        row = {"median_s": statistics.median(times), "times_s": times, "load_s": load_s,
               "motorcycle_mean_abs_px": float(diff.mean()), "motorcycle_max_abs_px": float(diff.max())}
        rows["backends"][name] = row
        print(f"{name:14s} {row['median_s']:.3f} s  (load {load_s:.1f} s)  vs torch on Motorcycle: mean "
              f"{row['motorcycle_mean_abs_px']:.4f} px, max {row['motorcycle_max_abs_px']:.3f}", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
