"""Peak memory and time of ``frsnet predict`` against resolution, whole-image and tiled (docs/scaling.md).

Each size is the Middlebury 2014 *Motorcycle* pair that scikit-image ships, resized to ``WxH``
(bicubic; its disparities grow with the width) and written as PNG. Every run is a fresh
``frsnet predict`` process; its peak resident memory is the child's ``ru_maxrss``.

    python scripts/scaling_probe.py --sizes 1242x375 1920x1080 3840x2160 --modes whole tiled \
        --max-memory 8G --json runs/scaling.json --plot docs/img/scaling.png

``whole`` runs are skipped where the estimate exceeds the free memory. For the sizes run both ways the
mean absolute difference of the two disparity maps is reported too.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def make_pair(folder: Path, width: int, height: int, pattern: str = "resize") -> tuple[Path, Path]:
    """``resize``: Motorcycle resized to ``width x height`` (its disparities grow with the width);
    ``mosaic``: Motorcycle repeated at its own size (741x500, disparities up to ~70 px), as a wide
    scene far away."""
    from PIL import Image
    from skimage import data

    folder.mkdir(parents=True, exist_ok=True)
    tag = "" if pattern == "resize" else f"_{pattern}"
    paths = (folder / f"l_{width}x{height}{tag}.png", folder / f"r_{width}x{height}{tag}.png")
    if all(p.is_file() for p in paths):
        return paths
    left, right, _ = data.stereo_motorcycle()
    for img, path in zip((left, right), paths):
        if pattern == "mosaic":
            reps = (-(-height // img.shape[0]), -(-width // img.shape[1]), 1)
            Image.fromarray(np.tile(img, reps)[:height, :width]).save(path, compress_level=1)
        else:
            Image.fromarray(img).resize((width, height), Image.BICUBIC).save(path, compress_level=1)
    return paths


def run_predict(left: Path, right: Path, out: Path, args: list[str], threads: int) -> dict:
    cmd = [sys.executable, "-m", "frsnet.cli.main", "predict", str(left), str(right), "-o", str(out), "--npy", *args]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.stdout.read()
    stderr = proc.stderr.read()
    rc = os.waitstatus_to_exitcode(status)
    note = next((line for line in stderr.splitlines() if "tiles" in line), "")
    return {"rc": rc, "wall_s": wall, "peak_rss_gib": usage.ru_maxrss * 1024 / 2**30, "note": note,
            "stderr": stderr.strip().splitlines()[-1:] if rc else []}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["1242x375", "1920x1080", "3840x2160"], metavar="WxH")
    ap.add_argument("--modes", nargs="+", default=["whole", "tiled"], choices=["whole", "tiled"])
    ap.add_argument("--max-memory", default="8G", help="the budget of the tiled runs")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pattern", default="resize", choices=["resize", "mosaic"],
                    help="how a size is made from Motorcycle (make_pair)")
    ap.add_argument("--work", default=None, help="folder for the images and outputs (default: a temp dir)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args(argv)
    from frsnet.memory import available_memory, model_bytes, FULL_RES_BYTES_PER_PIXEL

    work = Path(args.work or tempfile.mkdtemp(prefix="frsnet_scaling_"))
    rows = []
    for size in args.sizes:
        w, h = map(int, size.lower().split("x"))
        lp, rp = make_pair(work / "pairs", w, h, args.pattern)
        outs = {}
        for mode in args.modes:
            if mode == "whole":
                need = model_bytes(w * h) + FULL_RES_BYTES_PER_PIXEL * w * h
                free = available_memory() or 0
                if need > free:
                    rows.append({"size": size, "mode": mode, "pixels": w * h, "skipped": f"needs ~{need / 2**30:.1f} GiB"})
                    print(f"{size} whole: skipped (needs ~{need / 2**30:.1f} GiB, {free / 2**30:.1f} free)", flush=True)
                    continue
                extra = ["--max-memory", f"{max(need, free) / 2**30:.2f}G"]
            else:
                extra = ["--max-memory", args.max_memory]
            out = work / f"out_{size}_{mode}"
            r = run_predict(lp, rp, out, extra, args.threads)
            r.update(size=size, mode=mode, pixels=w * h, pattern=args.pattern)
            if r["rc"] == 0:
                outs[mode] = out / f"{lp.stem}_disp.npy"
            rows.append(r)
            print(f"{size} {mode}: rc {r['rc']} {r['wall_s']:.1f} s peak RSS {r['peak_rss_gib']:.2f} GiB "
                  f"{r['note'] or ''}{r['stderr']}", flush=True)
        if len(outs) == 2:
            a, b = np.load(outs["whole"]), np.load(outs["tiled"])
            diff = np.abs(a - b)
            rows.append({"size": size, "mode": "diff", "mean_abs_px": float(diff.mean()),
                         "p99_abs_px": float(np.quantile(diff, 0.99)), "max_abs_px": float(diff.max())})
            print(f"{size} tiled vs whole: mean {diff.mean():.4f} px, p99 {np.quantile(diff, 0.99):.4f}, "
                  f"max {diff.max():.3f}", flush=True)
        for o in outs.values():  # the big outputs are not needed any more
            for f in o.parent.glob("*"):
                f.unlink()
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if args.plot:
        plot(rows, args.plot, args.max_memory)
    return 0


def plot(rows, path, budget):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for mode, style in (("whole", "o-"), ("tiled", "s--")):
        pts = sorted((r["pixels"] / 1e6, r["peak_rss_gib"], r["wall_s"]) for r in rows
                     if r.get("mode") == mode and r.get("rc") == 0)
        if not pts:
            continue
        mp, rss, t = zip(*pts)
        axes[0].plot(mp, rss, style, label=mode if mode == "whole" else f"tiled (--max-memory {budget})")
        axes[1].plot(mp, t, style, label=mode)
    axes[0].set(xscale="log", xlabel="megapixels", ylabel="peak RSS (GiB)", title="memory")
    axes[1].set(xscale="log", yscale="log", xlabel="megapixels", ylabel="wall time (s)", title="time")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("frsnet predict, frsnet_aa_fast, two passes, CPU")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
