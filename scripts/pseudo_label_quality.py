"""How good are scripts/pseudo_stereo.py's labels? The same labelling on the devval pairs, scored
against their ground truth (validation only: nothing here trains).

    OMP_NUM_THREADS=1 python scripts/pseudo_label_quality.py [--weights W] [--min-confidence 0.3]
        [--shard I/N] --json out.json

Per family (as scripts/devval_score.py pools them): the share of the ground-truth pixels the labelling
keeps, the bad-3 (KITTI: D1) of the teacher's map on the kept pixels, and that of the student's map
(the network's default inference, ``frsnet.predict(..., hybrid=None)``) on the same pixels and on all.
A label set is worth training on only where the teacher is right more often than the student.
``--shard I/N`` scores every N-th pair from the I-th (run N processes, then ``--merge`` their files).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import family  # noqa: E402
from pseudo_stereo import label  # noqa: E402


def main() -> None:
    import frsnet
    from frsnet.data.index import IndexDataset
    from frsnet.eval.metrics import error_counts

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--weights", default=None, help="teacher and student weights (default: the bundled file)")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--min-confidence", type=float, default=0.3)
    ap.add_argument("--shard", default="0/1")
    ap.add_argument("--merge", nargs="+", type=Path, default=None, help="sum these shard files instead")
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    if args.merge:
        fams: dict = {}
        for f in args.merge:
            for k, c in json.loads(f.read_text())["counts"].items():
                fams[k] = {n: fams.get(k, {}).get(n, 0) + v for n, v in c.items()}
    else:
        from frsnet.weights_io import bundled_weights_path

        weights = args.weights or str(bundled_weights_path(args.model))
        i0, n = (int(x) for x in args.shard.split("/"))
        ds = IndexDataset(args.root)
        fams = {}
        for i in range(i0, len(ds), n):
            item = ds[i]
            left, right = ((item[k].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for k in ("left", "right"))
            gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
            f = family(item["group"])
            metric = "d1" if f == "KITTI" else "bad3"  # as the campaign pools them
            teacher, keep = label(left, right, weights, args.model, np.ones(gt.shape, bool), args.min_confidence)
            student = frsnet.predict(left, right, model=args.model, weights=weights, hybrid=None, check_layout=False)
            k = keep & valid
            t_kept, s_kept = error_counts(teacher, gt, k), error_counts(student, gt, k)
            c = fams.setdefault(f, {"gt": 0, "kept": 0, "teacher_bad": 0, "student_bad_kept": 0, "student_bad_all": 0})
            c["gt"] += int(valid.sum())
            c["kept"] += t_kept.n
            c["teacher_bad"] += getattr(t_kept, metric)
            c["student_bad_kept"] += getattr(s_kept, metric)
            c["student_bad_all"] += getattr(error_counts(student, gt, valid), metric)
            print(f"{item['name']}: kept {t_kept.n / max(valid.sum(), 1):.1%}, teacher "
                  f"{t_kept.metrics()[metric]:.2f} % student {s_kept.metrics()[metric]:.2f} % on kept", flush=True)
    summary = {f: {"kept": c["kept"] / c["gt"], "teacher_bad_on_kept": 100 * c["teacher_bad"] / c["kept"],
                   "student_bad_on_kept": 100 * c["student_bad_kept"] / c["kept"],
                   "student_bad_on_all": 100 * c["student_bad_all"] / c["gt"]} for f, c in fams.items()}
    args.json.write_text(json.dumps({"counts": fams, "summary": summary}, indent=1))
    for f, s in summary.items():
        print(f"{f}: kept {s['kept']:.1%} of the GT pixels; bad on kept: teacher {s['teacher_bad_on_kept']:.2f} %, "
              f"student {s['student_bad_on_kept']:.2f} %; student on all {s['student_bad_on_all']:.2f} %")


if __name__ == "__main__":
    main()
