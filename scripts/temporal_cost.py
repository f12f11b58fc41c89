"""What linking video frames costs beside the network: the motion estimate, moving the previous frame
and the temporal filter (``frsnet.models.temporal``), against the default inference of one frame.

Times (medians of ``--repeats`` runs after a warm-up, in turn) at 320x512 (the video probe), KITTI 384x1248 and HD
1080x1920 on a synthetic panning pair; the network (the default three passes and final steps of the
bundled ``frsnet_aa_fast``) at KITTI size only.

    python scripts/temporal_cost.py --repeats 5
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from frsnet.api import load_model, with_passes
from frsnet.data.synthetic.dataset import generate
from frsnet.data.synthetic.sequence import pan_sequence
from frsnet.models.temporal import TemporalFilter, estimate_shift, shift_map
from frsnet.registry import DEFAULT_PASSES

from postprocess_cost import interleaved  # scripts/ is on the path when run as a script


def to_t(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    flt = TemporalFilter()
    for h, w in [(320, 512), (384, 1248), (1080, 1920)]:
        big = generate(np.random.default_rng(0), h + 2, w + 16, "layers", 0.1 * w)
        a, b = pan_sequence(big, 2, (h, w), (1, 8))
        la, lb, rb = to_t(a.left), to_t(b.left), to_t(b.right)
        disp = torch.from_numpy(b.disp)[None, None]
        prev = torch.from_numpy(a.disp)[None, None]

        def link():
            shift = estimate_shift(la, lb)
            p, seen = shift_map(prev, shift)
            pl, _ = shift_map(la, shift)
            return flt(disp, lb, rb, p, pl, seen)

        with torch.inference_mode():
            t_shift, t_link = interleaved([lambda: estimate_shift(la, lb), link], args.repeats)
            line = f"{h}x{w}: motion estimate {t_shift:.3f} s, motion + moving + filter {t_link:.3f} s"
            if (h, w) == (384, 1248):
                net = with_passes(load_model("frsnet_aa_fast", "default"), DEFAULT_PASSES)
                (t_net,) = interleaved([lambda: net(lb, rb)], max(1, args.repeats // 2))
                line += f"; the default inference {t_net:.3f} s (linking: {t_link / t_net * 100:.1f} % of it)"
        print(line, flush=True)


if __name__ == "__main__":
    main()
