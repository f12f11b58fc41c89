"""``frsnet synth OUT --count N --seed S``: write synthetic stereo pairs with exact ground truth.

Layout (read back by ``FolderDataset(OUT, "left/*.png", "right/*.png", "disp/*.pfm")``, which is
also ``build_dataset("folder", OUT, disp_pattern="disp/*.pfm")``)::

    OUT/left/000000.png       8-bit RGB left view
    OUT/right/000000.png      8-bit RGB right view
    OUT/disp/000000.pfm       float32 left-view disparity (px), dense
    OUT/disp_png/000000.png   the same as KITTI-style 16-bit PNG (value = round(256 * d), clipped)
    OUT/noc/000000.png        8-bit mask, 255 = left pixel visible in the right view
    OUT/meta.json             the generator settings
"""
from __future__ import annotations

import json
import os

from frsnet.cli.common import fail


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
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np
    from PIL import Image
    from tqdm import tqdm

    from frsnet.data.synthetic import SyntheticStereoDataset
    from frsnet.io.pfm import write_pfm

    if args.count < 1:
        return fail(f"--count must be >= 1, got {args.count}")
    if args.start < 0:
        return fail(f"--start must be >= 0, got {args.start}")
    if args.height < 4 or args.width < 4:
        return fail(f"--height/--width must be >= 4, got {args.height}x{args.width}")
    if args.max_disp is not None and args.max_disp <= 0:
        return fail(f"--max-disp must be > 0, got {args.max_disp}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        return fail(f"output {args.out!r} exists and is not a folder")
    ds = SyntheticStereoDataset((args.height, args.width), length=args.start + args.count, seed=args.seed,
                                mode=args.mode, max_disp=args.max_disp, scene=args.scene,
                                photometric=not args.no_photometric)
    dirs = {k: os.path.join(args.out, k) for k in ("left", "right", "disp", "disp_png", "noc")}
    for d in dirs.values():
        os.makedirs(d, exist_ok=True)
    meta = {"generator": "frsnet.data.synthetic", "seed": args.seed, "start": args.start, "count": args.count,
            "height": args.height, "width": args.width, "mode": args.mode, "scene": args.scene,
            "max_disp": ds.max_disp, "photometric": not args.no_photometric,
            "disparity": "left view, px, x_right = x_left - d"}
    with open(os.path.join(args.out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=2)
    for i in tqdm(range(args.start, args.start + args.count), desc="synth", unit="pair"):
        s = ds.sample(i)
        stem = f"{i:06d}"
        Image.fromarray(np.round(s.left * 255).astype(np.uint8)).save(os.path.join(dirs["left"], stem + ".png"))
        Image.fromarray(np.round(s.right * 255).astype(np.uint8)).save(os.path.join(dirs["right"], stem + ".png"))
        write_pfm(os.path.join(dirs["disp"], stem + ".pfm"), s.disp)
        png = np.clip(np.round(s.disp * 256.0), 0, 65535).astype(np.uint16)
        Image.fromarray(png).save(os.path.join(dirs["disp_png"], stem + ".png"))
        Image.fromarray(s.noc.astype(np.uint8) * 255).save(os.path.join(dirs["noc"], stem + ".png"))
    print(f"wrote {args.count} pairs to {args.out}")
    return 0
