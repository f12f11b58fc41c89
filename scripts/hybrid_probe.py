"""SGBM (each pair's ground-truth range), the network (two passes) and per-pixel fusions of the two, on devval.

    OMP_NUM_THREADS=1 python scripts/hybrid_probe.py --json scripts/results/hybrid/gt_range_fusion.json

Rows: ``sgbm`` (background-filled, as the campaign's yardstick), ``p2`` (the network alone),
``fused`` (SGBM where SGBM kept the pixel, the network elsewhere: what ``--hybrid sgbm`` does) and
``fused_min`` (the same, but rejected pixels take the smaller of the network's value and SGBM's
background fill). Validation only: nothing is tuned per image.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from devval_score import score
from frsnet.api import set_final_steps, with_passes
from frsnet.data.index import IndexDataset
from frsnet.eval.evaluate import NetworkPredictor, SGBMPredictor, gt_max_disparity
from frsnet.models.fuse import fuse_batchnorm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--edges", action="store_true",
                    help="the network's map with the final edge propagation, as frsnet predict runs it")
    ap.add_argument("--occlusions", action="store_true", help="and then the occlusion fill, likewise")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import frsnet

    net = frsnet.create_model(args.model, weights=args.weights).eval()
    fuse_batchnorm(net)
    set_final_steps(net, args.edges, args.occlusions, median=False, search=False)
    p2 = NetworkPredictor(with_passes(net, 2))
    sg = SGBMPredictor(max_disparity=gt_max_disparity, confidence=True)
    cache: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def both(item):
        if item["name"] not in cache:
            s = sg(item)
            cache[item["name"]] = (s, sg.last_confidence > 0.5, p2(item))
        return cache[item["name"]]

    rows = {"sgbm": lambda it: both(it)[0], "p2": lambda it: both(it)[2],
            "fused": lambda it: np.where(both(it)[1], both(it)[0], both(it)[2]),
            "fused_min": lambda it: np.where(both(it)[1], both(it)[0], np.minimum(both(it)[0], both(it)[2]))}
    ds = IndexDataset(args.root)
    out = []
    for label, predict in rows.items():
        r = score(predict, ds, label)
        out.append(r)
        print(label, {k: f"bad-3 {v['bad3']:.1f} % / D1 {v['d1']:.1f} %" for k, v in r["families"].items()}, flush=True)
    kept = np.mean([float(v[1].mean()) for v in cache.values()])
    print(f"SGBM keeps {100 * kept:.1f} % of the pixels (mean over pairs)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
