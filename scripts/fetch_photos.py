"""Fetch real photographs for the synthetic generator from Debian wallpaper packages (issue 11).

    python scripts/fetch_photos.py [--out DIR] [--packages gnome-backgrounds ...] [--keep-work]

``apt-get download`` fetches each package (nothing is installed) into a work folder,
``dpkg-deb -x`` unpacks it, and every raster image Pillow reads (JPEG/PNG/WebP; SVG skipped)
with a shorter side of at least ``--min-side`` px is a candidate. A wallpaper shipped in several
resolutions or variants (``.../Kay/contents/images/1920x1080.jpg``, ``images_dark/``, ``grub-4x3``)
is kept once: the landscape, non-dark version, the largest at most ``--max-width`` px wide (a
wider one is downscaled to it); pictures left that are near duplicates of each other (16x16 RGB
thumbnails differing by less than ``--dup-dist`` on average) are kept once too.

Output (outside git; default ``$FRSNET_PHOTO_DIR`` or ``~/.cache/frsnet/photos``): one JPEG per
picture, ``<package>__<name>.jpg`` (quality 93, RGB), and ``MANIFEST.tsv`` with the columns
``file  package  version  original_path  licence  width  height  texture  kind``. ``licence`` is
the ``License:`` short name of the stanza of ``/usr/share/doc/<package>/copyright`` whose
``Files:`` pattern matches the picture (the ``Files: *`` stanza otherwise); ``texture`` is the
fraction of pixels with a clear fine-scale gradient at 512 px, for information (camera photos
mostly 0.1-0.9, smooth abstract wallpapers 0-0.1); ``kind`` is ``photo`` for the camera
photographs (a hand-made list, ``PHOTOGRAPHS`` below) and ``graphic`` otherwise. The generator
reads the folder when asked to (``SyntheticStereoDataset(photos="auto")`` or a path; by default
only ``kind=photo``), see docs/synthetic.md.
"""
from __future__ import annotations

import argparse
import fnmatch
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

PACKAGES = ("gnome-backgrounds", "mate-backgrounds", "plasma-workspace-wallpapers", "ukui-wallpapers",
            "lomiri-wallpapers-20.04", "lomiri-wallpapers-16.04", "desktop-base")
EXTS = (".jpg", ".jpeg", ".png", ".webp")
Image.MAX_IMAGE_PIXELS = 200_000_000  # wallpapers up to 8K are expected
# Camera photographs among the pictures of PACKAGES, classified by hand from a contact sheet of
# every kept picture (issue 11): a picture whose original path contains one of these names is
# ``kind=photo``, every other is ``kind=graphic`` (abstract art, gradients, patterns, logos,
# illustrations; the generator skips them unless asked, docs/synthetic.md).
PHOTOGRAPHS = (
    # mate-backgrounds: /usr/share/backgrounds/mate/nature/
    "nature/Aqua", "nature/Blinds", "nature/Dune", "nature/FreshFlower", "nature/Garden", "nature/GreenMeadow",
    "nature/LadyBird", "nature/RainDrops", "nature/Storm", "nature/TwoWings", "nature/Wood", "nature/YellowFlower",
    # plasma-workspace-wallpapers: /usr/share/wallpapers/<name>/
    "wallpapers/BytheWater/", "wallpapers/ColdRipple/", "wallpapers/ColorfulCups/", "wallpapers/DarkestHour/",
    "wallpapers/EveningGlow/", "wallpapers/FallenLeaf/", "wallpapers/Grey/", "wallpapers/Kite/",
    "wallpapers/MilkyWay/", "wallpapers/OneStandsOut/", "wallpapers/Path/", "wallpapers/summer_1am/",
    # lomiri-wallpapers-16.04 / -20.04
    "Bridge_by_Sander_Klootwijk", "Dragonfly_by_Bolly", "Picture_0B_by_freespace", "Picture_1A_by_freespace",
    "Wine_by_Jakkub_Mede", "aitzgorri_by_Aitzol_Berasategi", "analogpattern_by_Peter_Nerlich",
    "free_by_Peter_Nerlich", "friends_by_Aitzol_Berasategi", "greentock_by_Peter_Nerlich", "life_by_Aitzol_Berasategi",
    "picosdeeuropa_by_Aitzol_Berasategi", "seeding_by_Clements_Engelhardt", "sunset_by_Aitzol_Berasategi",
    "Infinite-Sea_by_Aury88", "Kleiber_by_Lukas_Baubkus",
)


def default_out() -> Path:
    return Path(os.environ.get("FRSNET_PHOTO_DIR") or Path.home() / ".cache" / "frsnet" / "photos")


def run(cmd: list[str], cwd: Path) -> str:
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()[-400:]}")
    return r.stdout


def unpack(pkg: str, pdir: Path) -> tuple[str, Path, str]:
    """``apt-get download`` Debian package ``pkg`` into ``pdir`` (unless a ``.deb`` is there already)
    and unpack it to ``pdir/tree`` (unless done): ``(version, tree, its copyright file's text)``.
    ``RuntimeError`` when a command fails."""
    debs = list(pdir.glob("*.deb"))
    if not debs:
        run(["apt-get", "download", pkg], pdir)
        debs = list(pdir.glob("*.deb"))
    version = run(["dpkg-deb", "-f", str(debs[0]), "Version"], pdir).strip()
    tree = pdir / "tree"
    if not tree.exists():
        run(["dpkg-deb", "-x", str(debs[0]), str(tree)], pdir)
    cp = tree / "usr" / "share" / "doc" / pkg / "copyright"
    return version, tree, cp.read_text(errors="replace") if cp.exists() else ""


def unique_name(stem: str, ext: str, names: set[str]) -> str:
    """``stem + ext``, or ``stem_2 + ext``, ``stem_3 + ext`` … the first not in ``names`` (added to it)."""
    name, k = stem + ext, 1
    while name in names:
        k += 1
        name = f"{stem}_{k}{ext}"
    names.add(name)
    return name


def parse_copyright(text: str) -> list[tuple[list[str], str]]:
    """DEP-5 ``(Files patterns, License short name)`` stanzas, in file order; ``[]`` if not DEP-5."""
    out = []
    for stanza in re.split(r"\n\s*\n", text):
        files = re.search(r"^Files:\s*(.*(?:\n[ \t]+.*)*)", stanza, re.M)
        lic = re.search(r"^License:[ \t]*(\S.*)$", stanza, re.M)
        if files and lic:
            out.append((files.group(1).split(), lic.group(1).strip()))
    return out


def licence_for(path: str, stanzas: list[tuple[list[str], str]], text: str) -> str:
    """The licence of installed ``path`` (relative, e.g. ``usr/share/backgrounds/x.jpg``): the last
    DEP-5 stanza with a pattern matching a suffix of the path (DEP-5: later stanzas win)."""
    parts = path.split("/")
    suffixes = ["/".join(parts[i:]) for i in range(len(parts))]
    best = None
    for pats, lic in stanzas:
        for p in pats:
            if p == "*":
                if best is None:
                    best = lic
                continue
            if any(fnmatch.fnmatch(s, p) or fnmatch.fnmatch(s, p.rstrip("/") + "/*") for s in suffixes):
                best = lic
    if best:
        return best
    # not DEP-5 (free text): the first "Licensed under ..." after the file's name, else the first one
    pos = text.find(parts[-1])
    for start in ((pos,) if pos >= 0 else ()) + (0,):
        m = re.search(r"Licen[sc]ed under (?:the )?(.+?)\.?[ \t]*$", text[start:], re.M)
        if m:
            return m.group(1).strip()
    m = re.search(r"^License:[ \t]*(\S.*)$", text, re.M)
    return m.group(1).strip() if m else "see /usr/share/doc/<package>/copyright"


def kind_of(path: str) -> str:
    return "photo" if any(k in path for k in PHOTOGRAPHS) else "graphic"


def group_key(path: str) -> str:
    """One picture shipped in several resolutions/variants shares a key: size tokens (``1920x1080``,
    ``4x3``) and the ``_dark`` variant folder removed (``.../Kay/contents/images_dark/1080x1920.jpg``)."""
    k = re.sub(r"\d+x\d+", "", path)
    return re.sub(r"images_dark", "images", str(Path(k).with_suffix("")))


def preference(w: int, h: int, path: str, max_width: int) -> tuple:
    """Sort key within a group: landscape first, not a dark variant, then the largest width <= max_width
    (else the smallest wider one, downscaled)."""
    return (w < h, "_dark" in path, w > max_width, -w if w <= max_width else w)


def to_rgb(img: Image.Image) -> Image.Image:
    """RGB; pictures with transparency composited over black (some overlays are white RGB + alpha)."""
    if img.mode in ("RGBA", "LA", "PA") or (img.mode == "P" and "transparency" in img.info):
        rgba = img.convert("RGBA")
        return Image.alpha_composite(Image.new("RGBA", rgba.size, (0, 0, 0, 255)), rgba).convert("RGB")
    return img.convert("RGB")


def thumbnail(img: Image.Image) -> np.ndarray:
    """16x16 RGB thumbnail in [0, 1] (box filter): two versions of one picture differ by < 0.01."""
    return np.asarray(to_rgb(img).resize((16, 16), Image.BOX), np.float32) / 255.0


def texture_score(img: Image.Image) -> float:
    """Fraction of pixels whose grey gradient exceeds 4/255 at 512 px long side (0 = flat/smooth)."""
    im = img.convert("L")
    im.thumbnail((512, 512), Image.BILINEAR)
    g = np.asarray(im, np.float32)
    gx, gy = np.abs(np.diff(g, axis=1))[:-1], np.abs(np.diff(g, axis=0))[:, :-1]
    return float((np.maximum(gx, gy) > 4.0).mean())


def candidates(root: Path, min_side: int) -> list[tuple[Path, int, int]]:
    out = []
    for p in sorted(root.rglob("*")):
        if p.suffix.lower() not in EXTS or not p.is_file() or p.is_symlink():
            continue
        try:
            with Image.open(p) as im:
                w, h = im.size
        except Exception:
            continue
        if min(w, h) >= min_side:
            out.append((p, w, h))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="cache folder (default $FRSNET_PHOTO_DIR or ~/.cache/frsnet/photos)")
    ap.add_argument("--packages", nargs="+", default=list(PACKAGES))
    ap.add_argument("--work", type=Path, default=None, help="download/extract folder (default: a temporary one)")
    ap.add_argument("--keep-work", action="store_true", help="keep the downloaded .deb files and extracted trees")
    ap.add_argument("--min-side", type=int, default=256, help="skip images whose shorter side is smaller (icons)")
    ap.add_argument("--max-width", type=int, default=2560, help="keep the largest version at most this wide")
    ap.add_argument("--dup-dist", type=float, default=0.015,
                    help="near duplicates: mean absolute difference of 16x16 RGB thumbnails (0-1) below this")
    args = ap.parse_args()
    out = args.out or default_out()
    out.mkdir(parents=True, exist_ok=True)
    work = args.work or Path(tempfile.mkdtemp(prefix="frsnet_photos_"))
    work.mkdir(parents=True, exist_ok=True)
    entries = []  # (package, version, relpath, licence, path, w, h)
    for pkg in args.packages:
        pdir = work / pkg
        pdir.mkdir(exist_ok=True)
        try:
            version, tree, text = unpack(pkg, pdir)
        except RuntimeError as e:
            print(f"skip {pkg}: {e}", file=sys.stderr)
            continue
        stanzas = parse_copyright(text)
        found = candidates(tree, args.min_side)
        for p, w, h in found:
            rel = str(p.relative_to(tree))
            entries.append((pkg, version, rel, licence_for(rel, stanzas, text), p, w, h))
        print(f"{pkg} {version}: {len(found)} candidate images", flush=True)

    # one version per group (resolutions/variants), then near duplicates by thumbnail difference
    groups: dict[tuple[str, str], list[int]] = {}
    for i, e in enumerate(entries):
        groups.setdefault((e[0], group_key(e[2])), []).append(i)
    best = sorted(min(g, key=lambda i: preference(entries[i][5], entries[i][6], entries[i][2], args.max_width))
                  for g in groups.values())
    thumbs = {}
    for i in best:
        with Image.open(entries[i][4]) as im:
            im.draft("RGB", (256, 256))  # JPEG: decode at a reduced scale
            thumbs[i] = thumbnail(im)
    kept: list[int] = []
    for i in sorted(best, key=lambda i: preference(entries[i][5], entries[i][6], entries[i][2], args.max_width)):
        dup = [j for j in kept if np.abs(thumbs[i] - thumbs[j]).mean() < args.dup_dist]
        if thumbs[i].std() < 2 / 255:
            print(f"flat: {entries[i][2]}")
        elif dup:
            print(f"near duplicate: {entries[i][2]} ~ {entries[dup[0]][2]}")
        else:
            kept.append(i)
    kept.sort(key=lambda i: (entries[i][0], entries[i][2]))

    for old in out.glob("*.jpg"):
        old.unlink()
    rows, names = [], set()
    for i in kept:
        pkg, version, rel, lic, p, w, h = entries[i]
        stem = re.sub(r"[^A-Za-z0-9]+", "_", str(Path(rel).with_suffix("")).split("/", 3)[-1]).strip("_")
        name = unique_name(f"{pkg}__{stem}", ".jpg", names)
        with Image.open(p) as im:
            im = to_rgb(im)
            if im.width > args.max_width:
                im = im.resize((args.max_width, round(im.height * args.max_width / im.width)), Image.LANCZOS)
            tex = texture_score(im)
            im.save(out / name, quality=93)
            rows.append((name, pkg, version, "/" + rel, lic, str(im.width), str(im.height), f"{tex:.3f}",
                         kind_of("/" + rel)))
    with open(out / "MANIFEST.tsv", "w") as f:
        f.write("file\tpackage\tversion\toriginal_path\tlicence\twidth\theight\ttexture\tkind\n")
        for r in rows:
            f.write("\t".join(r) + "\n")
    per_pkg: dict[str, list[int]] = {}
    for r in rows:
        per_pkg.setdefault(r[1], [0, 0])[r[8] == "photo"] += 1
    print(f"{len(entries)} candidates, {len(rows)} distinct pictures in {out} (photo / graphic): "
          + ", ".join(f"{k} {v[1]}/{v[0]}" for k, v in sorted(per_pkg.items())))
    if not args.keep_work and args.work is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
