"""Which confidence cues rank the errors of the bundled network on the real validation pairs?

For every devval pair: the default prediction (two passes), the right view's disparity on the mirrored
pair, the photometric error, and the finest head's peak mass; the bad-3 sparsification AUC of each cue
and of products of cues, per pair, averaged per family, beside the oracle and random order; and SGBM's
own validity (uniqueness + left-right check, holes not filled) against our curve at SGBM's density.
Validation only: the cues' forms are fixed up front, nothing is fitted to these pairs.

    OMP_NUM_THREADS=1 python scripts/confidence_probe.py --json runs/confidence_probe.json
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import torch.nn.functional as F

from frsnet.api import load_model, with_options
from frsnet.data.index import IndexDataset
from frsnet.eval.evaluate import gt_max_disparity
from frsnet.eval.sgbm import SGBMMatcher
from frsnet.eval.sparsification import auc, curve, error_at_density, oracle_curve
from frsnet.models.confidence import (HeadDistribution, lr_difference, peak_mass, photometric_error, right_disparity,
                                      zncc)

from devval_score import FAMILIES  # scripts/ is on the path when run as a script


def full_res(x: torch.Tensor, scale: int, size: tuple[int, int]) -> torch.Tensor:
    h, w = size
    x = x[..., : -(-h // scale), : -(-w // scale)]
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", default="default")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--dump", default=None, help="npz of every 3rd valid pixel's cues and error, per pair")
    args = ap.parse_args()
    torch.set_num_threads(1)
    net = with_options(load_model(args.model, args.weights))
    ds = IndexDataset(args.root)
    rows = []
    dumps = {}
    n = len(ds) if args.limit is None else min(args.limit, len(ds))
    for i in range(n):
        t0 = time.perf_counter()
        item = ds[i]
        left, right = item["left"][None], item["right"][None]
        size = tuple(left.shape[-2:])
        with torch.inference_mode():
            with HeadDistribution(net) as hd:
                d = net(left, right)
            logits = hd.logits
            dr = right_disparity(net, left, right)
            lr, inside = lr_difference(d, dr)
            photo = photometric_error(left, right, d)
            peak = full_res(peak_mass(logits), hd.scale, size)
            agree = (d - net.seed(left, right)).abs()
            nc = zncc(left, right, d)
        gt, valid = item["disp"][0].numpy(), item["valid"][0].numpy()
        err = np.abs(d[0, 0].numpy() - gt)[valid]
        bad = (err > 3.0).astype(np.float64) * 100.0
        lrv = np.minimum(lr[0, 0].numpy()[valid], 1e3)
        ph = photo[0, 0].numpy()[valid]
        pk = peak[0, 0].numpy()[valid]
        ag = agree[0, 0].numpy()[valid]
        zn = nc[0, 0].numpy()[valid]
        if args.dump:
            dumps[item["name"]] = {"lr": lrv[::3], "photo": ph[::3], "peak": pk[::3], "agree": ag[::3],
                                   "zncc": zn[::3], "err": err[::3], "gt": gt[valid][::3]}
        cues = {
            "lr": -lrv,
            "photo": -ph,
            "peak": pk,
            "lr*peak": np.exp(-lrv) * pk,
            "lr2*peak": np.exp(-lrv / 2) * pk,
            "lr*photo": np.exp(-lrv) * np.exp(-ph / 0.05),
            "lr*peak*photo": np.exp(-lrv) * pk * np.exp(-ph / 0.05),
            "agree": -ag,
            "zncc": zn,
            "lr*zncc": np.exp(-lrv) * (1 + zn) / 2,
            "lr*agree": np.exp(-lrv) * np.exp(-ag),
            "lr*agree*zncc": np.exp(-lrv) * np.exp(-ag) * (1 + zn) / 2,
            "lr*agree*photo": np.exp(-lrv) * np.exp(-ag) * np.exp(-ph / 0.05),
            "agree*photo": np.exp(-ag) * np.exp(-ph / 0.05),
            "agree*zncc": np.exp(-ag) * (1 + zn) / 2,
            "agree*photo*zncc": np.exp(-ag) * np.exp(-ph / 0.05) * (1 + zn) / 2,
            "lr*agree*photo*zncc": np.exp(-lrv) * np.exp(-ag) * np.exp(-ph / 0.05) * (1 + zn) / 2,
        }
        row = {"name": item["name"], "family": FAMILIES.get(item["group"], item["group"]),
               "bad3": float(bad.mean()), "auc_oracle": auc(oracle_curve(bad)), "auc_random": float(bad.mean())}
        for k, c in cues.items():
            row[f"auc_{k}"] = auc(curve(bad, c))
            row[f"half_{k}"] = error_at_density(bad, c, 0.5)
        # SGBM's own validity mask, holes left open, per-pair range from the GT maximum (as devval_score)
        m = SGBMMatcher(max_disparity=int(-(-np.ceil(gt_max_disparity(item) or 64) // 16) * 16), fill=False)
        sd, invalid = m.compute(item["left"], item["right"])
        sv = ~invalid[valid]
        serr = (np.abs(sd[valid] - gt[valid]) > 3.0) * 100.0
        row["sgbm_density"] = float(sv.mean())
        row["sgbm_bad3_valid"] = float(serr[sv].mean()) if sv.any() else float("nan")
        for k in ("lr*agree*photo*zncc", "agree*photo*zncc"):
            row[f"ours_at_sgbm_density_{k}"] = error_at_density(bad, cues[k], max(row["sgbm_density"], 1e-3))
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(json.dumps({k: (round(v, 2) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    keys = [k for k in rows[0] if k not in ("name", "family")]
    fams = sorted({r["family"] for r in rows})
    summary = {f: {k: float(np.nanmean([r[k] for r in rows if r["family"] == f])) for k in keys} for f in fams}
    print("\nper-family means of per-pair figures (bad-3 %, AUC in %):")
    for f, s in summary.items():
        print(f, json.dumps({k: round(v, 2) for k, v in s.items()}))
    if args.dump:
        np.savez_compressed(args.dump, **{f"{name}|{k}": v.astype(np.float32) for name, d in dumps.items()
                                          for k, v in d.items()})
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"pairs": rows, "families": summary}, fh, indent=1)


if __name__ == "__main__":
    main()
