"""Parameters, FLOPs and CPU time of frsnet_ga vs ganet_deep, side by side in one run.

Usage: PYTHONPATH=src python scripts/ga_models.py [--size 384x1248] [--ganet-size 384x1248] [--repeat R] [--no-time]
FLOPs: torch.utils.flop_counter.FlopCounterMode (convs, matmuls) plus a hand count of the SGA/LGA
ops it cannot see: SGA ≈ 43 FLOPs per volume element per layer (4 directions × (5 mul + 4 add +
~1 for the max over D) + 3 for the max over directions), LGA = 150 FLOPs (75 multiply-adds) per
element per application. ``--ganet-size`` smaller than ``--size`` scales ganet_deep's FLOPs and time
by the pixel ratio (exact for FLOPs when both sizes are multiples of 48; time is an estimate).
"""
from __future__ import annotations

import argparse
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

import frsnet
from frsnet.models.baselines_ga import GANetDeepHead
from frsnet.models.heads.ga import GAHead, SGABlock


def _hand_flops(model, left, right) -> int:
    """SGA/LGA FLOPs by forward hooks on the SGA blocks and the heads' cost convs."""
    total = 0
    hooks = []

    def on_sga(mod, inp, out):
        nonlocal total
        total += 43 * inp[0].numel()

    for m in model.modules():
        if isinstance(m, SGABlock):
            hooks.append(m.register_forward_hook(on_sga))
        if isinstance(m, GAHead) and m.lga_iterations:
            iters = m.lga_iterations
            hooks.append(m.to_cost.register_forward_hook(
                lambda mod, i, o, k=iters: globals().__setitem__("_lga", globals().get("_lga", 0) + 150 * k * o.numel())))
        if isinstance(m, GANetDeepHead):
            hooks.append(m.to_cost.register_forward_hook(
                lambda mod, i, o: globals().__setitem__("_lga", globals().get("_lga", 0) + 150 * 2 * o.numel())))
    globals()["_lga"] = 0
    with torch.no_grad():
        model(left, right)
    for h in hooks:
        h.remove()
    return total + globals()["_lga"]


def measure(name: str, h: int, w: int) -> dict:
    torch.manual_seed(0)
    model = frsnet.create_model(name).eval()
    params = sum(p.numel() for p in model.parameters())
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(left, right)
    flops = counter.get_total_flops()
    hand = _hand_flops(model, left, right)  # (both counting passes also warm oneDNN up)
    return dict(name=name, size=f"{h}x{w}", params=params, flops=flops, hand=hand, ms=float("inf"),
                model=model, inputs=(left, right))


def time_alternating(rows: list[dict], repeat: int) -> None:
    """One forward of each model per round, alternating, best of ``repeat`` rounds (shared CPUs)."""
    for _ in range(repeat):
        for r in rows:
            with torch.no_grad():
                t0 = time.perf_counter()
                r["model"](*r["inputs"])
                r["ms"] = min(r["ms"], (time.perf_counter() - t0) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="384x1248")
    ap.add_argument("--ganet-size", default=None, help="measure ganet_deep here and scale to --size")
    ap.add_argument("--no-time", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="alternating timing rounds (best is kept)")
    args = ap.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    gh, gw = (int(v) for v in (args.ganet_size or args.size).split("x"))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, cpu")
    rows = [measure("frsnet_ga", h, w), measure("ganet_deep", gh, gw)]
    if not args.no_time:
        time_alternating(rows, args.repeat)
    scale = (h * w) / (gh * gw)
    for r, s in zip(rows, (1.0, scale)):
        note = "" if s == 1 else f" (measured at {r['size']}, x{s:g})"
        print(f"{r['name']}: {r['params'] / 1e6:.2f} M params, {r['flops'] * s / 1e9:.1f} GFLOPs counted "
              f"+ {r['hand'] * s / 1e9:.1f} GFLOPs SGA/LGA by hand, CPU forward {r['ms'] * s:.0f} ms{note}")
    if not args.no_time:
        print(f"ganet_deep / frsnet_ga time ratio: {rows[1]['ms'] * scale / rows[0]['ms']:.1f}x")


if __name__ == "__main__":
    main()
