"""Picture for docs/model-card.md: a campaign round's snapshots on devval against the bundled weights.

Reads the ``--json`` files of ``scripts/devval_score.py`` (one per snapshot, labels ``sN (p2)``) and the
run's ``train.csv``; draws the training loss, and per family the two-pass devval figure of each
snapshot (Middlebury bad-3, KITTI D1, ETH3D bad-3) with the bundled weights' and SGBM's as lines.

    python scripts/campaign_snapshots.py --run runs/campaign_r3 --scores runs/score3/s*.json \\
        --bundled 43.1 17.2 9.1 --sgbm 16.0 7.0 3.5 --mark 550 -o docs/img/campaign_round3.png
"""
from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--scores", type=Path, nargs="+", required=True)
    ap.add_argument("--variant", default="p2")
    ap.add_argument("--prefix", default="s", help="label prefix before the step number (labels PREFIXN (variant))")
    ap.add_argument("--bundled", type=float, nargs=3, metavar=("MB", "KITTI", "ETH3D"), required=True)
    ap.add_argument("--sgbm", type=float, nargs=3, metavar=("MB", "KITTI", "ETH3D"), required=True)
    ap.add_argument("--mark", type=int, default=None, help="a step to mark (a recipe change)")
    ap.add_argument("-o", "--output", type=Path, required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points: dict[int, dict] = {}
    for f in args.scores:
        for r in json.loads(f.read_text()):
            m = re.fullmatch(re.escape(args.prefix) + r"(\d+) \((\w+)\)", r["label"])
            if m and m.group(2) == args.variant:
                points[int(m.group(1))] = r["families"]
    steps = sorted(points)
    with open(args.run / "train.csv", newline="") as fh:
        train = [(int(r["step"]), float(r["loss"])) for r in csv.DictReader(fh)]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
    axes[0].plot([s for s, _ in train], [v for _, v in train], lw=0.6)
    axes[0].set(title="training loss", xlabel="step")
    keys = [("Middlebury", "bad3", "Middlebury bad-3 %"), ("KITTI", "d1", "KITTI D1 %"), ("ETH3D", "bad3", "ETH3D bad-3 %")]
    for ax, (fam, key, title), b, s in zip(axes[1:], keys, args.bundled, args.sgbm):
        ax.plot(steps, [points[t][fam][key] for t in steps], "o-", label=f"snapshots ({args.variant})")
        ax.axhline(b, color="tab:orange", ls="--", label=f"bundled {b:g}")
        ax.axhline(s, color="k", ls=":", label=f"SGBM {s:g}")
        ax.set(title=title, xlabel="step")
        ax.legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
        if args.mark is not None:
            ax.axvline(args.mark, color="grey", lw=0.8)
    fig.suptitle(f"{args.run.name}: devval with two passes per snapshot (grey line: recipe change)", fontsize=9)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=100)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
