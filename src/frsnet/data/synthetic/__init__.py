"""Procedural stereo pairs with exact dense ground truth, generated on the fly.

Two modes (see docs/synthetic.md):

* ``layers`` (``scenes.py``): a scene of planar textured patches (ellipses, star polygons, thin
  bars, rectangles; fronto-parallel and slanted, ``d = a*x + b*y + c`` in left-image pixels)
  rendered into both views with a z-buffer (larger disparity = nearer wins). The left view samples
  each layer at ``x``; the right view samples the same surface at ``x_l = (x_r + b*y + c) / (1 - a)``,
  the solution of ``x_r = x_l - d(x_l, y)``, so both views see the same surface point and the
  ground truth is exact.
* ``photo`` (``single_photo.py``): a single photograph becomes the left view (Watson et al.,
  *Learning Stereo from Single Images*, ECCV 2020): a random piecewise-planar disparity aligned
  with the photo's segments, the right view by forward warping each scanline with a z-buffer,
  disocclusions filled from the background side; optionally with photographed cut-out objects
  pasted in front (``objects.py``).

The package, one idea per module: ``textures.py`` (bilinear sampling, value noise, layer
textures), ``photos.py`` (photo sources: scikit-image's photos, the fetched photo cache),
``sample.py`` (:class:`StereoSample`, visibility, photometric differences), ``scenes.py``
(layers, the three scene types, rendering), ``single_photo.py`` (photo mode, forward warp),
``street.py`` (the photo pairs' street-like layout, off by default),
``objects.py`` (cut-out objects in front of a photo pair's scene, off by default),
``camera.py`` (camera realism effects, off by default), ``dataset.py`` (:func:`generate`,
:class:`SyntheticStereoDataset`).

All arrays here are numpy: images ``(H, W, 3)`` float32 in [0, 1], disparity ``(H, W)`` float32 in
pixels of the left view (``x_r = x_l - d``). :class:`SyntheticStereoDataset` wraps them as
dataset items (docs/contracts.md). Every name below is importable from ``frsnet.data.synthetic``
as it was when the generator was one module.
"""
from __future__ import annotations

from .camera import DEFAULT_CAMERA, EFFECTS, Camera, parse_camera
from .dataset import MODES, SyntheticStereoDataset, _parse_max_disp, generate
from .objects import OBJECTS_PER_PAIR, default_object_dir, object_source, objects_for, paste_objects
from .photos import (_PHOTO_CACHE, _PHOTO_NAMES, PHOTOS_PER_PAIR, PhotoFolder, default_photo_dir, natural_images,
                     photo_source, photos_for)
from .sample import RenderedPair, StereoSample, default_max_disp, finish, photometric, visible_mask
from .scenes import (_SCENES, SCENES, Layer, _background, _objects, _random_plane, _random_shape,
                     generate_layers, render_layers, scene_driving, scene_indoor, scene_random)
from .single_photo import _segments, forward_warp, generate_photo
from .street import street_disparity
from .textures import (_NOISE_BANK, Texture, _bilinear, _box_blur, _colour_mix, _random_affine,
                       _random_texture, _resize, noise_bank, value_noise)

__all__ = ["DEFAULT_CAMERA", "EFFECTS", "MODES", "OBJECTS_PER_PAIR", "SCENES", "Camera", "Layer", "PhotoFolder", "StereoSample",
           "SyntheticStereoDataset", "Texture", "default_max_disp", "default_object_dir", "default_photo_dir", "forward_warp", "generate",
           "generate_layers", "generate_photo", "natural_images", "noise_bank", "object_source", "objects_for", "parse_camera", "paste_objects",
           "photo_source",
           "photometric", "render_layers", "scene_driving", "scene_indoor", "scene_random", "street_disparity", "value_noise",
           "visible_mask"]
