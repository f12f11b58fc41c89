"""Probe the candidate propagation between iCFR scales (frsnet/models/propagation.py) on devval, or time it.

Builds the model with ``propagate=--scales`` and sets every propagation module's window ``--k``,
threshold ``--tau`` (px of the fine scale), correlation box ``--box`` and ``--candidates``, then scores
two passes on the devval pairs as ``scripts/devval_score.py`` does (``--save DIR`` also writes the maps
for ``scripts/gap_by_region.py``), or with ``--time H W`` times two-pass inference with and without
it side by side (2 threads; pause other work first):

    python scripts/propagation_probe.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --scales 6 3 --k 5 --tau 4 --box 7 --json out.json
    python scripts/propagation_probe.py --weights W --scales 6 3 --time 384 1248

Validation only: one setting for all pairs, nothing tuned per image.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

import frsnet  # noqa: E402
from frsnet.api import with_passes  # noqa: E402
from frsnet.models.fuse import fuse_batchnorm  # noqa: E402


def build(args, scales):
    net = frsnet.create_model(args.model, weights=args.weights, propagate=list(scales)).eval()
    fuse_batchnorm(net)
    for m in (net.propagation or {}).values():
        m.k, m.tau, m.box, m.candidates = args.k, args.tau, args.box, args.candidates
    return net


def timing(args) -> None:
    torch.set_num_threads(2)
    h, w = args.time
    # a real pair (Middlebury 2014 Motorcycle, shipped with scikit-image) resized to H x W: how many
    # pixels propagate, and so the cost of the sparse path, depends on the scene's edges
    from skimage.data import stereo_motorcycle

    import torch.nn.functional as F

    pair = stereo_motorcycle()[:2]
    left, right = (F.interpolate(torch.from_numpy(a).permute(2, 0, 1)[None].float() / 255, size=(h, w),
                                 mode="area") for a in pair)
    dense = build(args, args.scales)
    for m in dense.propagation.values():
        m.sparse = False
    nets = {"bilinear": with_passes(build(args, []), 2, 2.0),
            f"propagate {args.scales} ({args.candidates})": with_passes(build(args, args.scales), 2, 2.0),
            f"propagate {args.scales} ({args.candidates}, dense)": with_passes(dense, 2, 2.0)}
    times = {k: [] for k in nets}
    with torch.no_grad():
        for _ in range(4):  # interleaved; the first round is warm-up
            for k, net in nets.items():
                t0 = time.perf_counter()
                net(left, right)
                times[k].append(time.perf_counter() - t0)
    med = {k: sorted(v[1:])[1] for k, v in times.items()}
    for k, v in med.items():
        print(f"{k}: {v:.3f} s ({v / med['bilinear']:.2f}x) at {h}x{w}, two passes, 2 threads")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", required=True)
    ap.add_argument("--scales", type=int, nargs="*", default=[6, 3])
    ap.add_argument("--k", type=int, default=5)
    ap.add_argument("--tau", type=float, default=4.0)
    ap.add_argument("--box", type=int, default=7)
    ap.add_argument("--candidates", default="window", choices=["window", "extremes"])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--save", type=Path, default=None,
                    help="write DIR/predictions/<name>_disp.pfm as frsnet evaluate does (for gap_by_region.py)")
    ap.add_argument("--time", type=int, nargs=2, default=None, metavar=("H", "W"))
    args = ap.parse_args()
    if args.time:
        timing(args)
        return
    torch.set_num_threads(1)
    from frsnet.data.index import IndexDataset
    from frsnet.eval.evaluate import NetworkPredictor

    predict = NetworkPredictor(with_passes(build(args, args.scales), 2, 2.0))
    if args.save:
        from frsnet.io.pfm import write_pfm

        (args.save / "predictions").mkdir(parents=True, exist_ok=True)
        inner = predict

        def predict(item):
            d = inner(item)
            write_pfm(str(args.save / "predictions" / f"{item['name'].replace('/', '_')}_disp.pfm"), d)
            return d
    label = f"prop s{'/'.join(map(str, args.scales)) or '-'} k{args.k} tau{args.tau} box{args.box} {args.candidates}"
    with torch.no_grad():
        res = score(predict, IndexDataset(args.root), label)
    fam = res["families"]
    print(f"| {label} | " + " | ".join(f"{fam[f]['epe']:.2f} / {fam[f]['bad3']:.1f} / {fam[f]['d1']:.1f} %"
                                       for f in ("Middlebury", "KITTI", "ETH3D", "map")) + f" | {res['seconds']:.0f} |")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
