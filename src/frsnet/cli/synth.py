"""``frsnet synth OUT --count N --seed S``: write synthetic stereo pairs with exact ground truth.

Layout (read back by ``FolderDataset(OUT, "left/*.png", "right/*.png", "disp/*.pfm")``, which is
also ``build_dataset("folder", OUT, disp_pattern="disp/*.pfm")``)::

    OUT/left/000000.png       8-bit RGB left view
    OUT/right/000000.png      8-bit RGB right view
    OUT/disp/000000.pfm       float32 left-view disparity (px), dense
    OUT/disp_png/000000.png   the same as KITTI-style 16-bit PNG (value = round(256 * d), clipped)
    OUT/noc/000000.png        8-bit mask, 255 = left pixel visible in the right view
    OUT/meta.json             the generator settings

Each pair's five files are written to temporary names and published together (:mod:`frsnet.io.atomic`),
so an interrupted run never leaves a half-written or empty file under a final name; temporaries a
killed run left behind are hidden (the readers skip them) and removed by the next run into OUT.
"""
from __future__ import annotations

import json
import os
import sys

from frsnet.cli.common import CLIError, fail
from frsnet.cli.guards import check_number, check_output_dir


def add_parser(sub) -> None:
    p = sub.add_parser("synth", help="write procedurally generated stereo pairs with exact ground truth")
    p.add_argument("out", metavar="OUT", help="output folder (created)")
    p.add_argument("--count", type=int, default=100, help="number of pairs (default 100)")
    p.add_argument("--seed", type=int, default=0, help="pair i is a function of (seed, i)")
    p.add_argument("--start", type=int, default=0, help="index of the first pair (to extend a set)")
    p.add_argument("--height", type=int, default=256)
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--mode", default="mixed", choices=["layers", "photo", "mixed"])
    p.add_argument("--scene", default=None, choices=["driving", "indoor", "random"],
                   help="layered scene type (default: random choice per pair)")
    p.add_argument("--max-disp", type=float, default=None,
                   help="largest disparity in px (default: 0.2 * width, i.e. 192 at 960 px)")
    p.add_argument("--no-photometric", action="store_true", help="identical photometry in both views")
    p.add_argument("--photos", default="skimage", metavar="SRC",
                   help="photo source: skimage (default), auto (the cache of scripts/fetch_photos.py if "
                        "present), none, or a folder of images")
    p.add_argument("--camera", default="none", choices=["none", "default"],
                   help="camera effects (docs/synthetic.md): none (default) or the default probabilities")
    p.add_argument("--supersample", type=int, default=1, metavar="K",
                   help="render photo pairs at K times the size and reduce both views by KxK block means "
                        "(default 1: off; about K^2 times the render time)")
    p.add_argument("--edge-contrast", type=float, default=0.0, metavar="T",
                   help="photo pairs: merge segments whose shared border has a colour contrast below T "
                        "(0-0.99) on most of it, so depth edges follow the photo's edges (default 0: off)")
    p.add_argument("--street", type=float, default=0.0, metavar="P",
                   help="photo pairs: the fraction (0-1) with a street-like layout: a ground plane to a horizon, "
                        "walls along the road, obstacles standing on the ground (default 0: off)")
    p.add_argument("--objects", default="none", metavar="SRC",
                   help="photo pairs: paste photographed cut-out objects in front (docs/synthetic.md): none "
                        "(default), auto (the cache of scripts/fetch_objects.py if present) or a folder of RGBA PNGs")
    p.set_defaults(func=run)


MAX_SIDE = 16384  # larger renders would need tens of GiB


def _check(args) -> None:
    check_number("--count", args.count, low=1, integer=True)
    check_number("--start", args.start, low=0, integer=True)
    check_number("--seed", args.seed, low=0, integer=True)
    check_number("--height", args.height, low=4, high=MAX_SIDE, integer=True)
    check_number("--width", args.width, low=4, high=MAX_SIDE, integer=True)
    check_number("--supersample", args.supersample, low=1, high=8, integer=True)
    check_number("--edge-contrast", args.edge_contrast, low=0, high=0.99)
    check_number("--street", args.street, low=0, high=1)
    check_number("--max-disp", args.max_disp, low=0, low_open=True, high=args.width)
    check_output_dir(args.out, "OUT")


def _write_pair(dirs: dict, stem: str, s) -> bool:
    """Publish one pair's five files together; returns whether the PNG disparity saturated."""
    import numpy as np
    from PIL import Image

    from frsnet.io.atomic import StagedOutputs
    from frsnet.io.pfm import write_pfm

    png = np.clip(np.round(s.disp * 256.0), 0, 65535).astype(np.uint16)
    with StagedOutputs() as out:
        Image.fromarray(np.round(s.left * 255).astype(np.uint8)).save(
            out.stage(os.path.join(dirs["left"], stem + ".png")), format="PNG")
        Image.fromarray(np.round(s.right * 255).astype(np.uint8)).save(
            out.stage(os.path.join(dirs["right"], stem + ".png")), format="PNG")
        write_pfm(out.stage(os.path.join(dirs["disp"], stem + ".pfm")), s.disp)
        Image.fromarray(png).save(out.stage(os.path.join(dirs["disp_png"], stem + ".png")), format="PNG")
        Image.fromarray(s.noc.astype(np.uint8) * 255).save(
            out.stage(os.path.join(dirs["noc"], stem + ".png")), format="PNG")
    return bool((s.disp * 256.0 > 65535.5).any())


def run(args) -> int:
    from tqdm import tqdm

    from frsnet.data.synthetic import SyntheticStereoDataset
    from frsnet.io.atomic import atomic_write_bytes, clean_stale_temps

    try:
        _check(args)
    except CLIError as exc:
        return fail(str(exc))
    try:
        ds = SyntheticStereoDataset((args.height, args.width), length=args.start + args.count, seed=args.seed,
                                    mode=args.mode, max_disp=args.max_disp, scene=args.scene,
                                    photometric=not args.no_photometric, photos=args.photos,
                                    camera=args.camera, supersample=args.supersample,
                                    edge_contrast=args.edge_contrast, objects=args.objects, street=args.street)
    except (ValueError, FileNotFoundError) as exc:
        msg = str(exc)
        if "objects" in msg.lower():
            return fail(f"--objects {args.objects}: {exc}")
        return fail(f"--photos {args.photos}: {exc}" if "photo" in msg.lower() else msg)
    dirs = {k: os.path.join(args.out, k) for k in ("left", "right", "disp", "disp_png", "noc")}
    for d in dirs.values():
        os.makedirs(d, exist_ok=True)
        clean_stale_temps(d)
    clean_stale_temps(args.out)
    meta = {"generator": "frsnet.data.synthetic", "seed": args.seed, "start": args.start, "count": args.count,
            "height": args.height, "width": args.width, "mode": args.mode, "scene": args.scene,
            "max_disp": ds.max_disp, "photometric": not args.no_photometric, "supersample": args.supersample,
            "edge_contrast": args.edge_contrast, "objects": ds.objects, "street": args.street,
            "disparity": "left view, px, x_right = x_left - d"}
    atomic_write_bytes(os.path.join(args.out, "meta.json"), (json.dumps(meta, indent=2) + "\n").encode())
    clipped = 0
    for i in tqdm(range(args.start, args.start + args.count), desc="synth", unit="pair"):
        clipped += _write_pair(dirs, f"{i:06d}", ds.sample(i))
    print(f"wrote {args.count} pairs to {args.out}")
    if clipped:
        print(f"frsnet: warning: disparities above 255.996 px saturate in disp_png/ for {clipped} pair(s); "
              "disp/*.pfm has the full values", file=sys.stderr)
    return 0
