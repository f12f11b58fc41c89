"""Probe: candidate propagation instead of bilinear up-sampling between iCFR scales (inference only).

Edges are lost on the way 1/12 -> 1/6 -> 1/3 (docs/model-card.md, session 13): a bilinearly
up-sampled coarse map blends the two surfaces' disparities at an edge and the next head reaches only
+-D_cv/2 cells. Here, where the coarse map varies by more than ``--tau`` px (of the fine scale) within
a ``K x K`` window, each fine pixel instead takes the candidate disparity among the window's coarse
values (and the bilinear one) whose right features, warped, correlate best with its left features
(the head's own first projection, correlation averaged over a ``--box`` window) — a PatchMatch-like
propagation step, no training. Scored on the devval pairs as ``scripts/devval_score.py`` does:

    python scripts/propagation_probe.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --scales 6 3 --k 5 --tau 2 --box 3 --json out.json

Validation only: one setting for all pairs, nothing tuned per image.
"""
from __future__ import annotations

import argparse
import json
import sys
import types
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

from frsnet.models.refinement import upsample_disparity  # noqa: E402
from frsnet.ops.warp import warp  # noqa: E402


def propagate(disp_c, fl, fr, head, k: int, tau: float, box: int):
    """``disp_c (B,1,h,w)`` px of the coarse scale -> ``(B,1,2h,2w)`` px of the fine scale (fl's grid)."""
    size = tuple(fl.shape[-2:])
    up = upsample_disparity(disp_c, size)
    factor = size[1] / disp_c.shape[-1]
    b, _, h, w = disp_c.shape
    cand = F.unfold(F.pad(disp_c, [k // 2] * 4, mode="replicate"), k).view(b, k * k, h, w)
    cand = F.interpolate(cand, size=size, mode="nearest") * factor
    spread = cand.amax(1, keepdim=True) - cand.amin(1, keepdim=True)
    cand = torch.cat([up, cand], dim=1)
    proj = head.pyramid[0]
    pl, pr = proj(fl), proj(fr)
    scores = []
    for i in range(cand.shape[1]):
        pw, valid = warp(pr, cand[:, i:i + 1])
        c = (pl * pw).mean(1, keepdim=True)
        c = F.avg_pool2d(c, box, 1, box // 2, count_include_pad=False) if box > 1 else c
        scores.append(torch.where(valid > 0, c, torch.full_like(c, -1e9)))
    best = torch.stack(scores, 1).argmax(1)  # (B,1,H,W)
    chosen = cand.gather(1, best)
    return torch.where(spread > tau, chosen, up)


def patched_forward(self, left, right, init_disp=None, init_scale=None, *, opts):
    """FRSNet.forward, eval path only, with :func:`propagate` on ``opts.scales``."""
    left, right = self._prepare(left, right)
    h, w = left.shape[-2:]
    lp, rp = self._pad(left), self._pad(right)
    b = lp.shape[0]
    feats_l, feats_r = self.extractor(lp), self.extractor(rp)
    disp = None
    scales = self.scales
    if init_disp is not None:
        init_scale = self.scales[0] if init_scale is None else int(init_scale)
        disp = self._seed(init_disp, b, (h, w), tuple(lp.shape[-2:]), tuple(feats_l[init_scale].shape[-2:]))
        scales = tuple(s for s in self.scales if s <= init_scale)
    for s in scales:
        fl, fr = feats_l[s], feats_r[s]
        head = self.heads[str(s)]
        if disp is None:
            disp = fl.new_zeros(b, 1, *fl.shape[-2:])
            fr_w = fr
        else:
            if s in opts.scales and tuple(disp.shape[-2:]) != tuple(fl.shape[-2:]):
                disp = propagate(disp, fl, fr, head, opts.k, opts.tau, opts.box)
            else:
                disp = upsample_disparity(disp, tuple(fl.shape[-2:]))
            fr_w, _ = warp(fr, disp)
        disp = disp + head(fl, fr_w, image=lp)[-1].float()
    final = self.refinement(disp, lp, rp)[-1] if self.refinement is not None else \
        upsample_disparity(disp, tuple(lp.shape[-2:]))
    return final[..., :h, :w]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", required=True)
    ap.add_argument("--scales", type=int, nargs="*", default=[6, 3])
    ap.add_argument("--k", type=int, default=5)
    ap.add_argument("--tau", type=float, default=2.0)
    ap.add_argument("--box", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--save", type=Path, default=None,
                    help="write DIR/predictions/<name>_disp.pfm as frsnet evaluate does (for gap_by_region.py)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import frsnet
    from frsnet.api import with_passes
    from frsnet.data.index import IndexDataset
    from frsnet.eval.evaluate import NetworkPredictor
    from frsnet.models.fuse import fuse_batchnorm

    net = frsnet.create_model(args.model, weights=args.weights).eval()
    fuse_batchnorm(net)
    opts = types.SimpleNamespace(scales=set(args.scales), k=args.k, tau=args.tau, box=args.box)
    net.forward = types.MethodType(lambda self, *a, **kw: patched_forward(self, *a, opts=opts, **kw), net)
    label = f"prop s{'/'.join(map(str, args.scales)) or '-'} k{args.k} tau{args.tau} box{args.box}"
    predict = NetworkPredictor(with_passes(net, 2, 2.0))
    if args.save:
        from frsnet.io.pfm import write_pfm

        (args.save / "predictions").mkdir(parents=True, exist_ok=True)
        inner = predict

        def predict(item):
            d = inner(item)
            write_pfm(str(args.save / "predictions" / f"{item['name'].replace('/', '_')}_disp.pfm"), d)
            return d
    with torch.no_grad():
        res = score(predict, IndexDataset(args.root), label)
    fam = res["families"]
    print(f"| {label} | " + " | ".join(f"{fam[f]['epe']:.2f} / {fam[f]['bad3']:.1f} %"
                                       for f in ("Middlebury", "KITTI", "ETH3D", "map")) + f" | {res['seconds']:.0f} |")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
