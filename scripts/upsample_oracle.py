"""Can the guided up-sampler learn edge-aware ×2 up-sampling at all? The oracle task, isolated.

The in-network leg (docs/model-card.md, session 13) left the guided maps within ~0.05 px of bilinear.
This trains one ``GuidedUpsample`` alone on the task it exists for, with everything else fixed: the
ground truth area-pooled to 1/(2s) is up-sampled to 1/s, guided by the bundled extractor's left features
at 1/s, against the ground truth area-pooled to 1/s. Synthetic photo pairs (the campaign's data, seed
distinct from training), 192×384; the features are computed once. Reports EPE / bad-1 (px of 1/s) of
bilinear and guided on held-out pairs, all pixels and within 2 cells of a depth edge, before and after.

    OMP_NUM_THREADS=1 python scripts/upsample_oracle.py --scale 3 6 12 --pairs 96 --steps 300 \
        --save runs/avg/oracle_upsamplers.safetensors

``--save`` writes the trained modules as ``upsamplers.<s>.*`` tensors, to put into a guided model
(``create_model(..., upsample="guided", warm_start=True)`` then ``load_state_dict(strict=False)``).
"""
from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

import frsnet
from frsnet.data.synthetic.dataset import SyntheticStereoDataset
from frsnet.models.refinement import upsample_disparity
from frsnet.models.upsample import GuidedUpsample
from frsnet.train.loss import edge_weights, resize_ground_truth


def pool(d: torch.Tensor, k: int) -> torch.Tensor:
    """Dense ``(B, 1, H, W)`` px → area mean over ``k × k`` blocks, px of that scale (the loss's GT)."""
    return resize_ground_truth(d, torch.ones_like(d, dtype=torch.bool), k, "area")[0]


def edge_mask(gt: torch.Tensor, cells: int = 2, jump: float = 1.0) -> torch.Tensor:
    """Cells within ``cells`` of a jump of more than ``jump`` px between neighbours (the loss's edges)."""
    return edge_weights(gt, torch.ones_like(gt, dtype=torch.bool), 1.0, cells, jump) > 1


def scores(pred: torch.Tensor, gt: torch.Tensor, edges: torch.Tensor) -> str:
    err = (pred - gt).abs()
    return (f"EPE {err.mean():.3f} / bad-1 {100 * (err > 1).float().mean():.2f} %, "
            f"edges EPE {err[edges].mean():.3f} / bad-1 {100 * (err[edges] > 1).float().mean():.2f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, nargs="+", default=[3], choices=(3, 6, 12))
    ap.add_argument("--save", help="write the trained up-samplers (upsamplers.<s>.*) to this .safetensors")
    ap.add_argument("--pairs", type=int, default=96, help="training pairs (plus a quarter held out)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=9000)
    args = ap.parse_args()
    torch.manual_seed(0)
    net = frsnet.create_model("frsnet_aa_fast", weights="default").eval()
    n_val = max(8, args.pairs // 4)
    ds = SyntheticStereoDataset(size=(192, 384), length=args.pairs + n_val, seed=args.seed, mode="photo",
                                max_disp=(8, 128), photos="auto", supersample=2)
    feats = {s: [] for s in args.scale}
    gts = []
    t0 = time.perf_counter()
    with torch.no_grad():
        for i in range(len(ds)):
            item = ds[i]
            out = net.extractor((item["left"][None] - net.mean) / net.std)
            for s in args.scale:
                feats[s].append(out[s])
            gts.append(item["disp"][None])
    gt_full = torch.cat(gts)
    print(f"{len(ds)} pairs, features in {time.perf_counter() - t0:.0f} s")
    state = {}
    for s in args.scale:
        state.update({f"upsamplers.{s}.{k}": v for k, v in train_one(s, torch.cat(feats[s]), gt_full, args).items()})
    if args.save:
        from safetensors.torch import save_file

        save_file({k: v.contiguous() for k, v in state.items()}, args.save)
        print(f"wrote {args.save}")


def train_one(s: int, feats: torch.Tensor, gt_full: torch.Tensor, args) -> dict:
    """Train one up-sampler for scale ``s`` on the oracle task; print the scores; return its state."""
    fine, coarse = pool(gt_full, s), pool(gt_full, 2 * s)
    tr, va = slice(0, args.pairs), slice(args.pairs, None)
    edges = edge_mask(fine[va])
    bil = upsample_disparity(coarse[va], tuple(fine.shape[-2:]))
    up = GuidedUpsample(feats.shape[1])
    opt = torch.optim.Adam(up.parameters(), lr=args.lr)
    print(f"\nscale 1/{s}, features {tuple(feats.shape)}")
    with torch.no_grad():
        print("bilinear        :", scores(bil, fine[va], edges))
    g = torch.Generator().manual_seed(1)
    t0 = time.perf_counter()
    for step in range(1, args.steps + 1):
        idx = torch.randint(0, args.pairs, (args.batch,), generator=g)
        loss = F.smooth_l1_loss(up(coarse[tr][idx], feats[tr][idx]), fine[tr][idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % max(1, args.steps // 5) == 0:
            with torch.no_grad():
                print(f"guided, step {step:4d}:", scores(up(coarse[va], feats[va]), fine[va], edges),
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return {k: v.detach() for k, v in up.state_dict().items()}


if __name__ == "__main__":
    main()
