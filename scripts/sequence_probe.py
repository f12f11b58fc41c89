"""Video with seeded iCFR against independent frames, on synthetic panning sequences (exact GT).

For each sequence: the default inference (two passes) on every frame independently, and the
:class:`~frsnet.models.sequence.SequencePredictor` (frame t seeded by frame t-1, two passes on frame 0
and after a scene change). Reports EPE and bad-3 against the ground truth, the temporal inconsistency
(mean |d_t - d_{t-1} moved by the known pan| over the pixels both frames see, non-occluded), and the
time per frame; the sequences are joined end to end so the join is a scene change the predictor must
catch.

    OMP_NUM_THREADS=1 python scripts/sequence_probe.py --json runs/sequence_probe.json
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from frsnet.api import load_model
from frsnet.data.synthetic.dataset import generate
from frsnet.data.synthetic.sequence import pan_sequence, temporal_inconsistency
from frsnet.models.passes import TwoPass
from frsnet.models.sequence import SequencePredictor


def to_t(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--size", type=int, nargs=2, default=[320, 512])
    ap.add_argument("--step", type=int, nargs=2, default=[1, 8], help="pan per frame (dy, dx) px")
    ap.add_argument("--max-disp", type=float, default=96.0)
    ap.add_argument("--seed", type=int, default=9000)
    ap.add_argument("--init-scale", type=int, default=None, help="where seeded frames start (default: as two passes)")
    ap.add_argument("--modes", nargs="+", default=["independent", "sequence"])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    net = load_model(args.model, args.weights)
    two = TwoPass(net)
    h, w = args.size
    dy, dx = args.step
    frames = []
    for s in range(args.sequences):
        rng = np.random.default_rng(args.seed + s)
        big = generate(rng, h + abs(dy) * args.frames, w + abs(dx) * args.frames, "layers", args.max_disp)
        frames += [(s, f) for f in pan_sequence(big, args.frames, (h, w), (dy, dx))]
    results = {}
    for mode in args.modes:
        seq = SequencePredictor(net, fallback=two, init_scale=args.init_scale) if mode == "sequence" else None
        preds, times, seeded = [], [], []
        for _s, f in frames:
            left, right = to_t(f.left), to_t(f.right)
            t0 = time.perf_counter()
            with torch.inference_mode():
                d = seq(left, right) if seq is not None else two(left, right)
            times.append(time.perf_counter() - t0)
            preds.append(d[0, 0].numpy())
            seeded.append(bool(seq.last_seeded) if seq is not None else False)
        epe = [float(np.abs(p - f.disp).mean()) for p, (_s, f) in zip(preds, frames)]
        bad = [float((np.abs(p - f.disp) > 3).mean() * 100) for p, (_s, f) in zip(preds, frames)]
        tinc = [temporal_inconsistency(preds[i - 1], preds[i], (dy, dx), frames[i][1].noc)
                for i in range(1, len(frames)) if frames[i][0] == frames[i - 1][0]]
        gt_tinc = [temporal_inconsistency(frames[i - 1][1].disp, frames[i][1].disp, (dy, dx), frames[i][1].noc)
                   for i in range(1, len(frames)) if frames[i][0] == frames[i - 1][0]]
        cuts = [i for i in range(1, len(frames)) if frames[i][0] != frames[i - 1][0]]
        drift = [float((p - f.disp).mean()) for p, (_s, f) in zip(preds, frames)]
        results[mode] = {"mean_signed_error_per_frame": [round(x, 2) for x in drift], "epe": float(np.mean(epe)), "bad3": float(np.mean(bad)),
                         "temporal_inconsistency": float(np.mean(tinc)),
                         "gt_temporal_inconsistency": float(np.mean(gt_tinc)),
                         "s_per_frame": float(np.mean(times[1:])), "seeded_frames": int(sum(seeded)),
                         "frames": len(frames), "cuts_seeded": [seeded[i] for i in cuts]}
        print(mode, json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in results[mode].items()}),
              flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"settings": vars(args), "results": results}, fh, indent=1)


if __name__ == "__main__":
    main()
