"""Figures and numbers for docs/model-card.md, all measured in one run.

    PYTHONPATH=src python scripts/model_card.py --weights frsnet_aa=PATH [--weights frsnet_aa_fast=PATH] \
        --runs runs/bundled_frsnet_aa [--runs ...] -o docs/img --json docs/img/model_card.json

1. Training curves (loss, train EPE, validation EPE vs step) from each run's train.csv / val.csv.
2. Held-out synthetic set: 48 pairs 192×384 (mixed mode, max 64 px) from a seed range that neither
   training (seed 0) nor validation (seed 100000) draws: every model and OpenCV SGBM.
3. Middlebury 2014 Motorcycle (scikit-image's copy): every model and SGBM through `frsnet evaluate`.
4. A picture of the Motorcycle result (left, GT, ours, SGBM, error maps) for the failure-mode notes.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import torch

HELD_OUT_SEED = 777000


def _read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path) as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def training_curves(runs: list[Path], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for run in runs:
        train, val = _read_csv(run / "train.csv"), _read_csv(run / "val.csv")
        label = run.name
        if train:
            steps = [r["step"] for r in train]
            axes[0].plot(steps, [r["loss"] for r in train], label=f"{label} loss", alpha=0.8)
            axes[1].plot(steps, [r["epe"] for r in train], label=f"{label} train EPE", alpha=0.5)
        if val:
            axes[1].plot([r["step"] for r in val], [r["epe"] for r in val], "o-", label=f"{label} val EPE")
    axes[0].set(xlabel="step", ylabel="weighted multi-scale loss", title="training loss")
    axes[1].set(xlabel="step", ylabel="EPE (px)", title="end-point error (synthetic)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def held_out_synthetic(models: dict, n: int = 48) -> dict:
    from frsnet.data.synthetic import SyntheticStereoDataset
    from frsnet.eval.evaluate import NetworkPredictor, SGBMPredictor, evaluate

    ds = SyntheticStereoDataset(size=(192, 384), length=n, seed=HELD_OUT_SEED, mode="mixed", max_disp=64)
    results = {}
    predictors = {name: NetworkPredictor(m, "cpu") for name, m in models.items()}
    predictors["sgbm"] = SGBMPredictor(max_disparity=64)
    for name, pred in predictors.items():
        acc, _ = evaluate(ds, pred, progress=False)
        results[name] = {"pooled": acc.pooled("all"), "per_image": acc.per_image_mean("all")}
        print(f"held-out synthetic  {name:16s} {results[name]['pooled']}", flush=True)
    return results


def motorcycle(weights: dict, out_dir: Path) -> dict:
    from frsnet.cli.main import main as cli

    results = {}
    runs = {name: ["--model", name, "--weights", str(path)] for name, path in weights.items()}
    runs["sgbm"] = ["--method", "sgbm"]
    for name, extra in runs.items():
        d = out_dir / f"motorcycle_{name}"
        rc = cli(["evaluate", "--dataset", "motorcycle", "-o", str(d), "--save-predictions", "--quiet", *extra])
        if rc != 0:
            raise SystemExit(f"frsnet evaluate failed for {name} (exit {rc})")
        summary = json.loads((d / "summary.json").read_text())
        results[name] = summary
    return results


def motorcycle_picture(weights: dict, eval_dir: Path, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from frsnet.data.datasets import MotorcycleDataset
    from frsnet.eval.errormap import error_image
    from frsnet.io.colormap import colorize
    from frsnet.io.pfm import read_pfm

    item = MotorcycleDataset()[0]
    gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
    vmax = float(gt[valid].max())
    panels = [("left image", item["left"].permute(1, 2, 0).numpy()), ("ground truth", colorize(np.where(valid, gt, 0), vmax)[0])]
    for name in [*weights, "sgbm"]:
        files = sorted((eval_dir / f"motorcycle_{name}").rglob("*.pfm"))
        if not files:
            continue
        pred = read_pfm(files[0])
        panels.append((f"{name}", colorize(pred, vmax)[0]))
        panels.append((f"{name} error (KITTI colours)", error_image(pred, gt, valid)))
    cols = 2
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(10, 3.4 * rows))
    for ax, (title, img) in zip(axes.flat, panels):
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
    for ax in axes.flat:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", action="append", default=[], metavar="MODEL=PATH")
    ap.add_argument("--runs", action="append", default=[], type=Path)
    ap.add_argument("-o", "--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--eval-dir", type=Path, default=Path("out/model_card"))
    ap.add_argument("--n", type=int, default=48, help="held-out synthetic pairs")
    args = ap.parse_args()

    weights = dict(w.split("=", 1) for w in args.weights)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.runs:
        training_curves(args.runs, args.out / "training_curve.png")
    from frsnet.api import load_model

    models = {name: load_model(name, path, "cpu") for name, path in weights.items()}
    report = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "weights": weights,
        "held_out_synthetic": held_out_synthetic(models, args.n),
        "motorcycle": motorcycle(weights, args.eval_dir),
    }
    motorcycle_picture(weights, args.eval_dir, args.out / "motorcycle_result.png")
    for name, s in report["motorcycle"].items():
        print(f"motorcycle  {name:16s} {s.get('pooled', s.get('metrics', s)).get('all', '')}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
