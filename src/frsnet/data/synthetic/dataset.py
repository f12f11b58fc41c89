"""The generator's entry points: :func:`generate` (one pair, any mode) and
:class:`SyntheticStereoDataset` (item ``i`` a pure function of ``(seed, i)``), with the options
``photos`` (``photos.py``), ``camera`` (``camera.py``), ``objects`` (``objects.py``) and more; all
off by default, which leaves every pair bit-identical to what the generator always made."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from .camera import Camera, parse_camera
from .objects import OBJECTS_PER_PAIR, object_source, objects_for
from .photos import PHOTOS_PER_PAIR, PhotoFolder, photo_source, photos_for
from .sample import StereoSample, check_supersample, default_max_disp
from .scenes import SCENES, generate_layers
from .single_photo import generate_photo

MODES = ("layers", "photo", "mixed")


def generate(rng: np.random.Generator, height: int, width: int, mode: str = "layers",
             max_disp: float | None = None, scene: str | None = None, photometric_noise: bool = True,
             photos: list[np.ndarray] | PhotoFolder | None = None, camera=None, camera_key=None,
             supersample: int = 1, edge_contrast: float = 0.0, objects: PhotoFolder | None = None,
             objects_per_pair: int = OBJECTS_PER_PAIR, street: float = 0.0) -> StereoSample:
    """One pair: ``mode`` in ``layers|photo|mixed`` (mixed: 70 % layers, 30 % photo); ``scene``
    (layers only) in ``driving|indoor|random`` or ``None`` for a random choice.

    ``photos``: a list of photos, a :class:`~.photos.PhotoFolder` (the pair draws its own few from
    it with ``rng``) or ``None`` (scikit-image's). ``camera``: ``None``/``"none"``, ``"default"``
    or ``{effect: probability}`` (``camera.py``); its effects draw from streams keyed by
    ``camera_key`` (ints; ``None``: one drawn from ``rng``). ``supersample``: the photo pairs'
    render factor and ``edge_contrast`` their segment merging (:func:`~.single_photo.generate_photo`);
    ``objects`` (an RGBA :class:`~.photos.PhotoFolder`, :func:`~.objects.objects_for`): each photo pair
    pastes ``0 … objects_per_pair`` cut-outs drawn from it (:func:`~.objects.paste_objects`);
    ``street``: the fraction of photo pairs with the street-like layout (:mod:`~.street`);
    layered pairs ignore all four.
    """
    if mode not in MODES:
        raise ValueError(f"unknown synthetic mode {mode!r}; choose one of {MODES}")
    if mode == "mixed":
        mode = "layers" if rng.random() < 0.7 else "photo"
    probs = parse_camera(camera)
    cam = None
    if probs is not None:
        cam = Camera(probs, [int(rng.integers(2 ** 62))] if camera_key is None else camera_key)
    folder = isinstance(photos, PhotoFolder)
    if folder:
        photos = photos.draw(rng, 1 if mode == "photo" else PHOTOS_PER_PAIR)
    if mode == "photo":
        cutouts = None
        if objects is not None:
            n = int(rng.integers(0, objects_per_pair + 1))
            cutouts = objects.draw(rng, n) if n else []
        return generate_photo(rng, height, width, max_disp, photometric_noise, photos=photos, antialias=folder,
                              camera=cam, supersample=supersample, edge_contrast=edge_contrast, cutouts=cutouts,
                              street=street)
    if scene is None:
        scene = SCENES[rng.integers(len(SCENES))]
    return generate_layers(rng, height, width, max_disp, scene, photometric_noise, photos=photos, camera=cam)


MAX_DISP_DISTS = ("uniform", "log")


def _parse_max_disp(max_disp, width: int) -> tuple[float, tuple[float, float] | None]:
    """``max_disp`` as given to the dataset -> ``(upper bound px, (lo, hi) or None)``.

    A number fixes every pair's range to ``[0, max_disp]``; a pair ``[lo, hi]`` draws each pair's own
    maximum uniformly from ``[lo, hi]`` px, so one run covers small and large disparity ranges (real
    scenes: KITTI/Middlebury reach 120-230 px at full size, ETH3D stays under 20 px).
    """
    if max_disp is None:
        return float(default_max_disp(width)), None
    if isinstance(max_disp, (list, tuple)):
        if len(max_disp) != 2:
            raise ValueError(f"max_disp range must be [lo, hi], got {list(max_disp)}")
        lo, hi = float(max_disp[0]), float(max_disp[1])
        if not 0 < lo <= hi:
            raise ValueError(f"max_disp range needs 0 < lo <= hi, got [{lo}, {hi}]")
        return hi, (lo, hi)
    if float(max_disp) <= 0:
        raise ValueError(f"max_disp must be > 0, got {max_disp}")
    return float(max_disp), None


class SyntheticStereoDataset(Dataset):
    """On-the-fly synthetic pairs; item ``i`` is a pure function of ``(seed, i)``.

    Items (docs/contracts.md): ``left``/``right`` float32 ``(3, H, W)`` in [0, 1]; ``disp``
    float32 ``(1, H, W)`` px, dense; ``valid`` bool ``(1, H, W)`` all True (every pixel has a
    defined disparity, zero-disparity sky included); ``disp_noc``/``valid_noc``: the same
    restricted to left pixels visible in the right view; ``name``: ``"synthetic/<seed>/<i>"``.

    Options (docs/synthetic.md), off by default:

    * ``photos``: ``"skimage"`` (scikit-image's photos, as always), ``"auto"`` (the photo cache of
      scripts/fetch_photos.py, ``$FRSNET_PHOTO_DIR`` or ``~/.cache/frsnet/photos``, when present,
      else scikit-image's), ``"none"`` (procedural textures only) or a folder of photos.
      ``self.photos`` is the resolved source (``"skimage"``, ``"none"`` or an absolute path).
    * ``camera``: ``"none"``, ``"default"`` or ``{effect: probability}`` (``camera.py``); the
      effects of item ``i`` draw from streams keyed by ``(seed, i)``, apart from the scene's.
    * ``max_disp_dist``: how a ``max_disp`` range ``[lo, hi]`` is drawn per pair: ``"uniform"``
      (as always) or ``"log"`` (log-uniform: as many pairs in ``[8, 16]`` px as in ``[64, 128]``,
      so small-disparity scenes, e.g. ETH3D's, are not a minority). Same stream either way.
    * ``supersample``: ``k >= 1``; photo pairs are rendered at ``k`` times the size and reduced by
      ``k x k`` block means, so both views are equally band-limited (``1``: as always; about ``k**2``
      times the render time).
    * ``edge_contrast``: ``t >= 0``; photo pairs merge the segments whose shared border is flat in
      the photo (contrast below ``t`` on most of it), so depth edges follow the photo's edges
      (:func:`~.single_photo.merge_flat_borders`; ``0``: as always).
    * ``objects``: ``"none"`` (as always), ``"auto"`` (the cut-out cache of scripts/fetch_objects.py,
      ``$FRSNET_OBJECT_DIR`` or ``~/.cache/frsnet/objects``, when present, else none) or a folder of
      RGBA cut-outs; each photo pair pastes ``0 … objects_per_pair`` of them in front of its scene
      (:mod:`~.objects`). ``self.objects`` is the resolved source.
    * ``street``: ``p`` in [0, 1]; that fraction of the photo pairs takes a street-like disparity
      layout (a ground plane to a horizon, walls along the road, obstacles standing on the ground, a
      far field; :mod:`~.street`) instead of the random per-segment planes (``0``: as always).
    """

    def __init__(self, size: tuple[int, int] = (256, 512), length: int = 10000, seed: int = 0,
                 mode: str = "layers", max_disp: float | None = None, scene: str | None = None,
                 photometric: bool = True, photos: str = "skimage", camera="none",
                 max_disp_dist: str = "uniform", supersample: int = 1, edge_contrast: float = 0.0,
                 objects: str = "none", objects_per_pair: int = OBJECTS_PER_PAIR, street: float = 0.0):
        if mode not in MODES:
            raise ValueError(f"unknown synthetic mode {mode!r}; choose one of {MODES}")
        if scene is not None and scene not in SCENES:
            raise ValueError(f"unknown scene {scene!r}; choose one of {SCENES}")
        h, w = int(size[0]), int(size[1])
        if h < 4 or w < 4:
            raise ValueError(f"size must be at least (4, 4), got {size}")
        if length < 1:
            raise ValueError(f"length must be >= 1, got {length}")
        self.size, self.length, self.seed, self.mode = (h, w), int(length), int(seed), mode
        self.max_disp, self.max_disp_range = _parse_max_disp(max_disp, w)
        if max_disp_dist not in MAX_DISP_DISTS:
            raise ValueError(f"unknown max_disp_dist {max_disp_dist!r}; choose one of {MAX_DISP_DISTS}")
        self.max_disp_dist = max_disp_dist
        self.supersample = check_supersample(supersample)
        if not (isinstance(edge_contrast, (int, float)) and 0 <= edge_contrast < 1):
            raise ValueError(f"edge_contrast must be a colour contrast in [0, 1) (0 = off), got {edge_contrast!r}")
        self.edge_contrast = float(edge_contrast)
        if not (isinstance(objects_per_pair, int) and objects_per_pair >= 1):
            raise ValueError(f"objects_per_pair must be an integer >= 1, got {objects_per_pair!r}")
        self.objects, self.objects_per_pair = object_source(objects), objects_per_pair
        if isinstance(street, bool) or not (isinstance(street, (int, float)) and 0 <= street <= 1):
            raise ValueError(f"street must be a fraction of the photo pairs in [0, 1] (0 = off), got {street!r}")
        self.street = float(street)
        self.scene, self.photometric = scene, photometric
        self.photos = photo_source(photos)
        self.camera = parse_camera(camera)

    def __len__(self) -> int:
        return self.length

    def pair_max_disp(self, index: int) -> float:
        """Item ``index``'s disparity bound, px: ``max_disp``, or its own draw from the range."""
        if self.max_disp_range is None:
            return self.max_disp
        lo, hi = self.max_disp_range
        draw = np.random.default_rng([self.seed, int(index), 1])  # own stream: the scene's draws stay put
        if self.max_disp_dist == "log":
            return float(np.exp(draw.uniform(np.log(lo), np.log(hi))))
        return float(draw.uniform(lo, hi))

    def sample(self, index: int) -> StereoSample:
        if not 0 <= index < self.length:
            raise IndexError(index)
        rng = np.random.default_rng([self.seed, int(index)])
        return generate(rng, *self.size, mode=self.mode, max_disp=self.pair_max_disp(index), scene=self.scene,
                        photometric_noise=self.photometric, photos=photos_for(self.photos),
                        camera=self.camera, camera_key=[self.seed, int(index)], supersample=self.supersample,
                        edge_contrast=self.edge_contrast, objects=objects_for(self.objects),
                        objects_per_pair=self.objects_per_pair, street=self.street)

    def __getitem__(self, index: int) -> dict:
        s = self.sample(index)
        disp = torch.from_numpy(s.disp)[None]
        noc = torch.from_numpy(s.noc)[None]
        return {
            "left": torch.from_numpy(np.ascontiguousarray(s.left.transpose(2, 0, 1))),
            "right": torch.from_numpy(np.ascontiguousarray(s.right.transpose(2, 0, 1))),
            "disp": disp,
            "valid": torch.ones_like(noc),
            "disp_noc": disp * noc,
            "valid_noc": noc,
            "name": f"synthetic/{self.seed}/{index}",
        }
