"""``frsnet pseudo-gt --weights W --data-root KITTI_DIR -o OUT``: dense teacher disparities for stage 3.

For every training pair of a KITTI 2012 or 2015 folder the teacher network predicts a dense
disparity map, written as a KITTI 16-bit PNG (``round(d * 256)``, 0 = none) into a KITTI-style
folder with the same layout, the images linked (or copied) next to it::

    OUT/training/image_2/000000_10.png      -> the original (2015; colored_0/1 for 2012)
    OUT/training/disp_occ_0/000000_10.png   teacher prediction (dense)
    OUT/training/disp_noc_0/000000_10.png   the same map

so ``data: {name: kitti2015, root: OUT}`` trains on it (configs/pseudo_gt.yaml). Paper §4: the
third stage fine-tunes on such pseudo ground truth (AANet's recipe) so that the regions KITTI's
LiDAR never covers (the sky, the top rows) get consistent supervision.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from .common import CLIError, add_device_options, add_model_options, autocast_dtype, fail, resolve_device, resolve_weights
from .guards import check_output_dir, dataset_files, refuse_overwriting_inputs

LAYOUT = {2012: ("colored_0", "colored_1", "disp_occ", "disp_noc"),
          2015: ("image_2", "image_3", "disp_occ_0", "disp_noc_0")}


def add_parser(sub) -> None:
    p = sub.add_parser("pseudo-gt", help="write dense teacher predictions for a KITTI folder (stage-3 pseudo GT)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--data-root", required=True, metavar="KITTI_DIR", help="KITTI 2012 or 2015 root (or its training/)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output root (KITTI layout)")
    p.add_argument("--year", default="auto", choices=["auto", "2012", "2015"], help="KITTI layout (default: detect)")
    p.add_argument("--copy", action="store_true", help="copy the images instead of symlinking them")
    p.add_argument("--overwrite", action="store_true", help="replace existing predictions in OUT")
    add_model_options(p, default_weights="default")
    add_device_options(p)
    p.set_defaults(func=run)


def detect_year(root: Path) -> int:
    base = root / "training" if (root / "training").is_dir() else root
    for year, (lname, *_rest) in LAYOUT.items():
        if (base / lname).is_dir():
            return year
    raise CLIError(f"{root}: neither a KITTI 2015 (training/image_2) nor a KITTI 2012 (training/colored_0) folder")


def _link(src: Path, dst: Path, copy: bool) -> None:
    if dst.exists() or dst.is_symlink():
        return
    if not copy:
        try:
            os.symlink(src.resolve(), dst)
            return
        except OSError:
            pass
    shutil.copy2(src, dst)


def check_destinations(ds, out: Path, year: int, weights) -> None:
    """Before any work: no prediction or image link may replace an input (e.g. ``-o`` = ``--data-root``)."""
    lname, rname, occ, noc = LAYOUT[year]
    dests = [out / sub / lp.name for _n, lp, _rp, _dp, _x in ds.samples for sub in (occ, noc)]
    inputs = [*dataset_files(ds), weights if weights not in (None, "default") else None]
    refuse_overwriting_inputs(dests, inputs, hint="-o must not hold the dataset it reads")


def run(args) -> int:
    import torch

    from frsnet.data.datasets import KITTIDataset
    from frsnet.io.atomic import StagedOutputs
    from frsnet.io.png16 import disparity_to_uint16, encode_png16
    from frsnet.registry import create_model

    try:
        root = Path(args.data_root)
        if not root.is_dir():
            raise CLIError(f"--data-root {root} is not a directory")
        check_output_dir(args.output, "-o")
        year = detect_year(root) if args.year == "auto" else int(args.year)
        device = resolve_device(args.device)
        amp = autocast_dtype(args.precision)
        weights = resolve_weights(args.weights)
        try:
            ds = KITTIDataset(root, year=year, split="trainval")
        except (ValueError, FileNotFoundError) as exc:
            raise CLIError(str(exc)) from None
        check_destinations(ds, Path(args.output) / "training", year, weights)
        try:
            model = create_model(args.model if weights in (None, "default") else None, weights=weights)
            from frsnet.precision import as_precision

            model = as_precision(model.eval(), args.precision)  # bf16 / fp16: channels_last; native: converted
        except (ValueError, FileNotFoundError) as exc:
            raise CLIError(str(exc)) from None
    except CLIError as exc:
        return fail(str(exc))
    model.to(device).eval()
    lname, rname, occ, noc = LAYOUT[year]
    out = Path(args.output) / "training"
    for sub in (lname, rname, occ, noc):
        (out / sub).mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    written = 0
    for i in tqdm(range(len(ds)), desc="pseudo-gt", unit="pair", file=sys.stderr):
        _name, lp, rp, _dp, _extra = ds.samples[i]
        target = out / occ / lp.name
        if target.exists() and not args.overwrite:
            continue
        item = ds[i]
        with torch.no_grad(), (torch.autocast(device.type, dtype=amp) if amp else torch.autocast(device.type, enabled=False)):
            disp = model(item["left"][None].to(device), item["right"][None].to(device))
        d = disp[0, 0].float().cpu().numpy()
        png = encode_png16(disparity_to_uint16(d))
        with StagedOutputs() as staged:  # both maps or neither
            staged.stage(target).write_bytes(png)
            staged.stage(out / noc / lp.name).write_bytes(png)
        _link(lp, out / lname / lp.name, args.copy)
        _link(rp, out / rname / rp.name, args.copy)
        written += 1
    print(f"pseudo-gt: wrote {written} dense maps ({len(ds)} pairs) to {out}")
    return 0
