"""What ``--sgbm-check`` adds to a confidence prediction (issue 17): SGBM's second opinion against the
default inference with the confidence (and with the left-right check), side by side in one run.

Pairs: scikit-image's Motorcycle (500×741) and a KITTI-sized crop of it tiled to 375×1242 (bundled
data only). Median of ``--repeats`` runs taken in turn (``postprocess_cost.interleaved``).

    python scripts/sgbm_check_cost.py --threads 2 --repeats 3
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from postprocess_cost import interleaved, motorcycle  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from frsnet.api import load_model, with_passes
    from frsnet.eval.sgbm import sgbm_opinion
    from frsnet.models.confidence import WithConfidence

    net = with_passes(load_model("frsnet_aa_fast", "default"), 3)
    left, right = motorcycle()
    kitti = tuple(torch.cat([x, x], dim=-1)[..., :375, :1242] for x in (left, right))
    for name, (lft, rgt) in {"Motorcycle 500x741": (left, right), "KITTI size 375x1242": kitti}.items():
        with torch.inference_mode():
            d = net(lft, rgt)
            plain, lr, sg = interleaved([lambda: WithConfidence(net)(lft, rgt),
                                         lambda: WithConfidence(net, lr_check=True)(lft, rgt),
                                         lambda: sgbm_opinion(lft, rgt, d)], args.repeats)
        print(f"{name}: confidence {plain:.2f} s, with --lr-check {lr:.2f} s, SGBM's opinion {sg:.2f} s "
              f"(+{100 * sg / plain:.0f} % / +{100 * sg / lr:.0f} %)", flush=True)


if __name__ == "__main__":
    main()
