"""Time-to-error curves (issue 12, learning efficiency): validation error against training pairs seen.

Two panels, each optional:

* ``--synthetic LABEL=VAL_CSV[:PAIRS_PER_STEP]`` — a run's ``val.csv`` (synthetic validation EPE, px),
  with the constant predictors of ``--baselines`` (``scripts/plateau_probe.py``'s JSON) drawn as lines:
  a run has left the plateau where its curve is below "each image's median".
* ``--real LABEL=VAL_REAL_CSV[:PAIRS_PER_STEP]`` — a run's ``val_real.csv`` (its pooled "(all)" rows:
  bad-3 % on the real validation pairs it was given, e.g. 8 of ``../shared/devval``).

The x axis is pairs seen (step x pairs per optimiser step, default 4): on one core the time per pair is
the same for every recipe of one model and crop, so pairs are time; steps are not when the batch differs.

    python scripts/time_to_error.py --baselines scripts/results/plateau/bundled_recipe_fp32.json \
        --synthetic "lr 2e-3=scripts/results/plateau/session21_lr2e3_val.csv" \
        --real "batch 4=scripts/results/campaign_r26/r26_a_val_real.csv" \
        --real "batch 16=runs/r27_a/val_real.csv:16" -o docs/img/time_to_error.png
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path


def parse_spec(spec: str) -> tuple[str, Path, int]:
    """``LABEL=PATH[:PAIRS_PER_STEP]`` -> (label, path, pairs per step)."""
    if "=" not in spec:
        raise SystemExit(f"expected LABEL=PATH[:PAIRS], got {spec!r}")
    label, rest = spec.split("=", 1)
    path, _, pairs = rest.rpartition(":") if rest.rpartition(":")[2].isdigit() else (rest, "", "4")
    return label, Path(path), int(pairs)


def synthetic_curve(path: Path) -> tuple[list[int], list[float]]:
    """(steps, EPE px) of a ``val.csv``."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [int(r["step"]) for r in rows], [float(r["epe"]) for r in rows]


def real_curve(path: Path) -> tuple[list[int], list[float]]:
    """(steps, pooled bad-3 %) of a ``val_real.csv``'s "(all)" rows."""
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["group"] == "(all)"]
    return [int(r["step"]) for r in rows], [float(r["bad3"]) for r in rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic", action="append", default=[], metavar="LABEL=CSV[:PAIRS]")
    ap.add_argument("--real", action="append", default=[], metavar="LABEL=CSV[:PAIRS]")
    ap.add_argument("--baselines", type=Path, default=None, help="plateau_probe.py JSON (constant predictors)")
    ap.add_argument("--target-pairs", type=int, default=None,
                    help="synthetic panel: a vertical line where the curves should be below each image's median")
    ap.add_argument("--title-synthetic", default="fresh frsnet_aa_fast, synthetic validation")
    ap.add_argument("--title-real", default="fine-tuning, real validation pairs")
    ap.add_argument("-o", "--out", type=Path, required=True)
    args = ap.parse_args()
    if not args.synthetic and not args.real:
        raise SystemExit("give at least one --synthetic or --real run")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(k, v) for k, v in (("synthetic", args.synthetic), ("real", args.real)) if v]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.2), squeeze=False)
    for ax, (kind, specs) in zip(axes[0], panels):
        for spec in specs:
            label, path, pairs = parse_spec(spec)
            steps, ys = (synthetic_curve if kind == "synthetic" else real_curve)(path)
            ax.plot([s * pairs for s in steps], ys, marker="o", ms=3, label=label)
        if kind == "synthetic":
            if args.baselines is not None:
                base = json.loads(args.baselines.read_text())["baselines"]
                ax.axhline(base["per_image_median"]["epe"], color="k", ls="--", lw=1,
                           label=f"each image's median ({base['per_image_median']['epe']:.2f} px)")
                ax.axhline(base["global_median"]["epe"], color="grey", ls=":", lw=1,
                           label=f"the set's median ({base['global_median']['epe']:.2f} px)")
            if args.target_pairs:
                ax.axvline(args.target_pairs, color="r", ls="-.", lw=1, label=f"target: below by {args.target_pairs} pairs")
            ax.set_ylabel("validation EPE [px]")
            ax.set_title(args.title_synthetic)
        else:
            ax.set_ylabel("bad-3 [%] (pooled)")
            ax.set_title(args.title_real)
        ax.set_xlabel("training pairs seen")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
