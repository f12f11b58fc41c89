"""Which pixels should SGBM overrule? A hybrid gated by the network's own confidence (accuracy on devval).

For every devval pair: the default inference (``with_passes(net, 3)``, all final steps; with ``--lr-check``
the left-right check too) and its confidence cues (``WithConfidence``: the geometric mean of the
photometric, ZNCC, two-pass and left-right terms), then OpenCV SGBM 3-way (project defaults, holes
not filled) over the range the network's estimate needs (``eval.sgbm.range_for``; no ground truth).
Maps compared, pooled per family as ``scripts/devval_score.py`` (Middlebury bad-3, KITTI D1, ETH3D
bad-3, Middlebury 2001):

* ``net``: the network alone;
* ``hybrid``: SGBM's disparity wherever SGBM accepted the pixel (``--hybrid sgbm``'s rule);
* ``gated_T``: SGBM's disparity only where SGBM accepted the pixel, contradicts the network by more
  than 3 px, and the network's confidence is below ``T`` (T = 0.2, 1/e, 0.5, 1: 1 is every contradiction).

Validation only; the forms are fixed here, global, nothing per image. The network's outputs are
cached per pair (``--cache``), so a second run only re-scores.

    OMP_NUM_THREADS=1 python scripts/gated_hybrid_probe.py [--lr-check] --json out.json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

from frsnet.data.index import IndexDataset  # noqa: E402
from frsnet.eval.sgbm import SGBMMatcher, range_for  # noqa: E402

GATES = {"gated_0.2": 0.2, "gated_1/e": math.exp(-1), "gated_0.5": 0.5, "gated_1": 1.01}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lr-check", action="store_true")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--cache", default=None, help="default: runs/gated_hybrid/plain or .../lr")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cache = Path(args.cache or f"runs/gated_hybrid/{'lr' if args.lr_check else 'plain'}")
    cache.mkdir(parents=True, exist_ok=True)
    ds = IndexDataset("../shared/devval")
    net = None
    outputs = {}

    def load(item) -> dict:
        nonlocal net
        key = item["name"]
        if key in outputs:
            return outputs[key]
        path = cache / (key.replace("/", "__") + ".npz")
        if path.exists():
            z = np.load(path)
            d, conf = z["d"], z["conf"]
        else:
            if net is None:
                from frsnet.api import load_model, with_passes
                from frsnet.models.confidence import WithConfidence

                net = WithConfidence(with_passes(load_model("frsnet_aa_fast", args.weights), 3), lr_check=args.lr_check)
            with torch.inference_mode():
                dt, ct = net(item["left"][None], item["right"][None])
            d, conf = dt[0, 0].numpy(), ct[0, 0].numpy()
            np.savez_compressed(path, d=d, conf=conf)
        s, invalid = SGBMMatcher(max_disparity=range_for(float(d.max()), d.shape[1]), fill=False).compute(
            item["left"], item["right"])
        outputs[key] = {"d": d, "conf": conf, "s": s, "accepted": ~invalid}
        return outputs[key]

    def net_only(item):
        return load(item)["d"]

    def hybrid(item):
        o = load(item)
        return np.where(o["accepted"], o["s"], o["d"])

    def gated(t):
        def run(item):
            o = load(item)
            overrule = o["accepted"] & (np.abs(o["d"] - o["s"]) > 3.0) & (o["conf"] < t)
            return np.where(overrule, o["s"], o["d"])
        return run

    results = [score(net_only, ds, "net"), score(hybrid, ds, "hybrid")]
    results += [score(gated(t), ds, name) for name, t in GATES.items()]
    fams = ["Middlebury", "KITTI", "ETH3D", "map"]
    print(f"\n{'lr-check' if args.lr_check else 'default inference'}, weights {args.weights}\n")
    print("| map | " + " | ".join(f"{f} bad-3 / D1 %" for f in fams) + " |")
    print("|---|" + "---|" * len(fams))
    for r in results:
        cells = [f"{r['families'][f]['bad3']:.2f} / {r['families'][f]['d1']:.2f}" for f in fams]
        print(f"| {r['label']} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
