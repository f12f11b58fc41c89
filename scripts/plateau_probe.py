"""Plateau probe (issue 12): when does a training run's validation beat "each image's median disparity"?

A freshly initialised stereo network first learns to output a constant per image (the *plateau*) and
only later starts matching. This script computes, on the validation set of a training config, the
EPE of the two constant predictors (each image's median ground-truth disparity; the median over the
whole set), pooled over pixels with the trainer's valid mask exactly as ``frsnet train`` validates,
and, given runs, the first validation step whose EPE is below the per-image-median baseline.

    python scripts/plateau_probe.py --config configs/bundled_frsnet_aa.yaml \
        --run runs/plateau_a --run runs/plateau_b --json scripts/results/plateau/probe.json
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import torch

from frsnet.eval.metrics import MetricAccumulator
from frsnet.train.config import load_config
from frsnet.train.data import build_data
from frsnet.train.loss import valid_mask


def constant_baselines(val_section: dict, max_disp: float | None) -> dict:
    """Pooled EPE / >1px / >3px of the per-image-median and global-median constant predictions.

    ``val_section``: a config's ``val`` mapping (``build_data(..., train=False)``); ``max_disp``: the
    loss / validation cap (``None``: no upper cap), in full-resolution px.
    """
    ds = build_data(val_section, train=False)
    items = [ds[i] for i in range(len(ds))]
    masks = [valid_mask(it["disp"][None], it["valid"][None], max_disp)[0, 0] for it in items]
    gts = [it["disp"][0] for it in items]
    every = torch.cat([g[m] for g, m in zip(gts, masks)])
    global_median = float(every.median())
    out = {}
    for name, const in (("per_image_median", [float(g[m].median()) for g, m in zip(gts, masks)]),
                        ("global_median", [global_median] * len(gts))):
        acc = MetricAccumulator()
        for i, (g, m, c) in enumerate(zip(gts, masks, const)):
            acc.add(str(i), torch.full_like(g, c), g, m)
        p = acc.pooled("all")
        out[name] = {"epe": p["epe"], "bad1": p["bad1"], "bad3": p["bad3"]}
    out["n_pairs"] = len(items)
    return out


def read_run(run: Path, baseline_epe: float) -> dict:
    """A run's validation rows and the first step below ``baseline_epe`` (None: never)."""
    with open(run / "val.csv", newline="") as f:
        rows = [{"step": int(r["step"]), "epe": float(r["epe"]), "bad3": float(r["bad3"])} for r in csv.DictReader(f)]
    first = next((r["step"] for r in rows if r["epe"] < baseline_epe), None)
    return {"run": str(run), "rows": rows, "first_step_below_baseline": first}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="the training config whose val: section is scored")
    ap.add_argument("--set", nargs="*", default=[], help="config overrides (key=value), as frsnet train takes")
    ap.add_argument("--max-disp", type=float, default=None,
                    help="validation cap in px (default: loss.max_disp, else none; the trainer uses the "
                         "model's max_disparity, which no synthetic set here reaches)")
    ap.add_argument("--run", action="append", default=[], type=Path, help="a training run folder (val.csv)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.set)
    cap = args.max_disp if args.max_disp is not None else cfg["loss"]["max_disp"]
    base = constant_baselines(cfg["val"], cap)
    print(f"validation set: {base['n_pairs']} pairs; per-image median EPE {base['per_image_median']['epe']:.2f} px, "
          f"global median {base['global_median']['epe']:.2f} px")
    runs = [read_run(r, base["per_image_median"]["epe"]) for r in args.run]
    for r in runs:
        steps = ", ".join(f"{x['step']}: {x['epe']:.2f}" for x in r["rows"])
        print(f"{r['run']}: EPE by step {steps}; first below the per-image median: {r['first_step_below_baseline']}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"config": args.config, "overrides": args.set, "baselines": base,
                                               "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
