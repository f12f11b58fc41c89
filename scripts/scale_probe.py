"""Where along the iCFR loop does a real pair's accuracy come from? Each scale's output, scored.

Runs the shipped two-pass inference on devval pairs, but with the full-size pass in training mode
(BatchNorm kept in eval: the statistics are the bundle's) so every intermediate prediction comes
back: the up-sampled half-size seed, ``head@12`` ... ``head@3``, ``refine@2``, ``refine@1``. Each is
up-sampled to full size (bilinear, values times its factor) and scored against the ground truth,
pooled per family. Validation only: nothing here trains or tunes.

    OMP_NUM_THREADS=1 python scripts/scale_probe.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --family Middlebury --limit 8
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from frsnet.data.index import IndexDataset
from frsnet.eval.metrics import ErrorCounts, error_counts

from devval_score import family


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default=None)
    ap.add_argument("--family", nargs="+", default=["Middlebury", "KITTI", "ETH3D"])
    ap.add_argument("--limit", type=int, default=0, help="pairs per family (0: all)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    import frsnet
    from frsnet.eval.predictors import resize_disparity
    from frsnet.models.passes import TwoPass
    from frsnet.train.batchnorm import freeze_batchnorm

    net = frsnet.create_model(args.model, weights=args.weights)
    freeze_batchnorm(net)  # train() below returns every prediction; BatchNorm keeps the bundle's statistics
    two = TwoPass(net.eval())
    ds = IndexDataset(args.root)
    counts: dict[str, dict[str, ErrorCounts]] = {}
    seen: dict[str, int] = {}
    for i in range(len(ds)):
        item = ds[i]
        fam = family(item["group"])
        if fam not in args.family or (args.limit and seen.get(fam, 0) >= args.limit):
            continue
        seen[fam] = seen.get(fam, 0) + 1
        left, right = item["left"][None], item["right"][None]  # (1, 3, H, W) in [0, 1]
        h, w = left.shape[-2:]
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        with torch.no_grad():
            seed = two.seed(left, right)
            preds = net.train()(left, right, init_disp=seed, init_scale=two.init_scale)
            net.eval()
        outs = [("seed (half pass)", seed)] + [(p.tag, resize_disparity(p.disp.float(), (h, w))) for p in preds]
        fc = counts.setdefault(fam, {})
        for tag, d in outs:
            fc.setdefault(tag, ErrorCounts())
            fc[tag] += error_counts(d[0, 0].numpy(), gt, valid)
        print(f"{item['name']} done", flush=True)
    result = {fam: {tag: c.metrics() for tag, c in fc.items()} for fam, fc in counts.items()}
    for fam, rows in result.items():
        print(f"\n{fam} ({seen[fam]} pairs)\n\n| output | EPE | bad-1 | bad-3 |\n|---|---|---|---|")
        for tag, m in rows.items():
            print(f"| {tag} | {m['epe']:.2f} | {m['bad1']:.1f} | {m['bad3']:.1f} |")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
