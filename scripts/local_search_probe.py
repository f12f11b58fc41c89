"""Probe a local ZNCC search around the network's map on cached devval maps (sub-pixel precision).

The network is sure of the region but imprecise (devval Middlebury bad-1 31 % against SGBM's 22 %
at a lower EPE). This probe asks whether a classical local search fixes that: for every pixel the
right image is warped by ``d + k`` for offsets ``k`` in ``[−R, R]`` (step ``S``), grey patches of
``W × W`` are compared by ZNCC, the best offset wins (with a parabola through its neighbours for the
sub-step) where it beats the network's own offset by ``M`` in correlation. Run on the cache of
``scripts/final_steps_probe.py`` (edge propagation on, fill and median off); the variant decides
where the search sits among the shipped final steps.

    OMP_NUM_THREADS=1 python scripts/local_search_probe.py --cache runs/probe_cache/r21 \\
        --variants default pre:3:0.5:7:0.05 post:1:0.25:7:0.02 --json out.json

Variants: ``default`` the shipped fill + median; ``pre:R:S:W:M`` the search before the fill and the
median; ``post:R:S:W:M`` after them; ``both:...`` before, and again after; ``twice:...`` search and median, twice; optional ``:P`` (a
penalty of ``P`` correlation per px of offset) and ``:c`` (ZNCC per colour channel, averaged). One setting for every pair:
validation only, nothing per image.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

from frsnet.data.index import IndexDataset  # noqa: E402
from frsnet.ops.warp import warp  # noqa: E402


def _box(x: torch.Tensor, w: int) -> torch.Tensor:
    return F.avg_pool2d(F.pad(x, (w // 2,) * 4, mode="replicate"), w, stride=1)


def local_search(left, right, disp, radius: float, step: float, window: int, margin: float, penalty: float = 0.0,
                 colour: bool = False, eps: float = 1e-4):
    """``disp (1, 1, H, W)`` px → the searched map (same shape); images ``(1, 3, H, W)`` in [0, 1].

    ``penalty``: correlation subtracted per px of offset; ``colour``: ZNCC per channel, averaged.
    """
    a = left if colour else left.mean(dim=1, keepdim=True)
    b = right if colour else right.mean(dim=1, keepdim=True)
    ma = _box(a, window)
    va = (_box(a * a, window) - ma * ma).clamp(min=0)
    n = int(round(radius / step))
    offsets = torch.arange(-n, n + 1, dtype=torch.float32) * step
    scores = []
    for k in offsets:
        bw, _ = warp(b, disp + k)
        mb = _box(bw, window)
        vb = (_box(bw * bw, window) - mb * mb).clamp(min=0)
        cov = _box(a * bw, window) - ma * mb
        z = (cov / (va * vb).sqrt().clamp(min=eps)).clamp(-1, 1).mean(dim=1, keepdim=True)
        scores.append(z - penalty * abs(float(k)))
    s = torch.cat(scores, dim=1)  # (1, K, H, W)
    best = s.argmax(dim=1, keepdim=True)
    top = s.gather(1, best)
    lo = s.gather(1, (best - 1).clamp(min=0))
    hi = s.gather(1, (best + 1).clamp(max=2 * n))
    denom = lo - 2 * top + hi
    inner = (best > 0) & (best < 2 * n) & (denom < -1e-6)
    delta = torch.where(inner, 0.5 * (lo - hi) / denom.clamp(max=-1e-6), torch.zeros_like(top)).clamp(-0.5, 0.5)
    new = disp + offsets[best] + delta * step
    centre = s[:, n:n + 1]
    accept = (best == n) | (top - centre > margin)
    return torch.where(accept, new, disp)


def variant(name: str):
    from frsnet.models.guided_median import guided_median
    from frsnet.models.occlusion_fill import fill_occlusions

    where, *rest = name.split(":")
    if where != "default":
        radius, step, window, margin = float(rest[0]), float(rest[1]), int(rest[2]), float(rest[3])
        penalty = float(rest[4]) if len(rest) > 4 else 0.0
        colour = len(rest) > 5 and rest[5] == "c"

    def run(maps: dict, item: dict) -> np.ndarray:
        left, right = item["left"][None].float(), item["right"][None].float()
        disp = torch.from_numpy(maps["disp"])[None, None].float()
        if where in ("pre", "both"):
            disp = local_search(left, right, disp, radius, step, window, margin, penalty, colour)
        disp = guided_median(fill_occlusions(disp), left)
        if where in ("post", "both"):
            disp = local_search(left, right, disp, radius, step, window, margin, penalty, colour)
        if where == "twice":
            disp = guided_median(local_search(left, right, disp, radius, step, window, margin, penalty, colour), left)
        return disp[0, 0].numpy()

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--cache", type=Path, required=True, help="folder of scripts/final_steps_probe.py's maps")
    ap.add_argument("--variants", nargs="+", default=["default"])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = IndexDataset(args.root)
    results = []
    for name in args.variants:
        run = variant(name)

        def predict(item, run=run):
            return run(dict(np.load(args.cache / f"{item['name'].replace('/', '_')}.npz")), item)

        res = score(predict, ds, name)
        results.append(res)
        f = res["families"]
        print(f"| {name} | {f['Middlebury']['bad3']:.2f} | {f['KITTI']['d1']:.2f} | {f['ETH3D']['bad3']:.2f} | "
              f"{f['map']['bad3']:.2f} | {f['Middlebury']['bad1']:.1f} | {f['Middlebury']['bad2']:.1f} | "
              f"{res['seconds']:.0f} s |", flush=True)
        if args.json:
            args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
