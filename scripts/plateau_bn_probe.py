"""Is the plateau at step 100 the weights or the BatchNorm statistics? (issue 12, learning efficiency)

Scores a training run's exported weights on its config's validation set as ``frsnet train`` does
(``frsnet.train.validation.validate``: eval mode, pooled EPE over the trainer's mask), first with the
running statistics the file holds (what val.csv reports), then after
:func:`frsnet.train.batchnorm.recalibrate_batchnorm` over ``--batches`` fresh *training* batches (a
plain mean instead of the last ~10 batches' exponential average; never the validation pairs), against
the per-image-median constant (``scripts/plateau_probe.py``).

    OMP_NUM_THREADS=1 python scripts/plateau_bn_probe.py --config configs/bundled_frsnet_aa.yaml \\
        --weights runs/p20_base/frsnet_aa_fast.safetensors --set model.name=frsnet_aa_fast --batches 25
"""
from __future__ import annotations

import argparse
import copy
import json

import torch
from torch.utils.data import DataLoader

from frsnet.registry import create_model
from frsnet.train.batchnorm import recalibrate_batchnorm
from frsnet.train.config import load_config
from frsnet.train.data import build_data
from frsnet.train.validation import validate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", nargs="*", default=[])
    ap.add_argument("--weights", action="append", required=True)
    ap.add_argument("--batches", type=int, default=25)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.set)
    val = DataLoader(build_data(cfg["val"], train=False), batch_size=int(cfg["val"]["batch_size"]))
    data = copy.deepcopy(cfg["data"])
    data["seed"] = int(data["seed"]) + 10_000  # fresh training pairs
    train = DataLoader(build_data(data, train=True), batch_size=int(cfg["train"]["batch_size"]))
    max_disp = cfg["loss"].get("max_disp")
    out = []
    for w in args.weights:
        model = create_model(cfg["model"]["name"], weights=w).eval()
        before = validate(model, val, torch.device("cpu"), None, max_disp)
        used = recalibrate_batchnorm(model, train, args.batches)
        after = validate(model, val, torch.device("cpu"), None, max_disp)
        row = {"weights": w, "epe_file_stats": before["epe"], "epe_recalibrated": after["epe"],
               "bad3_file_stats": before["bad3"], "bad3_recalibrated": after["bad3"], "batches": used}
        out.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
