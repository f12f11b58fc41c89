"""Do depth edges sit on image edges? Real pairs with dense ground truth against synthetic photo pairs.

For every horizontal pixel border where the ground-truth disparity jumps by more than ``--jump`` px
(both pixels valid), the left image's colour contrast there (:func:`border_contrast`, the largest
channel's difference, images in [0, 1]; the largest value within one pixel of the border, so an
image edge one pixel off the depth edge still counts). Prints the share of such borders with a
contrast below 0.02 and 0.05 and the median, for the real pairs of ``--root`` that have adjacent
valid pixels (in practice the Middlebury ones; KITTI and ETH3D are too sparse) and for
``--pairs`` synthetic photo pairs per ``--edge-contrast`` value (docs/synthetic.md):

    python scripts/edge_contrast_stats.py --root ../shared/devval --edge-contrast 0 0.01 0.015 0.02

Validation data are only measured here, never trained on.
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.ndimage import maximum_filter

from frsnet.data.synthetic import photos as P
from frsnet.data.synthetic.single_photo import border_contrast, generate_photo


def edge_contrasts(img: np.ndarray, disp: np.ndarray, valid: np.ndarray, jump: float) -> np.ndarray:
    """Contrast ``(N,)`` at the horizontal depth-edge borders of one ``(H, W, 3)`` image in [0, 1]."""
    dx, _ = border_contrast(img, 1)
    dx = maximum_filter(dx, 3)
    edge = (np.abs(np.diff(disp, axis=1)) > jump) & valid[:, 1:] & valid[:, :-1]
    return dx[edge]


def summary(label: str, values: list[np.ndarray], pairs: int) -> None:
    v = np.concatenate(values) if values else np.zeros(0)
    if v.size == 0:
        return
    print(f"| {label} | {pairs} | {v.size / pairs:.0f} | {100 * (v < 0.02).mean():.1f} | "
          f"{100 * (v < 0.05).mean():.1f} | {np.median(v):.3f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=None, help="an index dataset with real pairs (e.g. ../shared/devval)")
    ap.add_argument("--edge-contrast", type=float, nargs="+", default=[0.0, 0.015])
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--size", type=int, nargs=2, default=[192, 384])
    ap.add_argument("--supersample", type=int, default=2)
    ap.add_argument("--photos", default="auto")
    ap.add_argument("--jump", type=float, default=2.0)
    args = ap.parse_args()
    print("| pairs | n | depth-edge borders / pair | contrast < 0.02 (%) | < 0.05 (%) | median |")
    print("|---|---|---|---|---|---|")
    if args.root:
        from frsnet.data.index import IndexDataset
        ds = IndexDataset(args.root)
        groups: dict[str, tuple[list, int]] = {}
        for i in range(len(ds)):
            it = ds[i]
            img = it["left"].permute(1, 2, 0).numpy().astype(np.float32)
            img = img / 255.0 if img.max() > 2 else img
            v = edge_contrasts(img, it["disp"][0].numpy(), it["valid"][0].numpy(), args.jump)
            vals, n = groups.get(it["group"], ([], 0))
            groups[it["group"]] = (vals + [v], n + 1)
        for g, (vals, n) in groups.items():
            if sum(x.size for x in vals):
                summary(g, vals, n)
    photos = P.photos_for(P.photo_source(args.photos))
    for t in args.edge_contrast:
        rng = np.random.default_rng(0)
        vals = []
        for _ in range(args.pairs):
            draw = photos.draw(rng, 1) if isinstance(photos, P.PhotoFolder) else photos
            s = generate_photo(rng, *args.size, max_disp=float(rng.uniform(8, 128)), photos=draw,
                               antialias=isinstance(photos, P.PhotoFolder), supersample=args.supersample,
                               edge_contrast=t)
            vals.append(edge_contrasts(s.left, s.disp, np.ones(s.disp.shape, bool), args.jump))
        summary(f"synthetic photo, edge_contrast {t}", vals, args.pairs)


if __name__ == "__main__":
    main()
