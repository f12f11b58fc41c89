"""What the occlusion fill costs: frsnet predict's default (two passes, edge propagation) on Motorcycle
with and without it, side by side in one run, and the fill alone on a large map.

    python scripts/occlusion_fill_cost.py [--threads 2] [--repeats 5]

Prints medians (s) and the ratio; run with nothing else busy (docs/predict.md quotes it).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved(fns: list, repeats: int) -> list[float]:
    """Median seconds of each of ``fns``, run in turn ``repeats`` times (drifts of the machine hit all)."""
    for fn in fns:
        fn()  # warm-up
    times = [[] for _ in fns]
    for _ in range(repeats):
        for t, fn in zip(times, fns):
            t0 = time.perf_counter()
            fn()
            t.append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from skimage.data import stereo_motorcycle

    from frsnet.api import load_model, with_passes
    from frsnet.models.occlusion_fill import OcclusionFill, fill_occlusions

    left, right, _ = stereo_motorcycle()
    lt, rt = (torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255 for x in (left, right))
    model = load_model(occlusions=False)
    run = with_passes(model, 2)
    fill = OcclusionFill()

    def plain():
        model.occlusion_fill = None
        return run(lt, rt)

    def with_fill():
        model.occlusion_fill = fill
        return run(lt, rt)

    with torch.no_grad():
        base, filled = interleaved([plain, with_fill], args.repeats)
        big = torch.rand(1, 1, 960, 1920) * 100
        alone = median_time(lambda: fill_occlusions(big), args.repeats)
    h, w = lt.shape[-2:]
    print(f"Motorcycle {w}x{h}, two passes + edge propagation, {args.threads} threads, medians of {args.repeats}:")
    print(f"  without the fill {base:.3f} s, with it {filled:.3f} s: {filled / base:.3f}x")
    print(f"  the fill alone on a 1920x960 map: {alone * 1000:.1f} ms")


if __name__ == "__main__":
    main()
