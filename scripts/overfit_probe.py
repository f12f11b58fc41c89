"""Learning-efficiency probe (issue 12): fit a few fixed synthetic pairs and watch every iCFR output.

Trains ``--model`` from random init (or ``--init``) on ``--pairs`` fixed synthetic pairs, and every
``--every`` steps prints, for each training-time prediction, its EPE against the ground truth brought
to its grid (area mean), in full-resolution px, over the same pairs. So one sees which stage of the
coarse-to-fine chain holds the final error up.

    OMP_NUM_THREADS=1 python scripts/overfit_probe.py --steps 300 --size 96 192 --max-disp 32
"""
from __future__ import annotations

import argparse
import time

import torch

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.registry import create_model
from frsnet.train.loss import MultiScaleLoss, resize_ground_truth, valid_mask
from frsnet.train.trainable import select_trainable


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--init", default=None, help="weights to start from (default: random init)")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--size", type=int, nargs=2, default=[96, 192])
    ap.add_argument("--max-disp", type=float, default=32)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--clip", type=float, default=10.0)
    ap.add_argument("--weights", default="coarse05", choices=["default", "coarse05", "uniform"])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--bn-eval", action="store_true", help="BatchNorm in eval mode (running stats)")
    ap.add_argument("--beta", type=float, default=1.0, help="Huber transition, px of each scale (0 = L1)")
    ap.add_argument("--ce-weight", type=float, default=0.0,
                    help="the loss's distribution term on the heads' scores (frsnet.train.loss; 0 = off)")
    ap.add_argument("--mode", default="mixed", help="synthetic mode of the fixed pairs")
    ap.add_argument("--train-only", default=None, metavar="PREFIX",
                    help="train only the parameters whose name starts with PREFIX (e.g. refinement)")
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    model = create_model(args.model, weights=args.init)
    ds = SyntheticStereoDataset(tuple(args.size), length=args.pairs, seed=args.seed, mode=args.mode,
                                max_disp=args.max_disp)
    items = [ds[i] for i in range(args.pairs)]
    L = torch.stack([it["left"] for it in items]); R = torch.stack([it["right"] for it in items])
    G = torch.stack([it["disp"] for it in items]); V = torch.stack([it["valid"] for it in items])
    model.train()
    preds = model(L[:2], R[:2])
    tags = [p.tag for p in preds]
    w = {}
    if args.weights == "coarse05":
        w = {t: (0.5 if "/" not in t else 0.2) for t in tags if t.startswith("head@") and not t.startswith("head@3")}
    elif args.weights == "uniform":
        w = {t: 1.0 for t in tags}
    loss_fn = MultiScaleLoss(w, max_disp=float(model.max_disparity), beta=args.beta, ce_weight=args.ce_weight)
    if args.train_only:  # the others keep no gradient, so Adam leaves them as they are
        select_trainable(model, [args.train_only])
    opt = torch.optim.Adam(model.parameters(), args.lr)
    gen = torch.Generator().manual_seed(1)

    def probe(step: int, extra: str) -> None:
        model.train()  # the outputs of every stage exist only in train mode
        if args.bn_eval:
            _bn_eval(model)
        with torch.no_grad():
            out = model(L, R)
        mask = valid_mask(G, V, float(model.max_disparity))
        cols = []
        for p in out:
            g, m = resize_ground_truth(G, mask, p.factor, "area")
            e = ((p.disp - g).abs() * p.factor)[m].mean()
            cols.append(f"{p.tag}={float(e):.2f}")
        final = out[-1]  # full resolution: its bad-1 (% of valid px with error > 1 px)
        bad1 = 100.0 * float(((final.disp - G).abs() > 1.0)[mask].float().mean())
        cols.append(f"bad1={bad1:.1f}%")
        print(f"step {step:4d} {extra} | " + " ".join(cols), flush=True)

    t0 = time.time()
    probe(0, "")
    for step in range(1, args.steps + 1):
        model.train()
        if args.bn_eval:
            _bn_eval(model)
        idx = torch.randperm(args.pairs, generator=gen)[: args.batch]
        out = model(L[idx], R[idx])
        loss, _ = loss_fn(out, G[idx], V[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gn = torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip if args.clip > 0 else 1e9)
        opt.step()
        if step % args.every == 0:
            probe(step, f"loss {float(loss.detach()):7.3f} gn {float(gn.detach()):6.1f} {time.time() - t0:5.0f}s")


def _bn_eval(model: torch.nn.Module) -> None:
    for m in model.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.eval()


if __name__ == "__main__":
    main()
