"""fp32, bf16 autocast and native bf16 (frsnet/models/lowp.py) side by side in one process, the network
only (one pass, BatchNorm folded, channels_last, no final steps), with the eval path's default layout
(row strips in fp32; whole in bf16 up to ``LOW_PRECISION_WHOLE_PIXELS``), with strips everywhere and
whole everywhere (docs/deploy.md, "Native bf16").

    OMP_NUM_THREADS=2 python scripts/native_bf16_speed.py --model frsnet_aa_fast --threads 2 \\
        --json scripts/results/session31/native_bf16_frsnet_aa_fast.json

Every round runs each case once, in turn, so that the machine's drift is shared; the median of the
rounds after the first. Mean |difference| from fp32 on the same random pair, px.
"""
from __future__ import annotations

import argparse
import copy
import json
import statistics
import time
from pathlib import Path

import torch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--size", type=int, nargs=2, default=[384, 1248], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--nchw", action="store_true", help="keep the model in NCHW (as frsnet predict and bench do)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    import frsnet.ops.strips as strips
    from frsnet.api import load_model
    from frsnet.models.lowp import to_native

    net = load_model(args.model, edges=False, occlusions=False, median=False, search=False)
    if not args.nchw:
        net = net.to(memory_format=torch.channels_last)
    native = to_native(copy.deepcopy(net))
    g = torch.Generator().manual_seed(0)
    h, w = args.size
    left, right = torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)
    default_strip, default_low = strips.STRIP_PIXELS, strips.LOW_PRECISION_WHOLE_PIXELS
    layouts = (("default", default_strip, default_low), ("strips", default_strip, 0), ("whole", 1 << 40, 0))
    cases = [(f"{prec}, {layout}", model, prec == "bf16 autocast", px, low)
             for layout, px, low in layouts
             for prec, model in (("fp32", net), ("bf16 autocast", net), ("bf16 native", native))]
    times = {name: [] for name, *_ in cases}
    outs = {}
    try:
        with torch.no_grad():
            for _ in range(args.rounds):
                for name, model, autocast, px, low in cases:
                    strips.STRIP_PIXELS, strips.LOW_PRECISION_WHOLE_PIXELS = px, low
                    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
                        t0 = time.perf_counter()
                        outs[name] = model(left, right)
                        times[name].append(time.perf_counter() - t0)
    finally:
        strips.STRIP_PIXELS, strips.LOW_PRECISION_WHOLE_PIXELS = default_strip, default_low
    ref = outs["fp32, default"]
    rows = {}
    for name in times:
        med = statistics.median(times[name][1:])
        rows[name] = {"median_s": med, "times_s": times[name], "mean_abs_px_vs_fp32": float((outs[name] - ref).abs().mean())}
        print(f"{args.model:15s} {name:22s} {med:.3f} s  ({rows['fp32, default']['median_s'] / med if 'fp32, default' in rows else 1:.2f}x fp32)"
              f"  |d - fp32| {rows[name]['mean_abs_px_vs_fp32']:.3f} px", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"model": args.model, "size": args.size, "threads": args.threads,
                                               "channels_last": not args.nchw,
                                               "cases": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
