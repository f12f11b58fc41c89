"""Is the sub-pixel gap to SGBM on real pairs also there on the training distribution?

Scores weights (shipped two passes) and OpenCV SGBM 3-way (range: each pair's own bound) on fresh
synthetic pairs of the campaign's kind (photo mode, per-pair maximum disparity drawn from a range),
at a size of your choice: EPE, bad-1, bad-3 over all pixels (the generator's ground truth is dense),
and over the non-occluded ones. If the network is as precise as SGBM here but not on devval, the
gap is the domain; if it is imprecise here too, it is the model or its training.

    OMP_NUM_THREADS=1 python scripts/synthetic_precision.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --size 384 768 --count 12 --camera none --json scripts/results/session10/synthetic_precision.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.eval.metrics import ErrorCounts, error_counts
from frsnet.eval.predictors import NetworkPredictor, SGBMPredictor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", action="append", default=[], metavar="[LABEL=]PATH")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--size", type=int, nargs=2, default=[384, 768])
    ap.add_argument("--count", type=int, default=12)
    ap.add_argument("--seed", type=int, default=777001, help="data seed (none of the training seeds)")
    ap.add_argument("--max-disp", type=float, nargs=2, default=[8.0, 128.0])
    ap.add_argument("--camera", default="none")
    ap.add_argument("--mode", default="photo")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    import frsnet
    from frsnet.api import with_passes
    from frsnet.models.fuse import fuse_batchnorm

    ds = SyntheticStereoDataset(tuple(args.size), length=args.count, seed=args.seed, mode=args.mode,
                                max_disp=list(args.max_disp), photos="auto", camera=args.camera)
    # SGBM's range: the pair's own bound (items are named "synthetic/<seed>/<i>")
    methods = {"sgbm": SGBMPredictor(max_disparity=lambda item: ds.pair_max_disp(int(item["name"].rsplit("/", 1)[1])))}
    for spec in args.weights:
        label, path = spec.split("=", 1) if "=" in spec else (Path(spec).stem, spec)
        net = frsnet.create_model(args.model, weights=path).eval()
        fuse_batchnorm(net)
        methods[label] = NetworkPredictor(with_passes(net, 2, 2.0))
    totals = {m: [ErrorCounts(), ErrorCounts()] for m in methods}
    for i in range(len(ds)):
        item = ds[i]
        bound = ds.pair_max_disp(i)
        gt = item["disp"][0].numpy()
        valid, noc = item["valid"][0].numpy(), item["valid_noc"][0].numpy()
        for m, predict in methods.items():
            out = predict(item)
            totals[m][0] += error_counts(out, gt, valid)
            totals[m][1] += error_counts(out, gt, noc)
        print(f"pair {i + 1}/{len(ds)} (max {bound:.0f} px)", flush=True)
    rows = {}
    print(f"\n{args.count} pairs {args.size[0]}x{args.size[1]}, mode {args.mode}, camera {args.camera}, "
          f"max_disp {args.max_disp}\n\n| method | all: EPE / bad-1 / bad-3 | non-occluded: EPE / bad-1 / bad-3 |\n|---|---|---|")
    for m, (a, n) in totals.items():
        ma, mn = a.metrics(), n.metrics()
        rows[m] = {"all": ma, "noc": mn}
        print(f"| {m} | {ma['epe']:.2f} / {ma['bad1']:.1f} % / {ma['bad3']:.1f} % | "
              f"{mn['epe']:.2f} / {mn['bad1']:.1f} % / {mn['bad3']:.1f} % |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, "results": rows},
                                        indent=1, default=float))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
