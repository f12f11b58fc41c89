"""How fast does each convolution of a training step run, against its FLOPs? (issue 12)

Records every ``Conv2d`` / ``ConvTranspose2d`` call (module, input shape) of one training-mode forward of
a model at a crop and batch, then times each distinct (layer configuration, input shape) alone:
forward + backward (the input's gradient too, except for a layer fed by the images) over ``--repeats``
runs after one warm-up, on the current thread count. Prints, per kind of layer, the calls, the share of
the step's convolution time, the FLOPs (2 x MACs, forward + twice that for backward) and the achieved
GFLOP/s, then the slowest single configurations.

    OMP_NUM_THREADS=1 python scripts/conv_efficiency.py --model frsnet_aa_fast --crop 192x384 --batch 4 \
        --threads 1 --json scripts/results/conv_efficiency/frsnet_aa_fast.json

Time the layers with nothing else running (pause trainings with ``kill -STOP``): the figures are
per-call wall times.
"""
from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path

import torch
from torch import nn

import frsnet


def record_calls(model: nn.Module, left: torch.Tensor, right: torch.Tensor) -> list[tuple[nn.Module, tuple, bool]]:
    """``(module, input shape, input is an image)`` for every convolution call of one forward."""
    calls = []
    hooks = []
    for mod in model.modules():
        if isinstance(mod, (nn.Conv2d, nn.ConvTranspose2d)):
            hooks.append(mod.register_forward_pre_hook(
                lambda m, inp: calls.append((m, tuple(inp[0].shape), not inp[0].requires_grad))))
    left.requires_grad_(False)
    model(left, right)
    for h in hooks:
        h.remove()
    return calls


def kind(mod: nn.Module) -> str:
    k, s = mod.kernel_size, mod.stride
    name = "ConvT" if isinstance(mod, nn.ConvTranspose2d) else "Conv"
    return f"{name} {k[0]}x{k[1]}/{s[0]}" + (f" g{mod.groups}" if mod.groups > 1 else "")


def config_key(mod: nn.Module, shape: tuple) -> tuple:
    return (type(mod).__name__, mod.in_channels, mod.out_channels, mod.kernel_size, mod.stride, mod.padding,
            mod.dilation, mod.groups, mod.bias is not None, shape)


def flops(mod: nn.Module, shape: tuple, out_shape: tuple) -> float:
    """Forward FLOPs (2 x MACs) of one call."""
    kh, kw = mod.kernel_size
    if isinstance(mod, nn.ConvTranspose2d):  # every input pixel scatters a kernel into the output
        n, c, h, w = shape
        return 2.0 * n * h * w * c * mod.out_channels * kh * kw / mod.groups
    n, c, h, w = out_shape
    return 2.0 * n * h * w * mod.in_channels * c * kh * kw / mod.groups


def time_call(mod: nn.Module, shape: tuple, image_input: bool, repeats: int, layout: str = "nchw") -> tuple[float, tuple]:
    """Median seconds of forward + backward of ``mod`` on a random input of ``shape``. ``layout``:
    ``nchw`` (contiguous, as the model runs), ``nhwc`` (input, output and gradient channels_last:
    the layer's own time in that layout), ``nhwc+copy`` (an NCHW input converted to channels_last
    and the output back, inside the timed call: what switching one layer alone costs)."""
    x = torch.randn(shape)
    if layout == "nhwc":
        x = x.to(memory_format=torch.channels_last)
    x.requires_grad_(not image_input)
    if layout == "nhwc+copy":
        run = lambda t: mod(t.to(memory_format=torch.channels_last)).contiguous()  # noqa: E731
    else:
        run = mod
    out = run(x)
    g = torch.randn_like(out)
    times = []
    for i in range(repeats + 1):
        mod.zero_grad(set_to_none=True)
        x.grad = None
        t0 = time.perf_counter()
        out = run(x)
        out.backward(g)
        if i:
            times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2], tuple(out.shape)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--crop", default="192x384")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--layouts", action="store_true",
                    help="also time every configuration channels_last, alone and with the conversions (time_call)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    h, w = (int(v) for v in args.crop.lower().split("x"))
    model = frsnet.create_model(args.model).train()
    left, right = torch.rand(args.batch, 3, h, w), torch.rand(args.batch, 3, h, w)
    calls = record_calls(model, left, right)
    uses = collections.Counter(config_key(m, s) for m, s, _ in calls)
    rows, seen = [], set()
    for mod, shape, image_input in calls:
        key = config_key(mod, shape)
        if key in seen:
            continue
        seen.add(key)
        sec, out_shape = time_call(mod, shape, image_input, args.repeats)
        f = 3.0 * flops(mod, shape, out_shape)  # forward + input and weight gradients
        row = {"kind": kind(mod), "in": list(shape), "out": list(out_shape), "calls": uses[key],
               "s_per_call": sec, "gflop_per_call": f / 1e9, "gflops_per_s": f / sec / 1e9}
        if args.layouts:
            row["s_nhwc"] = time_call(mod, shape, image_input, args.repeats, "nhwc")[0]
            row["s_nhwc_copy"] = time_call(mod, shape, image_input, args.repeats, "nhwc+copy")[0]
        rows.append(row)
    total = sum(r["s_per_call"] * r["calls"] for r in rows)
    by_kind: dict[str, dict] = {}
    for r in rows:
        k = by_kind.setdefault(r["kind"], {"calls": 0, "s": 0.0, "gflop": 0.0})
        k["calls"] += r["calls"]
        k["s"] += r["s_per_call"] * r["calls"]
        k["gflop"] += r["gflop_per_call"] * r["calls"]
    print(f"{args.model}, {args.crop}, batch {args.batch}, {args.threads} thread(s): {len(calls)} convolution calls, "
          f"{total:.2f} s forward + backward in all, {sum(k['gflop'] for k in by_kind.values()):.0f} GFLOP")
    print("| layer | calls | s | share | GFLOP | GFLOP/s |\n|---|---|---|---|---|---|")
    for name, k in sorted(by_kind.items(), key=lambda kv: -kv[1]["s"]):
        print(f"| {name} | {k['calls']} | {k['s']:.3f} | {100 * k['s'] / total:.1f} % | {k['gflop']:.1f} | "
              f"{k['gflop'] / k['s']:.1f} |")
    print(f"\nslowest {args.top} configurations (time x calls):")
    for r in sorted(rows, key=lambda r: -r["s_per_call"] * r["calls"])[: args.top]:
        extra = (f"; channels_last {1e3 * r['s_nhwc']:.1f} ms, with the copies {1e3 * r['s_nhwc_copy']:.1f} ms"
                 if args.layouts else "")
        print(f"  {r['kind']:<12} in {r['in']} out {r['out']} x{r['calls']}: {1e3 * r['s_per_call']:.1f} ms/call, "
              f"{r['gflops_per_s']:.1f} GFLOP/s{extra}")
    if args.layouts:
        gain = [r for r in rows if r["s_nhwc_copy"] < 0.9 * r["s_per_call"]]
        saved = sum((r["s_per_call"] - r["s_nhwc_copy"]) * r["calls"] for r in gain)
        print(f"\nchannels_last (with the copies) is >10 % faster for {len(gain)} of {len(rows)} configurations, "
              f"saving {saved:.2f} s of {total:.2f} s; the same layout everywhere (no copies): "
              f"{sum(r['s_nhwc'] * r['calls'] for r in rows):.2f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, "total_s": total,
                                         "by_kind": by_kind, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
