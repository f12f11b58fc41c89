"""Street-like photo pairs beside the default ones, and how driving-like each kind's geometry is.

Renders ``--count`` photo pairs per layout (``street=0`` and ``street=1``, same seeds and photos) and
writes a figure (left views and disparities, one row per pair) to ``--out``; prints, for each layout
and for the KITTI pairs of ``--devval`` (ground truth, valid pixels only), two figures of the geometry:

* ``corr(y, d)``: the correlation between the row and the disparity over a pair's pixels (a road
  under a camera: strongly positive), mean over pairs;
* ``bottom / top``: the median disparity of the bottom fifth of the rows with ground truth over
  that of their top fifth, median over pairs;
* ``corr(y, d), bottom half``: the first figure over the bottom half of the rows only (KITTI's LiDAR
  ground truth covers about the lower 60 %, so this is where the three compare like for like).

    python scripts/street_examples.py --out docs/img/street_pairs.png --devval ../shared/devval
"""
from __future__ import annotations

import argparse
import os

import numpy as np


def geometry(disp: np.ndarray, valid: np.ndarray) -> tuple[float, float, float]:
    """``(corr(y, d), bottom-fifth / top-fifth median disparity, corr(y, d) in the bottom half)`` over
    ``valid`` pixels of ``disp`` ``(H, W)``."""
    ys = np.broadcast_to(np.arange(disp.shape[0])[:, None], disp.shape)
    corr = float(np.corrcoef(ys[valid], disp[valid])[0, 1])
    rows = np.nonzero(valid.any(axis=1))[0]  # KITTI's LiDAR leaves the top third without ground truth
    fifth = max(1, len(rows) // 5)
    top, bottom = rows[:fifth], rows[-fifth:]
    ratio = np.median(disp[bottom][valid[bottom]]) / max(np.median(disp[top][valid[top]]), 1e-3)
    low = valid.copy()
    low[: disp.shape[0] // 2] = False  # the bottom half, where KITTI has ground truth too
    corr_low = float(np.corrcoef(ys[low], disp[low])[0, 1])
    return corr, float(ratio), corr_low


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/img/street_pairs.png")
    ap.add_argument("--count", type=int, default=4, help="pairs per layout in the figure (default 4)")
    ap.add_argument("--stats", type=int, default=48, help="pairs per layout for the figures (default 48)")
    ap.add_argument("--devval", default=None, help="the devval folder, for the KITTI row of the table")
    args = ap.parse_args()

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from frsnet.data.synthetic import SyntheticStereoDataset

    n = max(args.count, args.stats)
    sets = {}  # each layout's pairs, rendered once for the table and the figure
    for name, p in (("default layout", 0.0), ("street layout", 1.0)):
        ds = SyntheticStereoDataset((192, 384), length=n, seed=3, mode="photo", max_disp=[8, 128], photos="auto",
                                    supersample=2, street=p)
        sets[name] = [ds.sample(i) for i in range(n)]
    print("| pairs | corr(y, d) | bottom / top | corr(y, d), bottom half |\n|---|---|---|---|")
    for name, pairs in sets.items():
        g = np.array([geometry(s.disp, np.ones_like(s.noc)) for s in pairs[:args.stats]])
        print(f"| {name} ({args.stats}, synthetic 192x384) | {g[:, 0].mean():.2f} | {np.median(g[:, 1]):.1f} | {g[:, 2].mean():.2f} |")
    if args.devval:
        from frsnet.data.index import read_index_disparity, read_manifest

        g = np.array([geometry(*read_index_disparity(e.gt, e.decoding))
                      for e in read_manifest(os.path.join(args.devval, "INDEX.tsv")) if "kitti" in e.name.lower()])
        print(f"| devval KITTI ({len(g)}, ground truth) | {g[:, 0].mean():.2f} | {np.median(g[:, 1]):.1f} | "
              f"{g[:, 2].mean():.2f} |")

    fig, ax = plt.subplots(args.count, 4, figsize=(16, 2.2 * args.count))
    for c, (name, pairs) in enumerate(sets.items()):
        for r, s in enumerate(pairs[:args.count]):
            ax[r, 2 * c].imshow(s.left)
            ax[r, 2 * c + 1].imshow(s.disp, cmap="magma", vmin=0)
            if r == 0:
                ax[r, 2 * c].set_title(f"{name}: left")
                ax[r, 2 * c + 1].set_title(f"{name}: disparity")
    for a in ax.ravel():
        a.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=40)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
