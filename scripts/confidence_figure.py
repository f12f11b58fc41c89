"""Pictures for docs/confidence.md: sparsification curves per dataset, and two devval pairs with their
confidence.

Curves: read from the ``summary.json`` of ``frsnet evaluate --confidence`` runs (``--run LABEL=DIR``;
a run of ``--method sgbm`` is drawn as one point, its validity mask's density and the bad-3 of the
pixels it keeps). Pairs: left image, disparity, confidence, bad-3 errors, and the disparity with the
least confident half removed. Validation data only; nothing is tuned here.

    OMP_NUM_THREADS=1 python scripts/confidence_figure.py --run "cues=runs/conf/net" \\
        --run "cues + left-right=runs/conf/net_lr" --run "SGBM validity=runs/conf/sgbm" \\
        --curves docs/img/confidence_curves.png --pairs docs/img/confidence_pairs.png
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

FAMILIES = {"Middlebury 2005/2006 half": "Middlebury", "KITTI 2015 training": "KITTI 2015",
            "KITTI 2012 training": "KITTI 2012", "ETH3D two-view training": "ETH3D"}


def curves(runs: list[tuple[str, Path]], output: Path) -> None:
    import matplotlib.pyplot as plt

    summaries = [(label, json.loads((d / "summary.json").read_text())) for label, d in runs]
    data = [(label, s["confidence_sparsification"]) for label, s in summaries]
    binary = {label for label, s in summaries if s.get("method") == "sgbm"}  # a validity mask: one point
    groups = [g for g in FAMILIES if any(g in s for _, s in data)]
    fig, axes = plt.subplots(1, len(groups), figsize=(3.3 * len(groups), 3.0), squeeze=False)
    for ax, g in zip(axes[0], groups):
        drawn_ref = False
        for label, s in data:
            if g not in s:
                continue
            m = s[g]
            dens = np.asarray(m["densities"]) * 100
            if label in binary:
                ax.plot(m["conf_density"] * 100, m["conf_bad3_kept"], "s", color="k",
                        label=f"{label}: keeps {100 * m['conf_density']:.0f} %")
                continue
            ax.plot(dens, m["conf_curve"], label=f"{label} (AUC {m['conf_auc']:.1f})")
            if not drawn_ref:
                ax.plot(dens, m["conf_oracle_curve"], ":", color="grey", label=f"oracle (AUC {m['conf_auc_oracle']:.1f})")
                ax.axhline(m["conf_auc_random"], ls="--", color="grey", lw=0.8, label="random order")
                drawn_ref = True
        ax.set_title(f"{FAMILIES[g]} ({data[0][1][g]['pairs']} pairs)", fontsize=9)
        ax.set_xlabel("pixels kept (most confident first), %", fontsize=8)
        ax.set_ylabel("bad-3 of the pixels kept, %", fontsize=8)
        ax.invert_xaxis()
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    print(f"wrote {output}")


def pairs(root: str, scenes: list[str], model: str, weights: str, lr_check: bool, output: Path) -> None:
    import matplotlib.pyplot as plt

    from frsnet.api import load_model, with_options
    from frsnet.data.index import IndexDataset
    from frsnet.io.colormap import colorize
    from frsnet.models.confidence import WithConfidence

    ds = IndexDataset(root)
    index = {e.name.split("/", 1)[-1]: i for i, e in enumerate(ds.samples)}
    net = WithConfidence(with_options(load_model(model, weights)), lr_check=lr_check)
    fig, axes = plt.subplots(len(scenes), 5, figsize=(16, 2.6 * len(scenes) + 0.4), squeeze=False)
    for r, scene in enumerate(scenes):
        item = ds[index[scene]]
        with torch.inference_mode():
            d, c = net(item["left"][None], item["right"][None])
        d, c = d[0, 0].numpy(), c[0, 0].numpy()
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        vmax = float(gt[valid].max())
        bad = valid & (np.abs(d - gt) > 3)
        half = c >= np.median(c[valid])
        err = np.zeros((*gt.shape, 3))
        err[valid] = (0.2, 0.6, 0.2)
        err[bad] = (0.9, 0.1, 0.1)
        kept_bad = 100 * (bad & half).sum() / max((valid & half).sum(), 1)
        panels = [
            (item["left"].permute(1, 2, 0).numpy(), f"{scene} (left)"),
            (colorize(np.clip(d, 1e-3, None), vmax)[0], "disparity"),
            (c, "confidence (white = 1)"),
            (err, f"bad-3 {100 * bad.sum() / valid.sum():.1f} % (red), no GT black"),
            (colorize(np.where(half, np.clip(d, 1e-3, None), 0), vmax)[0],
             f"most confident half: bad-3 {kept_bad:.1f} %"),
        ]
        for ax, (img, title) in zip(axes[r], panels):
            ax.imshow(img, cmap="gray", vmin=0, vmax=1) if img.ndim == 2 else ax.imshow(img)
            ax.set_title(title, fontsize=9)
            ax.set_axis_off()
    fig.suptitle(f"{model}, default passes, confidence {'with' if lr_check else 'without'} the left-right check",
                 fontsize=9)
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=100)
    print(f"wrote {output}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="append", default=[], metavar="LABEL=DIR")
    ap.add_argument("--curves", type=Path, default=None)
    ap.add_argument("--pairs", type=Path, default=None)
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--scenes", nargs="+", default=["Art", "kitti2015_000000_10"])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--lr-check", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import matplotlib

    matplotlib.use("Agg")
    if args.curves:
        curves([(s.split("=", 1)[0], Path(s.split("=", 1)[1])) for s in args.run], args.curves)
    if args.pairs:
        pairs(args.root, args.scenes, args.model, args.weights, args.lr_check, args.pairs)


if __name__ == "__main__":
    main()
