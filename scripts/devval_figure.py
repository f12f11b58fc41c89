"""Picture for docs/model-card.md: devval pairs, ground truth, SGBM and FRSNet side by side.

One row per scene (default: one Middlebury and one KITTI pair of ``../shared/devval``): left image,
ground truth, OpenCV SGBM 3-way, and the network with each ``--passes`` setting, without and with the
final steps that ``frsnet predict`` runs — edge propagation, occlusion fill, guided median (``--edges``); one colour scale per
row (0 … the GT maximum); each panel's title has its bad-3 (KITTI: D1) over the valid GT pixels.
Validation data only: the picture is written to docs, the pairs are not copied anywhere.

    OMP_NUM_THREADS=1 python scripts/devval_figure.py --weights W.safetensors -o docs/img/devval.png
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def _with_edges(predictor, net, edges: bool):
    """``predictor`` run with ``net``'s final edge propagation, local search, occlusion fill and guided median
    on or off (frsnet/models/edge_propagation.py, local_search.py, occlusion_fill.py, guided_median.py)."""
    from frsnet.api import set_final_steps

    def run(left, right):
        set_final_steps(net, edges, edges, edges, search=edges)
        return predictor(left, right)

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--scenes", nargs="+", default=["Art", "kitti2015_000000_10"])
    ap.add_argument("--passes", type=int, nargs="+", default=[3], choices=[1, 2, 3])
    ap.add_argument("--edges", default="both", choices=["on", "off", "both"],
                    help="the network's own map (off), with the final steps (edge propagation, occlusion fill, "
                         "guided median) as frsnet predict runs them (on), or both side by side (default)")
    ap.add_argument("-o", "--output", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import frsnet
    from frsnet.api import with_passes
    from frsnet.data.index import IndexDataset
    from frsnet.eval.evaluate import NetworkPredictor, SGBMPredictor, gt_max_disparity
    from frsnet.eval.metrics import compute_metrics
    from frsnet.io.colormap import colorize
    from frsnet.models.fuse import fuse_batchnorm

    ds = IndexDataset(args.root)
    scenes = {e.name.split("/", 1)[-1]: i for i, e in enumerate(ds.samples)}
    missing = [s for s in args.scenes if s not in scenes]
    if missing:
        raise SystemExit(f"scenes not in the manifest: {missing}")
    net = frsnet.create_model(args.model, weights=args.weights).eval()
    fuse_batchnorm(net)
    methods = [("SGBM 3-way", SGBMPredictor(max_disparity=gt_max_disparity))]
    modes = {"on": [True], "off": [False], "both": [False, True]}[args.edges]
    for p in args.passes:
        for edges in modes:
            name = f"FRSNet ({p} pass{'es' if p > 1 else ''}{', final steps' if edges else ''})"
            methods.append((name, NetworkPredictor(_with_edges(with_passes(net, p), net, edges))))
    cols = 2 + len(methods)
    fig, axes = plt.subplots(len(args.scenes), cols, figsize=(3.2 * cols, 2.6 * len(args.scenes) + 0.4),
                             squeeze=False)
    for r, scene in enumerate(args.scenes):
        item = ds[scenes[scene]]
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        vmax = float(gt[valid].max())
        kitti = "KITTI" in item["group"]
        key, label = ("d1", "D1") if kitti else ("bad3", "bad-3")
        axes[r, 0].imshow(item["left"].permute(1, 2, 0).numpy())
        axes[r, 0].set_title(f"{scene} (left)", fontsize=9)
        axes[r, 1].imshow(colorize(np.where(valid, gt, 0), vmax)[0])
        axes[r, 1].set_title(f"ground truth (0-{vmax:.0f} px)", fontsize=9)
        for c, (name, predict) in enumerate(methods, start=2):
            pred = predict(item)
            m = compute_metrics(pred, gt, valid)
            axes[r, c].imshow(colorize(np.clip(pred, 1e-3, None), vmax)[0])
            axes[r, c].set_title(f"{name}: {label} {m[key]:.1f} %", fontsize=9)
        for ax in axes[r]:
            ax.set_axis_off()
    fig.suptitle(f"{args.model}, weights {Path(args.weights).name}; black in the GT = no ground truth", fontsize=9)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
