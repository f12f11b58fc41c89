"""Video with seeded iCFR against independent frames, on synthetic sequences (exact GT).

For each sequence: the default inference (``--passes``, three) on every frame independently
(``independent``), the same with the temporal filter (``filtered``, what ``frsnet predict
--sequence`` does), and the :class:`~frsnet.models.sequence.SequencePredictor` seeding frame t from
frame t-1 moved by the estimated pan (``--sequence-seed``; the default passes on frame 0 and after
a scene change), without (``seeded``) and with (``seeded_filtered``) the filter. Reports EPE and bad-3 against the ground truth, the
temporal inconsistency (mean |d_t - d_{t-1} moved by the known pan| over the non-occluded pixels
both frames see that show a static layer in both), and the time per frame; the sequences are
joined end to end so the join is a scene change the predictor must catch.

``--kind pan`` crops a panning window out of one rendered pair (a static scene);
``--kind moving`` renders every frame of a layered scene whose objects also move
(:func:`frsnet.data.synthetic.sequence.layer_sequence`).

    OMP_NUM_THREADS=1 python scripts/sequence_probe.py --kind moving --json runs/sequence_probe.json
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from frsnet.api import load_model, with_passes
from frsnet.data.synthetic.dataset import generate
from frsnet.data.synthetic.sequence import aligned_previous, layer_sequence, pan_sequence, temporal_inconsistency
from frsnet.registry import DEFAULT_PASSES
from frsnet.models.sequence import SequencePredictor
from frsnet.models.temporal import TemporalFilter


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
    ap.add_argument("--kind", choices=["pan", "moving"], default="moving")
    ap.add_argument("--scene", default="layers", help="pan: the generate() mode; moving: the layered scene type")
    ap.add_argument("--moving", type=int, default=3, help="moving objects per sequence (--kind moving)")
    ap.add_argument("--passes", type=int, default=DEFAULT_PASSES)
    ap.add_argument("--alpha", type=float, default=None, help="temporal filter settings (default: its own)")
    ap.add_argument("--delta", type=float, default=None)
    ap.add_argument("--tau", type=float, default=None)
    ap.add_argument("--no-motion", action="store_true", help="seed from the previous frame where it is")
    ap.add_argument("--margin", type=float, default=None)
    ap.add_argument("--modes", nargs="+", default=["independent", "filtered", "seeded", "seeded_filtered"])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    net = load_model(args.model, args.weights)
    passes = with_passes(net, args.passes)
    h, w = args.size
    dy, dx = args.step
    frames = []  # (sequence index, StereoSample, static mask)
    for s in range(args.sequences):
        rng = np.random.default_rng(args.seed + s)
        if args.kind == "pan":
            big = generate(rng, h + abs(dy) * args.frames, w + abs(dx) * args.frames, args.scene, args.max_disp)
            frames += [(s, f, np.ones(f.disp.shape, bool)) for f in pan_sequence(big, args.frames, (h, w), (dy, dx))]
        else:
            scene = "random" if args.scene == "layers" else args.scene
            frames += [(s, f.sample, f.static) for f in layer_sequence(rng, args.frames, (h, w), (dy, dx), args.max_disp,
                                                                      scene=scene, moving=args.moving)]
    settings = {k: v for k, v in (("alpha", args.alpha), ("delta", args.delta), ("tau", args.tau), ("margin", args.margin))
                if v is not None}
    masks = {}  # frame index -> non-occluded pixels static in it and in the frame before (moved by the pan)
    for i in range(1, len(frames)):
        if frames[i][0] == frames[i - 1][0]:
            prev_static, seen = aligned_previous(frames[i - 1][2].astype(np.float32), (dy, dx))
            masks[i] = frames[i][1].noc & frames[i][2] & (prev_static > 0.5) & seen
    samples = [f for _s, f, _st in frames]
    cuts = [i for i in range(1, len(frames)) if frames[i][0] != frames[i - 1][0]]
    results = {}
    for mode in args.modes:
        seq = None
        if mode != "independent":
            seq = SequencePredictor(net, fallback=passes, init_scale=args.init_scale, motion=not args.no_motion,
                                    temporal=TemporalFilter(**settings) if mode.endswith("filtered") else False,
                                    seed=mode.startswith("seeded"))
        preds, times, seeded, shifts, kept = [], [], [], [], []
        for _s, f, _st in frames:
            left, right = to_t(f.left), to_t(f.right)
            t0 = time.perf_counter()
            with torch.inference_mode():
                d = seq(left, right) if seq is not None else passes(left, right)
            times.append(time.perf_counter() - t0)
            preds.append(d[0, 0].float().numpy())
            seeded.append(bool(seq.last_linked) if seq is not None else False)
            if seq is not None and seq.last_shift is not None:
                shifts.append([round(v, 3) for v in seq.last_shift])
                kept.append(seq.last_filtered)
        epe = [float(np.abs(p - f.disp).mean()) for p, f in zip(preds, samples)]
        bad = [float((np.abs(p - f.disp) > 3).mean() * 100) for p, f in zip(preds, samples)]
        tinc = [temporal_inconsistency(preds[i - 1], preds[i], (dy, dx), m) for i, m in masks.items()]
        gt_tinc = [temporal_inconsistency(frames[i - 1][1].disp, frames[i][1].disp, (dy, dx), m) for i, m in masks.items()]
        drift = [float((p - f.disp).mean()) for p, f in zip(preds, samples)]
        results[mode] = {"mean_signed_error_per_frame": [round(x, 2) for x in drift], "epe": float(np.mean(epe)), "bad3": float(np.mean(bad)),
                         "temporal_inconsistency": float(np.mean(tinc)),
                         "gt_temporal_inconsistency": float(np.mean(gt_tinc)),
                         "s_per_frame": float(np.mean(times[1:])), "seeded_frames": int(sum(seeded)),
                         "frames": len(frames), "cuts_seeded": [seeded[i] for i in cuts],
                         "shifts": shifts, "filtered_fraction": float(np.mean(kept)) if kept else 0.0}
        print(mode, json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in results[mode].items()}),
              flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"settings": vars(args), "results": results}, fh, indent=1)


if __name__ == "__main__":
    main()
