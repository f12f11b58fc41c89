"""Would a correlation prior start a fresh model off the plateau? (issue 12, learning efficiency)

A freshly initialised AAHead scores every hypothesis alike (its last 1×1 conv starts at zero weight,
bias −|d|: a zero residual), so the first output is the same everywhere. The alternative tested here:
let the first scores be the correlation itself. For a fresh ``frsnet_aa_fast`` (seed 0) on the first
``--batches`` validation batches of a config, in training mode (batch statistics; no running
statistics exist yet), the mean absolute error of each training-time output against the ground truth
area-averaged to its grid, in full-resolution px:

* each head's last conv set to ``alpha`` × identity (the aggregated correlation passed through), for
  several ``alpha`` (0 = the shipped init);
* the coarsest scale's raw extractor-feature correlation, normalised per pixel (cosine), soft-argmin at
  temperatures ``T`` (what a parameter-free prior would give).

    OMP_NUM_THREADS=1 python scripts/correlation_prior_probe.py --config configs/bundled_frsnet_aa.yaml \\
        --json scripts/results/plateau/session21_correlation_prior.json
"""
from __future__ import annotations

import argparse
import copy
import json

import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader

from frsnet.ops.cost_volume import correlation_volume
from frsnet.ops.regression import soft_argmin
from frsnet.registry import create_model
from frsnet.train.config import load_config
from frsnet.train.data import build_data, collate


def mae(disp: torch.Tensor, factor: int, gt: torch.Tensor) -> float:
    """Mean |disp · factor − area-averaged gt| in full-resolution px (disp: ``[B, 1, h, w]`` px of 1/factor)."""
    g = F.interpolate(gt[..., : disp.shape[-2] * factor, : disp.shape[-1] * factor], size=disp.shape[-2:],
                      mode="area")
    return float((disp * factor - g).abs().mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--batches", type=int, default=3)
    ap.add_argument("--alphas", type=float, nargs="+", default=[0.0, 1.0, 4.0, 16.0, 64.0])
    ap.add_argument("--temperatures", type=float, nargs="+", default=[1.0, 10.0, 100.0, 1000.0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(args.config, [f"model.name={args.model}"])
    val = DataLoader(build_data(cfg["val"], train=False), batch_size=4, collate_fn=collate)
    batches = [b for _, b in zip(range(args.batches), val)]
    torch.manual_seed(0)
    base = create_model(args.model)
    out = {"identity_prior": [], "raw_correlation": []}
    with torch.no_grad():
        for alpha in args.alphas:
            m = copy.deepcopy(base).train()
            for head in m.heads.values():
                for conv, d in zip(head.final, head.dims):
                    conv.weight.copy_(alpha * torch.eye(d).view(d, d, 1, 1))
            errs: dict[str, list[float]] = {}
            for b in batches:
                for p in m(b["left"], b["right"]):
                    if "/" not in p.tag:
                        errs.setdefault(p.tag, []).append(mae(p.disp, p.factor, b["disp"]))
            row = {"alpha": alpha, **{k: sum(v) / len(v) for k, v in errs.items()}}
            out["identity_prior"].append(row)
            print(json.dumps(row), flush=True)
        m = copy.deepcopy(base).train()
        s = m.scales[0]
        for temp in args.temperatures:
            es = []
            for b in batches:
                left, right = m._prepare(b["left"], b["right"])
                feats = m.extractor(torch.cat([m._pad(left), m._pad(right)]))[s]
                fl, fr = feats.chunk(2)
                vol = correlation_volume(fl, fr, m.heads[str(s)].num_disp, True)
                norm = fl.pow(2).mean(1, keepdim=True).sqrt() * fr.pow(2).mean(1, keepdim=True).sqrt() + 1e-6
                es.append(mae(soft_argmin(temp * vol / norm, True), s, b["disp"]))
            row = {"scale": s, "temperature": temp, "mae": sum(es) / len(es)}
            out["raw_correlation"].append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
