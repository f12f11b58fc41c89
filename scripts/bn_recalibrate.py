"""Re-estimate a weights file's BatchNorm statistics over many batches of its training distribution.

    OMP_NUM_THREADS=1 python scripts/bn_recalibrate.py --config configs/campaign_frsnet_aa_fast.yaml \\
        --weights runs/campaign_r5/frsnet_aa_fast_step0000500.safetensors --batches 100 -o out.safetensors

The batches come from the config's ``data:`` section with a fresh seed (``--data-seed``, default the
config's + 10,000) at its batch size; a fraction ``seeding.prob`` of them starts at the seeded scale from
a corrupted ground truth, exactly as in training (``frsnet.train.seeding``). Only the running means and
variances change (``frsnet.train.batchnorm``); the output keeps the input's metadata and adds
``bn_recalibrated``. Never run it on validation pairs: it is a pass over training data.
"""
from __future__ import annotations

import argparse
import copy
import time

import torch
from torch.utils.data import DataLoader

from frsnet.models.passes import resolve_init_scale
from frsnet.registry import create_model
from frsnet.train.batchnorm import recalibrate_batchnorm
from frsnet.train.config import load_config
from frsnet.train.data import build_data, collate
from frsnet.train.seeding import corrupt_seed, seeded_draw
from frsnet.weights_io import read_metadata, save_weights


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="the training config whose data the batches follow")
    ap.add_argument("--weights", required=True, help="input .safetensors")
    ap.add_argument("--batches", type=int, default=100, help="batches to average over (default 100)")
    ap.add_argument("--data-seed", type=int, default=None, help="synthetic seed (default: config's + 10000)")
    ap.add_argument("--seed-prob", type=float, default=None, help="seeded fraction (default: seeding.prob)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides, e.g. data.mode=photo")
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)

    cfg = load_config(args.config, args.set)
    meta = read_metadata(args.weights)
    model = create_model(meta.get("model") or cfg["model"]["name"], weights=args.weights)
    d = copy.deepcopy(cfg["data"])
    d["seed"] = int(d.get("seed") or 0) + 10_000 if args.data_seed is None else args.data_seed
    data = build_data(d, train=True)
    g = torch.Generator().manual_seed(d["seed"])
    loader = DataLoader(data, batch_size=int(cfg["train"]["batch_size"]), shuffle=True, generator=g,
                        collate_fn=collate, drop_last=True)
    seeding = dict(cfg["seeding"])
    prob = float(seeding.pop("prob")) if args.seed_prob is None else args.seed_prob
    scale = resolve_init_scale(model, seeding.pop("init_scale"), 1)
    max_disp = float(cfg["loss"]["max_disp"] or model.max_disparity)
    n_seeded = 0

    def forward(net, batch, i):
        nonlocal n_seeded
        gen = seeded_draw(d["seed"], i, prob)
        if gen is None:
            return net(batch["left"], batch["right"])
        n_seeded += 1
        init = corrupt_seed(batch["disp"], batch["valid"], gen, max_disp, **seeding)
        return net(batch["left"], batch["right"], init_disp=init, init_scale=scale)

    t0 = time.perf_counter()
    used = recalibrate_batchnorm(model, loader, args.batches, forward=forward)
    meta["bn_recalibrated"] = {"batches": used, "batch_size": int(cfg["train"]["batch_size"]),
                               "seeded_batches": n_seeded, "data": {k: d.get(k) for k in
                                                                    ("name", "size", "mode", "seed", "max_disp")},
                               "from": str(args.weights), "overrides": args.set}
    save_weights(model, args.output, metadata=meta)
    print(f"{args.output}: BatchNorm statistics over {used} batches ({n_seeded} seeded) in "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
