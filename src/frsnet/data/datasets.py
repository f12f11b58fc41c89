"""Stereo datasets discovered from their standard on-disk layouts.

Every dataset takes its root directory explicitly (no path is hard-coded) and returns items as
fixed in docs/contracts.md: ``left``/``right`` float32 ``(3, H, W)`` in [0, 1]; ``disp`` float32
``(1, H, W)`` in pixels with invalid pixels set to 0; ``valid`` bool ``(1, H, W)``; ``name`` str;
KITTI adds ``disp_noc``/``valid_noc``; Middlebury adds ``calib``. Mixed real data listed in an
``INDEX.tsv`` manifest is :mod:`frsnet.data.index` (``build_dataset("index", root)``; items add ``group``).

Validity conventions of the formats: 16-bit PNG disparity (KITTI) is ``value / 256`` with 0 = no
ground truth; PFM disparity (SceneFlow, Middlebury) marks missing ground truth with ``inf``/NaN.
"""
from __future__ import annotations

import glob
import os
import re
import warnings
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from frsnet.io.pfm import read_pfm

DATASETS = ("sceneflow", "kitti2012", "kitti2015", "middlebury", "folder", "index", "motorcycle", "synthetic")
_IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".webp", ".ppm", ".bmp", ".tif", ".tiff")


# ----------------------------------------------------------------------------------------------
# readers
# ----------------------------------------------------------------------------------------------
def read_image(path: str | os.PathLike) -> np.ndarray:
    """An image file as float32 ``(H, W, 3)`` in [0, 1] (grey is replicated, alpha dropped)."""
    from PIL import Image

    with Image.open(path) as im:
        a = np.array(im)
    if a.dtype == np.uint16 or a.dtype == np.int32:
        a = a.astype(np.float32) / 65535.0
    elif a.dtype == bool:
        a = a.astype(np.float32)
    else:
        a = a.astype(np.float32) / 255.0
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    return np.ascontiguousarray(a[:, :, :3])


def read_png_disparity(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """KITTI 16-bit PNG disparity: ``(disp (H, W) float32 px, valid (H, W) bool)``; 0 = invalid."""
    from PIL import Image

    with Image.open(path) as im:
        a = np.array(im)
    if a.ndim != 2 or a.dtype not in (np.uint16, np.int32, np.uint8):
        raise ValueError(f"{path}: expected a single-channel 16-bit PNG disparity, got {a.dtype} {a.shape}")
    valid = a > 0
    return (a.astype(np.float32) / 256.0) * valid, valid


def read_disparity(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Disparity by extension: ``.pfm`` (inf/NaN invalid), ``.png`` (16-bit, /256, 0 invalid) or
    ``.npy`` (non-finite invalid). Returns ``(disp (H, W) float32 with invalid = 0, valid bool)``."""
    p = str(path)
    ext = os.path.splitext(p)[1].lower()
    if ext == ".png":
        return read_png_disparity(p)
    if ext == ".pfm":
        d = read_pfm(p)
    elif ext == ".npy":
        d = np.load(p, allow_pickle=False).astype(np.float32)
    else:
        raise ValueError(f"{p}: unsupported disparity format {ext!r} (use .pfm, .png or .npy)")
    if d.ndim == 3:  # some tools write disparity as a colour PFM: take the first channel
        d = d[:, :, 0]
    valid = np.isfinite(d)
    return np.where(valid, d, 0.0).astype(np.float32), valid


def parse_middlebury_calib(path: str | os.PathLike) -> dict:
    """``calib.txt`` of Middlebury 2014 -> ``{focal, baseline, cx, cy, doffs, width, height, ndisp}``
    (px, baseline in mm); keys absent from the file are left out."""
    values: dict[str, str] = {}
    with open(path) as f:
        for line in f:
            if "=" in line:
                k, v = line.split("=", 1)
                values[k.strip()] = v.strip()
    calib: dict = {}
    if "cam0" in values:
        nums = [float(t) for t in re.split(r"[\s;\[\]]+", values["cam0"]) if t]
        if len(nums) != 9:
            raise ValueError(f"{path}: malformed cam0 matrix {values['cam0']!r}")
        calib.update(focal=nums[0], cx=nums[2], cy=nums[5])
    for key, name, typ in (("baseline", "baseline", float), ("doffs", "doffs", float),
                           ("width", "width", int), ("height", "height", int), ("ndisp", "ndisp", int)):
        if key in values:
            calib[name] = typ(float(values[key]))
    if not calib:
        raise ValueError(f"{path}: no calibration entries found")
    return calib


def make_item(left: np.ndarray, right: np.ndarray, disp: np.ndarray | None, valid: np.ndarray | None,
              name: str, **extra) -> dict:
    """Numpy ``(H, W, 3)`` images and ``(H, W)`` disparity/valid -> a contract dataset item.

    ``disp=None`` (no ground truth) gives an all-zero ``disp`` and an all-False ``valid``.
    ``extra`` numpy ``(H, W)`` maps become ``(1, H, W)`` tensors; other values pass unchanged.
    """
    if left.shape != right.shape:
        raise ValueError(f"{name}: left {left.shape} and right {right.shape} differ in size")
    h, w = left.shape[:2]
    if disp is None:
        disp = np.zeros((h, w), np.float32)
        valid = np.zeros((h, w), bool)
    if disp.shape != (h, w):
        raise ValueError(f"{name}: disparity {disp.shape} does not match the image size {(h, w)}")
    item = {
        "left": torch.from_numpy(np.ascontiguousarray(left.transpose(2, 0, 1), dtype=np.float32)),
        "right": torch.from_numpy(np.ascontiguousarray(right.transpose(2, 0, 1), dtype=np.float32)),
        "disp": torch.from_numpy(np.ascontiguousarray(np.where(valid, disp, 0), dtype=np.float32))[None],
        "valid": torch.from_numpy(np.ascontiguousarray(valid, dtype=bool))[None],
        "name": name,
    }
    for k, v in extra.items():
        if isinstance(v, np.ndarray) and v.shape == (h, w):
            item[k] = torch.from_numpy(np.ascontiguousarray(v))[None]
        else:
            item[k] = v
    return item


def _require_dir(root, what: str) -> Path:
    if root is None:
        raise ValueError(f"{what}: a data root is required")
    p = Path(root)
    if not p.is_dir():
        raise FileNotFoundError(f"{what}: data root {str(p)!r} does not exist or is not a directory")
    return p


class _PairList(Dataset):
    """Base: a list of ``(name, left, right, disp|None, extra)`` records read lazily."""

    samples: list[tuple]

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> dict:
        name, lp, rp, dp, extra = self.samples[index]
        left, right = read_image(lp), read_image(rp)
        disp, valid = read_disparity(dp) if dp is not None else (None, None)
        return make_item(left, right, disp, valid, name, **extra)


# ----------------------------------------------------------------------------------------------
# SceneFlow
# ----------------------------------------------------------------------------------------------
class SceneFlowDataset(_PairList):
    """SceneFlow (Mayer et al. 2016): FlyingThings3D, Driving, Monkaa.

    Layout under ``root`` (sub-dataset folder names matched case-insensitively, also as
    ``flyingthings3d_frames_cleanpass`` style archives)::

        FlyingThings3D/frames_cleanpass/TRAIN/A/0000/left/0006.png
        FlyingThings3D/disparity/TRAIN/A/0000/left/0006.pfm
        Driving/frames_finalpass/35mm_focallength/scene_forwards/fast/left/0001.png
        Driving/disparity/35mm_focallength/scene_forwards/fast/left/0001.pfm
        Monkaa/frames_cleanpass/a_rain_of_stones_x2/left/0000.png
        Monkaa/disparity/a_rain_of_stones_x2/left/0000.pfm

    Args:
        split: ``"train"`` (FlyingThings3D TRAIN + Driving + Monkaa, the usual training set),
            ``"test"`` (FlyingThings3D TEST), ``"all"``.
        pass_: ``"cleanpass"`` or ``"finalpass"``.
        subsets: restrict to some of ``("flyingthings3d", "driving", "monkaa")``.
    """

    SUBSETS = ("flyingthings3d", "driving", "monkaa")

    def __init__(self, root, split: str = "train", pass_: str = "cleanpass", subsets=None):
        root = _require_dir(root, "sceneflow")
        if split not in ("train", "test", "all"):
            raise ValueError(f"sceneflow: split must be train|test|all, got {split!r}")
        if pass_ not in ("cleanpass", "finalpass"):
            raise ValueError(f"sceneflow: pass_ must be cleanpass|finalpass, got {pass_!r}")
        subsets = tuple(s.lower() for s in (subsets or self.SUBSETS))
        bad = [s for s in subsets if s not in self.SUBSETS]
        if bad:
            raise ValueError(f"sceneflow: unknown subsets {bad}; choose from {self.SUBSETS}")
        if split == "test":
            subsets = tuple(s for s in subsets if s == "flyingthings3d")
        self.samples = []
        missing = 0
        for subset in subsets:
            for frames_dir, disp_dir in self._find(root, subset, pass_):
                for lp in sorted(frames_dir.rglob("left/*")):
                    if lp.suffix.lower() not in _IMAGE_EXTS:
                        continue
                    rel = lp.relative_to(frames_dir)
                    if subset == "flyingthings3d" and split != "all":
                        if rel.parts[0].upper() != split.upper():
                            continue
                    rp = frames_dir / Path(*rel.parts[:-2]) / "right" / lp.name
                    dp = (disp_dir / rel).with_suffix(".pfm")
                    if not rp.is_file() or not dp.is_file():
                        missing += 1
                        continue
                    self.samples.append((f"{subset}/{pass_}/{rel.with_suffix('')}", lp, rp, dp, {}))
        if missing:
            warnings.warn(f"sceneflow: skipped {missing} left images without a right image or disparity")
        if not self.samples:
            raise FileNotFoundError(
                f"sceneflow: no {split} pairs found under {str(root)!r} (expected e.g. "
                f"FlyingThings3D/frames_{pass_}/TRAIN/A/0000/left/*.png and "
                f"FlyingThings3D/disparity/TRAIN/A/0000/left/*.pfm)")

    @staticmethod
    def _find(root: Path, subset: str, pass_: str) -> list[tuple[Path, Path]]:
        """``(frames_dir, disparity_dir)`` pairs of one subset under ``root`` (``root`` itself may
        be the subset folder; unpacked archives side by side, e.g. ``flyingthings3d_frames_cleanpass``
        next to ``flyingthings3d_disparity``, are accepted too)."""
        def norm(p: Path) -> str:
            return p.name.lower().replace("_", "").replace("-", "")

        def child(base: Path, name: str) -> Path | None:
            return next((p for p in base.iterdir() if p.is_dir() and p.name.lower() == name), None)

        dirs = [p for p in root.iterdir() if p.is_dir()]
        bases = ([root] if subset in norm(root) else []) + [p for p in dirs if subset in norm(p)]
        out = []
        for base in bases:
            fr, dd = child(base, f"frames_{pass_}"), child(base, "disparity")
            if fr is not None and dd is not None:
                out.append((fr, dd))
        frs = [p for p in dirs if subset in norm(p) and norm(p).endswith(f"frames{pass_}")]
        dds = [p for p in dirs if subset in norm(p) and norm(p).endswith("disparity")]
        if frs and dds:
            out.append((child(frs[0], f"frames_{pass_}") or frs[0], child(dds[0], "disparity") or dds[0]))
        return list(dict.fromkeys(out))


# ----------------------------------------------------------------------------------------------
# KITTI
# ----------------------------------------------------------------------------------------------
class KITTIDataset(_PairList):
    """KITTI stereo 2012 / 2015 (frames ``*_10.png`` only; ``*_11`` are the next flow frames).

    Layout: ``root/training/{colored_0,colored_1,disp_occ,disp_noc}`` (2012) or
    ``root/training/{image_2,image_3,disp_occ_0,disp_noc_0}`` (2015); ``root/testing/...`` has no
    disparity. ``root`` may also be the ``training``/``testing`` folder itself.

    Args:
        year: 2012 or 2015.
        split: ``"trainval"`` (all training pairs), ``"train"`` (training minus ``val``),
            ``"val"`` (every 5th training frame: index % 5 == 0), ``"test"`` (testing, no GT).
    """

    LAYOUT = {2012: ("colored_0", "colored_1", "disp_occ", "disp_noc"),
              2015: ("image_2", "image_3", "disp_occ_0", "disp_noc_0")}

    def __init__(self, root, year: int = 2015, split: str = "trainval"):
        root = _require_dir(root, f"kitti{year}")
        if year not in self.LAYOUT:
            raise ValueError(f"kitti: year must be 2012 or 2015, got {year!r}")
        if split not in ("trainval", "train", "val", "test"):
            raise ValueError(f"kitti{year}: split must be trainval|train|val|test, got {split!r}")
        lname, rname, occ, noc = self.LAYOUT[year]
        sub = "testing" if split == "test" else "training"
        base = root / sub if (root / sub).is_dir() else root
        if not (base / lname).is_dir():
            raise FileNotFoundError(f"kitti{year}: {str(base / lname)!r} not found (expected "
                                    f"{sub}/{lname}, {sub}/{rname}{'' if split == 'test' else f', {sub}/{occ}'})")
        self.year = year
        self.samples = []
        for lp in sorted((base / lname).glob("*_10.png")):
            frame = int(lp.name.split("_")[0])
            if split == "val" and frame % 5 != 0 or split == "train" and frame % 5 == 0:
                continue
            rp = base / rname / lp.name
            if not rp.is_file():
                raise FileNotFoundError(f"kitti{year}: right image {str(rp)!r} missing for {lp.name}")
            dp, extra = None, {}
            if split != "test":
                dp = base / occ / lp.name
                if not dp.is_file():
                    raise FileNotFoundError(f"kitti{year}: disparity {str(dp)!r} missing for {lp.name}")
                extra["_noc"] = base / noc / lp.name
            self.samples.append((f"kitti{year}/{sub}/{lp.stem}", lp, rp, dp, extra))
        if not self.samples:
            raise FileNotFoundError(f"kitti{year}: no *_10.png frames for split {split!r} in {str(base / lname)!r}")

    def __getitem__(self, index: int) -> dict:
        name, lp, rp, dp, extra = self.samples[index]
        left, right = read_image(lp), read_image(rp)
        if dp is None:
            return make_item(left, right, None, None, name)
        disp, valid = read_png_disparity(dp)
        out = {}
        noc_path = extra.get("_noc")
        if noc_path is not None and Path(noc_path).is_file():
            dn, vn = read_png_disparity(noc_path)
            out = {"disp_noc": dn.astype(np.float32), "valid_noc": vn}
        return make_item(left, right, disp, valid, name, **out)


# ----------------------------------------------------------------------------------------------
# Middlebury 2014
# ----------------------------------------------------------------------------------------------
class MiddleburyDataset(_PairList):
    """Middlebury 2014 / MiddEval3: every folder under ``root`` (up to 3 levels deep) holding
    ``im0.png`` and ``im1.png``; ground truth ``disp0.pfm`` (or MiddEval3's ``disp0GT.pfm``, inf =
    invalid); ``calib.txt`` parsed into ``calib`` (``focal``, ``baseline`` mm, ``cx``, ``cy``,
    ``doffs`` px, ...). The right view's intrinsics (cam1) are summarised by ``doffs``.

    Args:
        split: ``"all"``, ``"train"`` (scenes with ground truth) or ``"test"`` (scenes without).
    """

    def __init__(self, root, split: str = "all"):
        root = _require_dir(root, "middlebury")
        if split not in ("all", "train", "test"):
            raise ValueError(f"middlebury: split must be all|train|test, got {split!r}")
        scenes = sorted({p.parent for depth in ("", "*/", "*/*/", "*/*/*/")
                         for p in root.glob(f"{depth}im0.png") if (p.parent / "im1.png").is_file()})
        self.samples = []
        for sd in scenes:
            dp = next((sd / n for n in ("disp0.pfm", "disp0GT.pfm") if (sd / n).is_file()), None)
            if split == "train" and dp is None or split == "test" and dp is not None:
                continue
            calib_p = sd / "calib.txt"
            extra = {"calib": parse_middlebury_calib(calib_p)} if calib_p.is_file() else {}
            name = "middlebury/" + (str(sd.relative_to(root)) if sd != root else sd.name)
            self.samples.append((name, sd / "im0.png", sd / "im1.png", dp, extra))
        if not self.samples:
            raise FileNotFoundError(f"middlebury: no scene folders with im0.png/im1.png"
                                    f"{' and disp0.pfm' if split == 'train' else ''} under {str(root)!r}")


# ----------------------------------------------------------------------------------------------
# generic folders, the scikit-image Motorcycle pair
# ----------------------------------------------------------------------------------------------
class FolderDataset(_PairList):
    """Users' own data: glob patterns relative to ``root``, e.g. ``left/*.png``, ``right/*.png``,
    ``disp/*.pfm`` (disparity optional; ``.pfm``/``.png`` 16-bit /256/``.npy``).

    Files are paired in sorted order; the counts must agree. Names are the left files' paths
    relative to ``root`` without extension.
    """

    def __init__(self, root, left_pattern: str = "left/*.png", right_pattern: str = "right/*.png",
                 disp_pattern: str | None = None):
        root = _require_dir(root, "folder")
        lefts = sorted(glob.glob(str(root / left_pattern), recursive=True))
        rights = sorted(glob.glob(str(root / right_pattern), recursive=True))
        if not lefts:
            raise FileNotFoundError(f"folder: no files match {left_pattern!r} under {str(root)!r}")
        if len(lefts) != len(rights):
            raise ValueError(f"folder: {len(lefts)} left files ({left_pattern!r}) but {len(rights)} right "
                             f"files ({right_pattern!r}) under {str(root)!r}")
        disps: list = [None] * len(lefts)
        if disp_pattern:
            disps = sorted(glob.glob(str(root / disp_pattern), recursive=True))
            if len(disps) != len(lefts):
                raise ValueError(f"folder: {len(lefts)} left files but {len(disps)} disparity files "
                                 f"({disp_pattern!r}) under {str(root)!r}")
        self.samples = [(os.path.splitext(os.path.relpath(lp, root))[0], lp, rp, dp, {})
                        for lp, rp, dp in zip(lefts, rights, disps)]


MOTORCYCLE_CALIB = {  # skimage.data.stereo_motorcycle docstring (Middlebury 2014, 4x down-sampled)
    "focal": 994.978, "cx": 311.193, "cy": 254.877, "doffs": 31.086, "baseline": 193.001,
}


class MotorcycleDataset(Dataset):
    """The Middlebury 2014 Motorcycle pair that scikit-image ships (500x741, 4x down-sampled);
    one item, ``calib`` from scikit-image's documentation."""

    def __init__(self, root=None):
        try:
            import skimage.data  # noqa: F401
        except ImportError:
            raise ImportError("MotorcycleDataset needs scikit-image: pip install scikit-image") from None

    def __len__(self) -> int:
        return 1

    def __getitem__(self, index: int) -> dict:
        if index not in (0, -1):
            raise IndexError(index)
        import skimage.data

        left, right, disp = skimage.data.stereo_motorcycle()
        disp = np.asarray(disp, np.float32)
        valid = np.isfinite(disp)
        return make_item(left.astype(np.float32) / 255.0, right.astype(np.float32) / 255.0,
                         np.where(valid, disp, 0).astype(np.float32), valid, "motorcycle",
                         calib=dict(MOTORCYCLE_CALIB))


def build_dataset(name: str, root=None, split: str | None = None, **kw) -> Dataset:
    """Factory: ``name`` in ``sceneflow|kitti2012|kitti2015|middlebury|folder|index|motorcycle|synthetic``.

    ``split`` defaults to each dataset's own default; ``kw`` go to the class (e.g. ``pass_`` for
    SceneFlow, patterns for ``folder``, ``manifest`` for ``index``, ``size``/``length``/``seed``/``mode``
    for ``synthetic``).
    """
    key = name.lower().replace("-", "").replace("_", "")
    sp = {} if split is None else {"split": split}
    if key == "sceneflow":
        return SceneFlowDataset(root, **sp, **kw)
    if key in ("kitti2012", "kitti2015"):
        return KITTIDataset(root, year=int(key[-4:]), **sp, **kw)
    if key == "middlebury":
        return MiddleburyDataset(root, **sp, **kw)
    if key == "folder":
        return FolderDataset(root, **kw)
    if key == "index":
        from frsnet.data.index import IndexDataset

        if split not in (None, "all"):
            raise ValueError(f"index: no splits (the manifest lists the pairs), got split {split!r}")
        return IndexDataset(root, **kw)
    if key == "motorcycle":
        return MotorcycleDataset(root)
    if key == "synthetic":
        from frsnet.data.synthetic import SyntheticStereoDataset

        if split is not None and split not in ("train", "val", "test"):
            raise ValueError(f"synthetic: split must be train|val|test, got {split!r}")
        if split in ("val", "test") and "seed" not in kw:
            kw["seed"] = 1_000_003 if split == "val" else 2_000_003  # disjoint from the training seed 0
        return SyntheticStereoDataset(**kw)
    raise ValueError(f"unknown dataset {name!r}; choose one of {', '.join(DATASETS)}")
