"""Which stage smears depth edges? Seed the iCFR loop with the ground truth at scale s and see what is left.

For every Middlebury 2005/06 half-size scene of ../shared/devval, the left ground truth (holes filled
along each row from the background neighbour, as SGBM's maps are) seeds ``model(left, right, init_disp=gt, init_scale=s)``:
the heads coarser than ``s`` are skipped, the heads at ``s`` and finer and the refinement run on top
of a perfect prior. The maps are written as ``frsnet evaluate --save-predictions`` does, so
scripts/gap_by_region.py scores them by distance to the nearest depth edge: if a perfect seed at 1/3
comes out as bad near edges as the unseeded map, the 1/3 head and the refinement smear it; if it stays
sharp, the coarse scales are to blame. Validation only: the ground truth is used as an oracle input to
locate the error, never to train or tune.

    OMP_NUM_THREADS=1 python scripts/seed_gt_probe.py --scales 12 6 3 -o runs/eval/seedgt
    python scripts/gap_by_region.py --run net=runs/eval/bundle --run gt@3=runs/eval/seedgt_s3 ...
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch

import frsnet
from frsnet.data.index import IndexDataset
from frsnet.eval.sgbm import fill_invalid_background
from frsnet.io.pfm import write_pfm

SOURCE = "opencp_middlebury2005_2006_half"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/devval"))
    ap.add_argument("--weights", default="default", help="'default' (bundled frsnet_aa_fast) or a .safetensors file")
    ap.add_argument("--scales", type=int, nargs="+", default=[12, 6, 3])
    ap.add_argument("-o", "--out", type=Path, required=True, help="prefix: writes OUT_s<scale>/predictions/")
    args = ap.parse_args()
    model = frsnet.create_model("frsnet_aa_fast" if args.weights == "default" else None, weights=args.weights).eval()
    ds = IndexDataset(args.root)
    for s in args.scales:
        (Path(f"{args.out}_s{s}") / "predictions").mkdir(parents=True, exist_ok=True)
    for i, entry in enumerate(ds.samples):
        if not entry.name.startswith(SOURCE + "/"):
            continue
        item = ds[i]
        seed = torch.from_numpy(fill_invalid_background(item["disp"][0].numpy(), ~item["valid"][0].numpy()))[None, None]
        left, right = item["left"][None], item["right"][None]
        for s in args.scales:
            with torch.no_grad():
                pred = model(left, right, init_disp=seed, init_scale=s)[0, 0].numpy()
            # the file name scripts/gap_by_region.py reads (frsnet evaluate --save-predictions)
            write_pfm(str(Path(f"{args.out}_s{s}") / "predictions" / f"{entry.name.replace('/', '_')}_disp.pfm"), pred)
        print(entry.name, flush=True)


if __name__ == "__main__":
    main()
