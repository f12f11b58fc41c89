"""Where the peak memory of one eval forward lies: peak resident memory of each top-level part, and
the peak of the live activations.

    OMP_NUM_THREADS=1 python scripts/memory_probe.py --model frsnet_aa --size 384 1248 [--fuse-bn] [--live]

For each of the model's parts (extractor, every head, every refinement stage; the submodules of
``--expand`` too) a forward pre-hook resets the process's peak RSS (``/proc/self/clear_refs``,
Linux) and the forward hook reads it back (``VmHWM``): the table gives, per part, the resident
memory when it starts and its peak while it runs, both above the resident memory before the model was
built (so weights + inputs + activations, the quantity ``frsnet bench`` reports as Mem). Random weights
(memory does not depend on them), batch 1, no_grad.

Resident memory also holds what the allocator keeps after a free, so it depends on the order of
allocations as much as on what is alive. ``--live`` runs the forward a second time under
``torch.profiler`` (``profile_memory=True``) and sums the allocations and frees it records in time order:
the peak of that sum is the largest set of live tensors (activations only: the weights and inputs exist
before), the quantity ``torch.cuda.max_memory_allocated`` gives on a GPU.
"""
from __future__ import annotations

import argparse
import re

import torch

from frsnet.registry import create_model


def _status_kb(key: str) -> int:
    return int(re.search(rf"{key}:\s+(\d+)", open("/proc/self/status").read()).group(1))


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="frsnet_aa")
    ap.add_argument("--size", type=int, nargs=2, default=(384, 1248), metavar=("H", "W"))
    ap.add_argument("--fuse-bn", action="store_true")
    ap.add_argument("--expand", nargs="*", default=["refinement.stages.1"],
                    help="parts whose direct children get rows of their own")
    ap.add_argument("--live", action="store_true", help="also the peak of live activations (torch.profiler)")
    args = ap.parse_args()

    base = _status_kb("VmRSS")
    model = create_model(args.model).eval()
    if args.fuse_bn:
        from frsnet.models.fuse import fuse_batchnorm
        fuse_batchnorm(model)  # in place
    parts = [("extractor", model.extractor)]
    parts += [(f"heads.{k}", h) for k, h in model.heads.items()]
    if model.refinement is not None:
        parts += [(f"refinement.stages.{i}", s) for i, s in enumerate(model.refinement.stages)]
    for name in args.expand:
        mod = model.get_submodule(name)
        parts += [(f"{name}.{n}", m) for n, m in mod.named_children()]
    rows: list[tuple[str, int, int]] = []

    def pre(name):
        def hook(_m, _inp):
            rows.append((name, _status_kb("VmRSS"), -1))
            _reset_peak()
        return hook

    def post(name):
        def hook(_m, _inp, _out):
            i = max(j for j, r in enumerate(rows) if r[0] == name)
            rows[i] = (name, rows[i][1], _status_kb("VmHWM"))
            _reset_peak()
        return hook

    for name, mod in parts:
        mod.register_forward_pre_hook(pre(name))
        mod.register_forward_hook(post(name))
    h, w = args.size
    g = torch.Generator().manual_seed(0)
    left = torch.rand(1, 3, h, w, generator=g)
    right = torch.rand(1, 3, h, w, generator=g)
    _reset_peak()
    with torch.no_grad():
        model(left, right)
    total = _status_kb("VmHWM")
    print(f"{args.model} {h}x{w} fuse_bn={args.fuse_bn}: MB above the RSS before the model was built")
    print(f"{'part':42s} {'at start':>9s} {'peak':>9s}")
    for name, start, peak in rows:
        print(f"{name:42s} {(start - base) / 1024:9.1f} {(peak - base) / 1024:9.1f}")
    print(f"{'(after the last hook)':42s} {'':9s} {(total - base) / 1024:9.1f}")
    if args.live:
        print(f"peak of live activations: {live_peak_bytes(model, left, right) / 2**20:.1f} MB")


def live_peak_bytes(model: torch.nn.Module, left: torch.Tensor, right: torch.Tensor) -> int:
    """Largest sum of live allocations during ``model(left, right)`` under no_grad (profiler records)."""
    from torch.profiler import ProfilerActivity, profile

    with torch.no_grad(), profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        model(left, right)
    cur = peak = 0
    for event in sorted(prof.events(), key=lambda e: e.time_range.start):
        cur += event.self_cpu_memory_usage  # allocations inside the op minus frees
        peak = max(peak, cur)
    return peak


if __name__ == "__main__":
    main()
