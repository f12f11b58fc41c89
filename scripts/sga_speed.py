"""Time SGA (and LGA) on the GANet-sized volume and on the FRSNet-GA head shapes.

Usage: PYTHONPATH=src python scripts/sga_speed.py [--threads N] [--repeat R] [--skip-big]
       PYTHONPATH=src python scripts/sga_speed.py --against 449123e   # A/B vs an older sga.py
Prints one line per shape: forward (no grad) and forward+backward milliseconds (best of R).
"""
from __future__ import annotations

import argparse
import time

import torch

from frsnet.ops.lga import lga
from frsnet.ops.sga import sga


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def time_sga(shape, repeat: int, backward: bool = True) -> tuple[float, float]:
    b, c, d, h, w = shape
    vol = torch.randn(shape)
    wts = torch.randn(b, 4, 5, c, h, w)
    with torch.no_grad():
        fwd = _best(lambda: sga(vol, wts), repeat)
    bwd = float("nan")
    if backward:
        vol.requires_grad_(True)
        wts.requires_grad_(True)

        def step():
            sga(vol, wts).sum().backward()

        bwd = _best(step, repeat)
    return fwd, bwd


def time_lga(shape, repeat: int, iterations: int = 3) -> float:
    b, c, d, h, w = shape
    vol = torch.randn(shape)
    wts = torch.randn(b, 75, h, w)
    with torch.no_grad():
        return _best(lambda: lga(vol, wts, iterations=iterations), repeat)


def compare_against(rev: str, repeat: int) -> None:
    """Forward of ``src/frsnet/ops/sga.py`` at git ``rev`` vs now, one thread, alternating."""
    import importlib.util
    import subprocess
    import tempfile

    src = subprocess.run(["git", "show", f"{rev}:src/frsnet/ops/sga.py"], capture_output=True, text=True, check=True).stdout
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location("sga_old", f.name)
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    torch.set_num_threads(1)
    for shape in [(1, 32, 48, 128, 416), (1, 16, 4, 128, 416)]:
        b, c, d, h, w = shape
        vol, wts = torch.randn(shape), torch.randn(b, 4, 5, c, h, w)
        best = {"old": float("inf"), "new": float("inf")}
        with torch.no_grad():
            for _ in range(repeat):
                for name, fn in (("old", old.sga), ("new", sga)):
                    best[name] = min(best[name], _best(lambda: fn(vol, wts), 1))
        print(f"SGA forward {shape}, 1 thread: {rev} {best['old']:.0f} ms, now {best['new']:.0f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-big", action="store_true", help="skip the (1, 32, 48, 128, 416) volume")
    ap.add_argument("--channels", type=int, default=16, help="GAHead channels for the FRSNet-GA shapes")
    ap.add_argument("--against", metavar="REV", help="A/B the forward against sga.py at this git revision")
    args = ap.parse_args()
    if args.against:
        compare_against(args.against, args.repeat)
        return
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device cpu")
    if not args.skip_big:
        shape = (1, 32, 48, 128, 416)
        fwd, bwd = time_sga(shape, max(1, args.repeat // 2), backward=False)
        print(f"SGA {shape}: forward {fwd:.0f} ms")
    # FRSNet-GA at 384x1248: scales 1/48 … 1/3, D_cv = 4.
    total = 0.0
    for s in (48, 24, 12, 6, 3):
        shape = (1, args.channels, 4, -(-384 // s), -(-1248 // s))
        fwd, bwd = time_sga(shape, args.repeat)
        total += fwd
        lg = time_lga((1, 1, 4, shape[3], shape[4]), args.repeat)
        print(f"SGA {shape}: forward {fwd:.1f} ms, forward+backward {bwd:.1f} ms; LGA x3 (1 ch) {lg:.1f} ms")
    print(f"SGA forward, one layer at each of the five scales: {total:.1f} ms")


if __name__ == "__main__":
    main()
