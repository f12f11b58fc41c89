"""What the final steps cost: frsnet predict's default (two passes) on Motorcycle with the post-processing
steps added one at a time — none, + edge propagation, + local search, + occlusion fill, + guided median (the default),
and the default with the left-right check (``--lr-check``, frsnet/models/left_right.py) — run in turn so that the machine's drifts hit all of them, and each step alone on a large map.

    python scripts/postprocess_cost.py [--threads 2] [--repeats 5]

Prints medians (s) and ratios to the network alone; run with nothing else busy (docs/predict.md).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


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


def motorcycle() -> tuple[torch.Tensor, torch.Tensor]:
    """scikit-image's Motorcycle pair as ``(1, 3, 500, 741)`` float tensors in [0, 1]."""
    from skimage.data import stereo_motorcycle

    left, right, _ = stereo_motorcycle()
    return tuple(torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255 for x in (left, right))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from frsnet.api import load_model, with_passes
    from frsnet.models.edge_propagation import propagate_edges
    from frsnet.models.guided_median import guided_median
    from frsnet.models.local_search import local_search
    from frsnet.models.occlusion_fill import fill_occlusions
    from frsnet.models.passes import POSTPROCESSING

    lt, rt = motorcycle()
    model = load_model()
    steps = {name: getattr(model, name) for name in POSTPROCESSING}  # in the order FRSNet runs them
    run = with_passes(model, 2)

    def set_upto(n: int) -> None:
        for i, (name, module) in enumerate(steps.items()):
            setattr(model, name, module if i < n else None)

    def upto(n: int):
        def fn():
            set_upto(n)
            return run(lt, rt)
        return fn

    from frsnet.models.left_right import LeftRightCheck

    checked = LeftRightCheck(run)

    def lr():
        set_upto(len(steps))  # every step on (the default)
        return checked(lt, rt)

    labels = ["network alone", "+ edge propagation", "+ local search", "+ occlusion fill", "+ guided median (default)",
              "default + left-right check"]
    with torch.no_grad():
        times = interleaved([upto(n) for n in range(len(steps) + 1)] + [lr], args.repeats)
        g = torch.Generator().manual_seed(0)
        big = torch.rand(1, 1, 960, 1920, generator=g) * 100
        img = torch.rand(1, 3, 960, 1920, generator=g)
        alone = interleaved([lambda: propagate_edges(big, img, img), lambda: local_search(big, img, img),
                             lambda: fill_occlusions(big), lambda: guided_median(big, img)], max(1, args.repeats // 2))
    h, w = lt.shape[-2:]
    print(f"Motorcycle {w}x{h}, two passes, {args.threads} threads, medians of {args.repeats} (run in turn):")
    for label, t in zip(labels, times):
        print(f"  {label:28s} {t:.3f} s  {t / times[0]:.2f}x")
    print("each step alone on a random 1920x960 map (every pixel active: the worst case):")
    for label, t in zip(labels[1:5], alone):
        print(f"  {label[2:]:26s} {t:.3f} s")


if __name__ == "__main__":
    main()
