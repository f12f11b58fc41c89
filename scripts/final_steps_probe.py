"""Probe variants of the final steps (occlusion fill, guided median) on cached devval maps.

The network runs once per pair (two passes, edge propagation on, fill and median off) and its maps are
cached under ``--cache`` (``NAME.npz``: ``disp`` the left map, ``seed`` the half-size pass it started
from, ``right`` the right view's map from the mirrored pair when ``--right``); each variant then
re-runs only the cheap final steps on the cache and is scored as ``scripts/devval_score.py`` scores
(families pooled over valid pixels). One setting for every pair: validation only, nothing per image.

    OMP_NUM_THREADS=1 python scripts/final_steps_probe.py --weights src/frsnet/weights/frsnet_aa_fast.safetensors \\
        --cache runs/probe_cache/bundled --right --variants default conf1 lr1 --json out.json

Variants (the shipped local search unless ``--no-search``, then fill and median, on the cached map):

* ``default`` — the shipped steps (:func:`fill_occlusions`, :func:`guided_median`);
* ``confA`` — the median's neighbour weights times ``c(q)^A``, ``c`` the confidence of
  :class:`frsnet.models.confidence.WithConfidence` (photometric, ZNCC, two passes) of the filled map;
* ``lrT`` — the occluded pixels are those whose left-right difference exceeds ``T`` px (or whose match
  leaves the image), instead of the map's own visibility; ``lrorT`` the union of both masks;
* ``lrconfT`` — ``default``, with the median's weights times the left-right term ``exp(−diff / T)``;
* ``A+B`` — a mask variant with a weight variant (e.g. ``lror3+lrconf2``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from devval_score import score  # noqa: E402

from frsnet.data.index import IndexDataset  # noqa: E402


def cache_maps(weights: str, model: str, ds: IndexDataset, cache: Path, right: bool, right_half: bool) -> None:
    import frsnet
    from frsnet.api import set_final_steps, with_passes
    from frsnet.models.confidence import right_disparity
    from frsnet.models.fuse import fuse_batchnorm

    net = frsnet.create_model(model, weights=weights).eval()
    fuse_batchnorm(net)
    set_final_steps(net, edges=True, occlusions=False, median=False, search=False)
    two = with_passes(net, 2, 2.0).eval()
    cache.mkdir(parents=True, exist_ok=True)
    for i in range(len(ds)):
        item = ds[i]
        path = cache / f"{item['name'].replace('/', '_')}.npz"
        have = set(np.load(path).files) if path.exists() else set()
        want = {"disp", "seed"} | ({"right"} if right else set()) | ({"right_half"} if right_half else set())
        if want <= have:
            continue
        out = dict(np.load(path)) if have else {}
        left, rgt = item["left"][None].float(), item["right"][None].float()
        with torch.inference_mode():
            if "disp" not in out:
                disp, seed = two.forward_with_seed(left, rgt)
                out.update(disp=disp[0, 0].numpy(), seed=seed[0, 0].numpy())
            if right and "right" not in out:
                out["right"] = right_disparity(two, left, rgt)[0, 0].numpy()
            if right_half and "right_half" not in out:  # the half-size pass alone on the mirrored pair
                out["right_half"] = right_disparity(two.seed, left, rgt)[0, 0].numpy()
        np.savez(path, **out)
        print(f"cached {item['name']}", flush=True)


def variant(name: str, right_key: str = "right", search: bool = True):
    """``name`` → ``(cached maps, item) -> (H, W) px`` (the module doc)."""
    from frsnet.models.confidence import DISP_SCALE_PX, PHOTO_SCALE, ZNCC_FLOOR, lr_difference, photometric_error, zncc
    from frsnet.models.guided_median import guided_median
    from frsnet.models.local_search import local_search
    from frsnet.models.occlusion_fill import dilate_rows, fill_background, fill_left_border, fill_occlusions, occlusion_mask

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(a)[None, None].float()

    parts = name.split("+")
    mask_part = next((q for q in parts if q.startswith("lr") and not q.startswith("lrconf")), None)
    weight_part = next((q for q in parts if q.startswith("conf") or q.startswith("lrconf")), None)

    def run(maps: dict, item: dict) -> np.ndarray:
        left, right = item["left"][None].float(), item["right"][None].float()
        disp = t(maps["disp"])
        if search:
            disp = local_search(disp, left, right)
        extra = None
        if mask_part is not None:
            tau = float(mask_part[4:] if mask_part.startswith("lror") else mask_part[2:])
            diff, _ = lr_difference(disp, t(maps[right_key]))
            disp = fill_left_border(disp)
            mask = diff > tau
            if mask_part.startswith("lror"):
                mask = mask | occlusion_mask(disp)
            disp = fill_background(disp, dilate_rows(mask, 1))
        else:
            disp = fill_occlusions(disp)
        if weight_part is not None and weight_part.startswith("conf"):
            alpha = float(weight_part[4:])
            log = torch.log(torch.exp(-photometric_error(left, right, disp) / PHOTO_SCALE).clamp(min=1e-12))
            log = log + torch.log(zncc(left, right, disp).clamp(min=ZNCC_FLOOR))
            log = log + torch.log(torch.exp(-(disp - t(maps["seed"])).abs() / DISP_SCALE_PX).clamp(min=1e-12))
            extra = torch.exp(alpha * log / 3)
        elif weight_part is not None:
            diff, _ = lr_difference(disp, t(maps[right_key]))
            extra = torch.exp(-diff.clamp(max=50) / float(weight_part[6:]))
        return guided_median(disp, left, neighbour_weight=extra)[0, 0].numpy()

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/devval")
    ap.add_argument("--model", default="frsnet_aa_fast")
    ap.add_argument("--weights", required=True)
    ap.add_argument("--cache", type=Path, required=True, help="folder of the cached maps (made if missing)")
    ap.add_argument("--right", action="store_true", help="also cache the right view's map (lr variants)")
    ap.add_argument("--right-half", action="store_true",
                    help="also cache the right view's map from the half-size pass alone (a quarter of the cost)")
    ap.add_argument("--right-key", default="right", choices=["right", "right_half"],
                    help="which cached right-view map the lr variants use")
    ap.add_argument("--variants", nargs="+", default=["default"])
    ap.add_argument("--no-search", action="store_false", dest="search",
                    help="leave out the local search (the default pipeline before session 18)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = IndexDataset(args.root)
    cache_maps(args.weights, args.model, ds, args.cache, args.right, args.right_half)
    results = []
    for name in args.variants:
        run = variant(name, args.right_key, args.search)

        def predict(item, run=run):
            return run(dict(np.load(args.cache / f"{item['name'].replace('/', '_')}.npz")), item)

        res = score(predict, ds, name if args.right_key == "right" else f"{name} ({args.right_key})")
        results.append(res)
        f = res["families"]
        print(f"| {res['label']} | {f['Middlebury']['bad3']:.2f} | {f['KITTI']['d1']:.2f} | {f['ETH3D']['bad3']:.2f} | "
              f"{f['map']['bad3']:.2f} | {f['Middlebury']['bad1']:.1f} | {res['seconds']:.0f} s |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
