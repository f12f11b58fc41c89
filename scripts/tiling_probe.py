"""How close tiled prediction is to the whole image, against the halo; and how far one output pixel
reaches (docs/scaling.md).

    python scripts/tiling_probe.py --halos 96 192 288 --tile 288 384 --extent 960

Part 1: the bundled model (two passes) on scikit-image's Motorcycle pair, whole and in tiles of
``--tile`` px with each halo: mean / 99th percentile / max absolute difference (px).
Part 2 (``--extent N``): :func:`frsnet.models.tiling.gradient_extent` of the seeded full-resolution
pass on a random N x N pair: rows/columns holding 90 … 99.99 % of one pixel's gradient.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import torch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--halos", type=int, nargs="+", default=[96, 192, 288])
    ap.add_argument("--tile", type=int, nargs=2, default=[288, 384], metavar=("H", "W"))
    ap.add_argument("--extent", type=int, default=0, metavar="N", help="also measure the gradient extent at N x N")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from skimage import data

    from frsnet.api import load_model, with_passes
    from frsnet.models.tiling import Tiled, gradient_extent

    net = load_model(args.model)
    inner = with_passes(net, 2)
    l, r, _ = data.stereo_motorcycle()
    left, right = (torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255 for x in (l, r))
    res = {"model": args.model, "size": list(l.shape[:2]), "tile": args.tile, "halos": {}}
    with torch.no_grad():
        t0 = time.perf_counter()
        whole = inner(left, right)
        print(f"whole {l.shape[1]}x{l.shape[0]}: {time.perf_counter() - t0:.1f} s", flush=True)
        for halo in args.halos:
            tiled = Tiled(inner, tile=tuple(args.tile), halo=halo)
            t0 = time.perf_counter()
            out = tiled(left, right)
            dt = time.perf_counter() - t0
            d = (out - whole).abs().flatten()
            row = {"tiles": len(tiled.last_tiles), "mean": float(d.mean()), "p99": float(d.quantile(0.99)),
                   "max": float(d.max()), "time_s": dt}
            res["halos"][halo] = row
            print(f"halo {halo}: {row['tiles']} tiles, mean {row['mean']:.5f} px, p99 {row['p99']:.4f}, "
                  f"max {row['max']:.3f}, {dt:.1f} s", flush=True)
    if args.extent:
        scale = inner.init_scale
        ext = gradient_extent(net, (args.extent, args.extent), seed=20.0, init_scale=scale,
                              generator=torch.Generator().manual_seed(0), masses=(0.9, 0.99, 0.999, 0.9999))
        res["extent"] = {"size": args.extent, "init_scale": scale, **ext}
        print("gradient extent:", json.dumps(ext), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
