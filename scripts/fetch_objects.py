"""Fetch photographed cut-out objects for the synthetic generator from Tux Paint's stamps (Debian).

    python scripts/fetch_objects.py [--out DIR] [--keep-work]

``apt-get download tuxpaint-stamps-default`` (nothing is installed), ``dpkg-deb -x``, and every
stamp PNG with a silhouette is a candidate: RGBA (or grey/palette with transparency), a shorter side
of at least ``--min-side`` px, between 10 and 90 % of its box opaque. Left out: ``symbols/``
(letters, money, chess, music), ``cartoon`` folders and stamps shipped as SVG too (drawings).
Each kept stamp is written as an RGBA PNG (longer side at most ``--max-side`` px) to
``$FRSNET_OBJECT_DIR`` or ``~/.cache/frsnet/objects`` (outside git) with ``MANIFEST.tsv``:
``file  package  version  original_path  licence  width  height  colours  kind``. ``colours`` is
the number of distinct 5-bit RGB colours of the opaque pixels; ``kind`` is ``photo`` from
``--min-colours`` on (photographs: hundreds to thousands; flat drawings: tens), ``graphic``
below. The generator reads ``kind=photo`` (``SyntheticStereoDataset(objects="auto")``,
docs/synthetic.md). The stamps are GPL-2 (``/usr/share/doc/tuxpaint-stamps-default/copyright``).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fetch_photos import licence_for, parse_copyright, unique_name, unpack  # noqa: E402

PACKAGE = "tuxpaint-stamps-default"
SKIP_PARTS = ("/symbols/", "cartoon")


def default_out() -> Path:
    return Path(os.environ.get("FRSNET_OBJECT_DIR") or Path.home() / ".cache" / "frsnet" / "objects")


def colours(a: np.ndarray) -> int:
    """Distinct 5-bit RGB colours among the opaque pixels of an RGBA ``(h, w, 4)`` uint8 array."""
    q = (a[..., :3][a[..., 3] > 127] >> 3).astype(np.int32)
    return int(np.unique(q[:, 0] * 1024 + q[:, 1] * 32 + q[:, 2]).size) if q.size else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="cache folder (default $FRSNET_OBJECT_DIR or ~/.cache/frsnet/objects)")
    ap.add_argument("--work", type=Path, default=None, help="download/extract folder (default: a temporary one)")
    ap.add_argument("--keep-work", action="store_true", help="keep the downloaded .deb and the extracted tree")
    ap.add_argument("--min-side", type=int, default=48)
    ap.add_argument("--max-side", type=int, default=320)
    ap.add_argument("--min-colours", type=int, default=150)
    args = ap.parse_args()
    out = args.out or default_out()
    out.mkdir(parents=True, exist_ok=True)
    work = args.work or Path(tempfile.mkdtemp(prefix="frsnet_objects_"))
    work.mkdir(parents=True, exist_ok=True)
    version, tree, text = unpack(PACKAGE, work)
    stanzas = parse_copyright(text)
    for old in out.glob("*.png"):
        old.unlink()
    rows, names, skipped = [], set(), 0
    for p in sorted(tree.rglob("*.png")):
        rel = str(p.relative_to(tree))
        if any(s in "/" + rel for s in SKIP_PARTS) or p.with_suffix(".svg").exists():
            skipped += 1
            continue
        with Image.open(p) as im:
            im = im.convert("RGBA")
        a = np.asarray(im)
        opaque = float((a[..., 3] > 127).mean())
        if min(im.size) < args.min_side or not 0.1 <= opaque <= 0.9:
            skipped += 1
            continue
        s = args.max_side / max(im.size)
        if s < 1:
            im = im.resize((max(1, round(im.width * s)), max(1, round(im.height * s))), Image.LANCZOS)
            a = np.asarray(im)
        n = colours(a)
        stem = re.sub(r"[^A-Za-z0-9]+", "_", str(Path(rel).with_suffix("")).split("stamps/", 1)[-1]).strip("_")
        name = unique_name(stem, ".png", names)
        im.save(out / name)
        rows.append((name, PACKAGE, version, "/" + rel, licence_for(rel, stanzas, text), str(im.width),
                     str(im.height), str(n), "photo" if n >= args.min_colours else "graphic"))
    with open(out / "MANIFEST.tsv", "w") as f:
        f.write("file\tpackage\tversion\toriginal_path\tlicence\twidth\theight\tcolours\tkind\n")
        for r in rows:
            f.write("\t".join(r) + "\n")
    photos = sum(r[-1] == "photo" for r in rows)
    print(f"{PACKAGE} {version}: {len(rows)} cut-outs in {out} ({photos} photo, {len(rows) - photos} graphic), "
          f"{skipped} stamps left out")
    if not args.keep_work and args.work is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
