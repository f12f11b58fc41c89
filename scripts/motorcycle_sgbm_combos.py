"""The SGBM combinations of session 20 on a pair outside devval: scikit-image's Middlebury 2014
*Motorcycle* (741×500, shipped with the package; never used to choose anything).

Maps: the network (default inference), ``--hybrid gated``, the plain ``--hybrid sgbm`` rule (SGBM's
range from the map), SGBM alone (its range from the ground truth's largest disparity, the campaign's
yardstick; holes filled as ``frsnet evaluate --method sgbm``). Confidence: bad-3 of our most confident
pixels at SGBM's mask density, without and with ``--sgbm-check``, against SGBM's own mask.

    OMP_NUM_THREADS=1 python scripts/motorcycle_sgbm_combos.py [--lr-check]
"""
from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from frsnet.api import load_model, with_hybrid, with_passes
from frsnet.eval.sgbm import SGBMMatcher
from frsnet.eval.sparsification import error_at_density
from frsnet.models.confidence import WithConfidence


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lr-check", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from skimage.data import stereo_motorcycle

    l8, r8, gt = stereo_motorcycle()
    valid = np.isfinite(gt)
    gt = np.where(valid, gt, 0).astype(np.float32)
    left, right = (torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255 for x in (l8, r8))
    net = with_passes(load_model("frsnet_aa_fast", "default"), 3)
    if args.lr_check:
        from frsnet.models.left_right import LeftRightCheck

        net = LeftRightCheck(net)

    def bad(d, t=3.0):
        return 100 * float((np.abs(d - gt)[valid] > t).mean())

    with torch.inference_mode():
        d, c_plain = WithConfidence(net)(left, right)
        _, c_sgbm = WithConfidence(net, sgbm_check=True)(left, right)
        gated = with_hybrid(net, "gated")(left, right)
        from frsnet.eval.sgbm import sgbm_opinion

        other, accepted = sgbm_opinion(left, right, d)
    d, gated = d[0, 0].numpy(), gated[0, 0].numpy()
    plain_rule = np.where(accepted[0, 0].numpy(), other[0, 0].numpy(), d)
    sg = SGBMMatcher(max_disparity=int(math.ceil(float(gt[valid].max()))))
    s, invalid = sg.compute(l8, r8)
    print(f"Motorcycle ({valid.sum()} px with GT){', --lr-check' if args.lr_check else ''}: bad-2 / bad-3 %")
    for name, m in (("network", d), ("--hybrid gated", gated), ("--hybrid sgbm rule", plain_rule), ("SGBM (GT range)", s)):
        print(f"  {name:22s} {bad(m, 2):6.2f} / {bad(m):6.2f}")
    dens = float((~invalid)[valid].mean())
    err = (np.abs(d - gt)[valid] > 3) * 100.0
    kept = 100 * float((np.abs(s - gt)[valid & ~invalid] > 3).mean())
    print(f"  SGBM keeps {100 * dens:.1f} % of the GT pixels, bad-3 {kept:.2f} % there")
    for name, c in (("cues" + (" + left-right" if args.lr_check else ""), c_plain), ("+ --sgbm-check", c_sgbm)):
        print(f"  ours at that density, {name}: {error_at_density(err, c[0, 0].numpy()[valid], dens):.2f} %")


if __name__ == "__main__":
    main()
