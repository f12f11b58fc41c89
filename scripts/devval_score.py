"""Score weights on the real validation pairs (``../shared/devval``), SGBM in the same run.

Every method sees every pair of the manifest; figures are pooled over valid pixels per family
(Middlebury = the 2005/2006 half-size scenes, KITTI = 2012 + 2015, ETH3D; Middlebury 2001 "map" is
reported on its own) and binned by ground-truth disparity. Prints a Markdown table; ``--json`` keeps
everything, per pair included. Validation only: nothing here trains or tunes per image.

    OMP_NUM_THREADS=1 python scripts/devval_score.py --sgbm \\
        --weights round1=../shared/warmstart/frsnet_aa_fast.safetensors \\
        --weights r2=runs/campaign_r2b/frsnet_aa_fast.safetensors --variants p1 p2 sgbm6 --json out.json

Variants: ``p1`` one pass; ``p2`` two passes (half-resolution seed at the second-coarsest scale),
``p3`` three (two passes at half size seed the full-size pass: :class:`frsnet.models.passes.ThreePass`), ``pauto`` two passes or one, as
the half-size pass decides (:class:`frsnet.models.passes.AutoPasses`),
``p2s6`` the same seeded at scale 6; ``p2xF`` two passes on inputs up-sampled by F (e.g. ``p2x1.5``:
does sub-pixel precision scale with resolution?), the map brought back by :func:`resize_disparity`; ``pfitT`` two passes, then again on inputs up-sampled
by ``min(2, T / d99)`` when that exceeds 1.1 (``d99``: the first map's 99th percentile, px), so the
pair's range fills the trained one; ``p2v`` the mean of two passes on the pair and on
the pair flipped upside down (rows stay epipolar lines); ``sgbmN`` the network corrects the SGBM map (same per-pair
range as the SGBM row) from scale N.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from frsnet.data.index import IndexDataset
from frsnet.eval.evaluate import NetworkPredictor, SGBMPredictor, gt_max_disparity
from frsnet.eval.metrics import ErrorCounts, error_counts

BINS = (0, 16, 32, 64, 96, 128, math.inf)
FAMILIES = {"Middlebury 2005/2006 half": "Middlebury", "KITTI 2015 training": "KITTI",
            "KITTI 2012 training": "KITTI", "ETH3D two-view training": "ETH3D", "Middlebury 2001": "map"}


def family(group: str) -> str:
    return FAMILIES.get(group, group)


def score(predict, ds: IndexDataset, label: str) -> dict:
    fam: dict[str, ErrorCounts] = {}
    bins: dict[str, ErrorCounts] = {}
    rows = []
    t0 = time.perf_counter()
    for i in range(len(ds)):
        item = ds[i]
        pred = predict(item)
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        c = error_counts(pred, gt, valid)
        f = family(item["group"])
        fam.setdefault(f, ErrorCounts())
        fam[f] += c
        for lo, hi in zip(BINS[:-1], BINS[1:]):
            m = valid & (gt >= lo) & (gt < hi)
            if m.any():
                key = f"{lo}-{hi}"
                bins.setdefault(key, ErrorCounts())
                bins[key] += error_counts(pred, gt, m)
        rows.append({"name": item["name"], "family": f, **c.metrics()})
    return {"label": label, "seconds": time.perf_counter() - t0,
            "families": {k: {**v.metrics(), "pixels": v.n} for k, v in fam.items()},
            "bins": {k: {**v.metrics(), "pixels": v.n} for k, v in bins.items()}, "pairs": rows}


def _sgbm_seeded(net, sgbm, init_scale: int):
    """item -> (H, W) px: the network started from SGBM's map (per-pair GT range) at ``init_scale``."""

    def predict(item: dict) -> np.ndarray:
        seed = torch.from_numpy(sgbm(item))[None, None]
        with torch.inference_mode():
            out = net(item["left"][None], item["right"][None], init_disp=seed.clamp(min=0), init_scale=init_scale)
        return out[0, 0].numpy()

    return predict


def _upscaled(net, factor: float):
    """Run ``net`` on inputs up-sampled by ``factor`` (bilinear); (B, 1, H, W) px at the input's width."""
    from frsnet.eval.predictors import resize_disparity, resize_images

    def run(left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        h, w = left.shape[-2:]
        size = (round(h * factor), round(w * factor))
        return resize_disparity(net(resize_images(left, size), resize_images(right, size)).float(), (h, w))

    return run


def _vflip_mean(net):
    """Mean of ``net`` on the pair and on the pair flipped vertically (flipped back): (B, 1, H, W) px."""

    def run(left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        a = net(left, right).float()
        b = net(left.flip(-2), right.flip(-2)).float().flip(-2)
        return 0.5 * (a + b)

    return run


def _fit_range(net, target: float, max_factor: float = 2.0):
    """Two passes; if the map's 99th percentile ``d99`` is small, again at ``min(max_factor, target/d99)``×."""

    def run(left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        d = net(left, right).float()
        d99 = float(torch.quantile(d.flatten()[::7], 0.99))
        f = min(max_factor, target / max(d99, 1.0))
        return _upscaled(net, f)(left, right) if f > 1.1 else d

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", action="append", default=[], metavar="LABEL=PATH")
    ap.add_argument("--variants", nargs="+", default=["p1"])
    ap.add_argument("--sgbm", action="store_true", help="also OpenCV SGBM 3-way, range from each pair's GT")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--override", action="append", default=[], metavar="KEY=JSON",
                    help="a model keyword for create_model, e.g. propagate=[6,3] (repeatable)")
    ap.add_argument("--edges", action="store_true",
                    help="finish with the edge propagation (frsnet/models/edge_propagation.py), as frsnet predict does")
    ap.add_argument("--search", action="store_true",
                    help="then the local search (frsnet/models/local_search.py), as frsnet predict does")
    ap.add_argument("--occlusions", action="store_true",
                    help="then the occlusion fill (frsnet/models/occlusion_fill.py), as frsnet predict does")
    ap.add_argument("--median", action="store_true",
                    help="then the guided median (frsnet/models/guided_median.py), as frsnet predict does")
    ap.add_argument("--lr-check", action="store_true",
                    help="the left-right check around each variant (frsnet/models/left_right.py), as frsnet predict --lr-check")
    ap.add_argument("--median-option", action="append", default=[], metavar="KEY=JSON",
                    help="a GuidedMedian keyword, e.g. radius=5 (repeatable)")
    ap.add_argument("--precision", choices=["fp32", "bf16", "bf16-native"], default="fp32",
                    help="bf16: autocast; bf16-native: weights and activations in bf16 (frsnet/models/lowp.py)")
    args = ap.parse_args()
    overrides = {k: json.loads(v) for k, v in (o.split("=", 1) for o in args.override)}
    torch.set_num_threads(1)
    import frsnet
    from frsnet.api import set_final_steps, with_passes
    from frsnet.models.fuse import fuse_batchnorm

    ds = IndexDataset(args.root)
    results = []
    sgbm = SGBMPredictor(max_disparity=gt_max_disparity)  # the SGBM row and the sgbmN seeds alike
    if args.sgbm:
        results.append(score(sgbm, ds, "sgbm"))
        print(f"sgbm done ({results[-1]['seconds']:.0f} s)", flush=True)
    for spec in args.weights:
        label, path = spec.split("=", 1)
        net = frsnet.create_model(args.model, weights=path, **overrides).eval()
        fuse_batchnorm(net)
        set_final_steps(net, args.edges, args.occlusions, args.median,
                        {k: json.loads(v) for k, v in (o.split("=", 1) for o in args.median_option)}, search=args.search)
        from frsnet.api import as_precision

        net = as_precision(net, args.precision)  # as frsnet predict: bf16 channels_last, bf16-native converted
        amp = torch.bfloat16 if args.precision == "bf16" else None
        for var in args.variants:
            if var == "p1":
                predict = NetworkPredictor(net, dtype=amp)
            elif var == "pauto":
                predict = NetworkPredictor(with_passes(net, "auto"), dtype=amp)
            elif var == "p3":
                predict = NetworkPredictor(with_passes(net, 3), dtype=amp)
            elif var.startswith("pfit"):
                predict = NetworkPredictor(_fit_range(with_passes(net, 2, 2.0), float(var[4:])), dtype=amp)
            elif var == "p2v":
                predict = NetworkPredictor(_vflip_mean(with_passes(net, 2, 2.0)), dtype=amp)
            elif var.startswith("p2x"):
                predict = NetworkPredictor(_upscaled(with_passes(net, 2, 2.0), float(var[3:])), dtype=amp)
            elif var.startswith("p2"):
                predict = NetworkPredictor(with_passes(net, 2, 2.0, int(var[3:]) if "s" in var else None), dtype=amp)
            elif var.startswith("sgbm"):
                predict = _sgbm_seeded(net, sgbm, int(var[4:]))
            else:
                raise SystemExit(f"unknown variant {var!r}")
            if args.lr_check:
                from frsnet.models.left_right import LeftRightCheck

                if not isinstance(predict, NetworkPredictor):
                    raise SystemExit(f"--lr-check wraps a network variant, not {var!r}")
                predict.net = LeftRightCheck(predict.net)
            prec = "" if args.precision == "fp32" else f", {args.precision}"
            res = score(predict, ds, f"{label} ({var}{', lr' if args.lr_check else ''}{prec})")
            res["weights"] = path
            results.append(res)
            print(f"{res['label']} done ({res['seconds']:.0f} s)", flush=True)
    fams = ["Middlebury", "KITTI", "ETH3D", "map"]
    print("\n| method | " + " | ".join(f"{f} EPE / bad-3 / D1" for f in fams) + " | s |")
    print("|---|" + "---|" * (len(fams) + 1))
    for r in results:
        cells = []
        for f in fams:
            m = r["families"].get(f)
            cells.append("–" if m is None else f"{m['epe']:.2f} / {m['bad3']:.1f} % / {m['d1']:.1f} %")
        print(f"| {r['label']} | " + " | ".join(cells) + f" | {r['seconds']:.0f} |")
    keys = [f"{lo}-{hi}" for lo, hi in zip(BINS[:-1], BINS[1:])]
    print("\nbad-3 (%) by ground-truth disparity (px), all families pooled:\n")
    print("| method | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for r in results:
        print(f"| {r['label']} | " + " | ".join(
            f"{r['bins'][k]['bad3']:.1f}" if k in r["bins"] else "–" for k in keys) + " |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
