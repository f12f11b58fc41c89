"""Probe candidate propagation at full resolution, on the images, after the network (devval two passes).

The network's final map blurs depth edges over several pixels (docs/model-card.md: the gap to SGBM sits
within ~20 px of depth edges). This wraps two-pass inference with
:func:`frsnet.models.edge_propagation.propagate_edges` on the full-resolution map with the settings given
(where a dilated ``k × k`` window leaves its least-squares plane by more than ``tau`` px, a pixel takes the
window value, or keeps its own, whose ZNCC-like match of the images is best), to compare settings:

    python scripts/fullres_propagation_probe.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --k 5 --dilation 3 --tau 1.5 --box 7 --json out.json

Validation only: one setting for all pairs, nothing tuned per image.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

import frsnet  # noqa: E402
from frsnet.api import with_passes  # noqa: E402
from frsnet.data.index import IndexDataset  # noqa: E402
from frsnet.eval.evaluate import NetworkPredictor  # noqa: E402
from frsnet.models.fuse import fuse_batchnorm  # noqa: E402
from frsnet.models.edge_propagation import propagate_edges  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", required=True)
    ap.add_argument("--k", type=int, default=5)
    ap.add_argument("--dilation", type=int, default=3)
    ap.add_argument("--tau", type=float, default=1.5)
    ap.add_argument("--box", type=int, default=7)
    ap.add_argument("--radius", type=int, default=3)
    ap.add_argument("--eps", type=float, default=0.005)
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--override", action="append", default=[], metavar="KEY=JSON")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    overrides = {k: json.loads(v) for k, v in (o.split("=", 1) for o in args.override)}
    net = frsnet.create_model(args.model, weights=args.weights, **overrides).eval()
    fuse_batchnorm(net)
    base = with_passes(net, 2, 2.0)

    def run(left, right):
        d = base(left, right).float()
        return propagate_edges(d, left.float(), right.float(), args.k, args.dilation, args.tau, args.box,
                               args.radius, args.eps, args.iters)

    ds = IndexDataset(args.root)
    label = f"fullres k{args.k} dil{args.dilation} tau{args.tau} box{args.box} r{args.radius} eps{args.eps} it{args.iters}"
    with torch.no_grad():
        res = score(NetworkPredictor(run), ds, label)
    fams = ["Middlebury", "KITTI", "ETH3D", "map"]
    print(label, " | ".join(f"{f} {res['families'][f]['bad3']:.2f}/{res['families'][f]['d1']:.2f}"
                            for f in fams if f in res["families"]), f"{res['seconds']:.0f} s")
    if args.json:
        args.json.write_text(json.dumps([res], indent=1, default=float))


if __name__ == "__main__":
    main()
