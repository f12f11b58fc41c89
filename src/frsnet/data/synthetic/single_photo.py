"""Pairs from single photographs (Watson et al., *Learning Stereo from Single Images*, ECCV 2020).

A photograph becomes the left view; a random piecewise-planar disparity follows its own colour
segments; the right view is the scanline forward warp of the left view with a z-buffer,
disocclusions filled from the background side. ``edge_contrast`` merges segments whose shared
border is flat in the photo, so that depth edges sit where the photo has an edge
(:func:`merge_flat_borders`).
"""
from __future__ import annotations

import numpy as np

from .objects import paste_objects
from .photos import natural_images
from .sample import (RenderedPair, StereoSample, check_supersample, default_max_disp, downsample_pair, finish,
                     segment_stats, visible_mask)
from .street import street_disparity
from .textures import _bilinear, _box_blur, _resize, noise_bank, value_noise


def _segments(img: np.ndarray, rng: np.random.Generator, n_segments: int) -> np.ndarray:
    """Colour-aware segments ``(H, W)`` int (a cheap numpy stand-in for SLIC): random Voronoi
    cells (computed at 1/4 resolution) intersected with a colour quantisation of the blurred
    photo to a small palette drawn from its own pixels, so segment borders follow colour edges."""
    h, w = img.shape[:2]
    hs, ws = max(1, h // 4), max(1, w // 4)
    seeds = rng.random((n_segments, 2)) * [hs, ws]
    gy, gx = np.mgrid[0:hs, 0:ws].astype(np.float32)
    d2 = (gy[None] - seeds[:, 0, None, None].astype(np.float32)) ** 2 + \
         (gx[None] - seeds[:, 1, None, None].astype(np.float32)) ** 2
    cells = np.argmin(d2, axis=0)
    cells = cells[np.minimum(np.arange(h) * hs // h, hs - 1)][:, np.minimum(np.arange(w) * ws // w, ws - 1)]
    k = int(rng.integers(2, 5))
    blur = _box_blur(img, 4)  # quantise the coarse colour, not fine texture
    palette = blur.reshape(-1, 3)[rng.integers(0, h * w, k)]
    dist = ((blur[:, :, None, :] - palette[None, None]) ** 2).sum(-1)
    colour = np.argmin(dist, axis=2)
    _, lab = np.unique(cells * k + colour, return_inverse=True)
    return lab.reshape(h, w)


def border_contrast(img: np.ndarray, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Colour contrast across each horizontal and vertical pixel border of ``img`` ``(H, W, C)``:
    ``(dx (H, W-1), dy (H-1, W))``, the largest channel's absolute difference between two pixels
    ``step`` px apart across the border (``step`` > 1 for a photo rendered ``step`` times larger,
    whose edges are that much wider), clamped at the image border."""
    h, w = img.shape[:2]
    a = step // 2
    xs0 = np.clip(np.arange(w - 1) - (step - 1 - a), 0, w - 1)
    xs1 = np.clip(np.arange(1, w) + a, 0, w - 1)
    ys0 = np.clip(np.arange(h - 1) - (step - 1 - a), 0, h - 1)
    ys1 = np.clip(np.arange(1, h) + a, 0, h - 1)
    dx = np.abs(img[:, xs1] - img[:, xs0]).max(axis=2)
    dy = np.abs(img[ys1] - img[ys0]).max(axis=2)
    return dx, dy


def merge_flat_borders(labels: np.ndarray, img: np.ndarray, threshold: float, step: int = 1) -> np.ndarray:
    """Merge neighbouring segments whose shared border is mostly flat in ``img``.

    Two segments of ``labels`` ``(H, W)`` int that touch are merged when fewer than half of their
    border pixel pairs have a colour contrast (:func:`border_contrast`, ``img`` in [0, 1]) of at
    least ``threshold``: a depth edge is then only drawn where the photo shows an edge, as real
    depth edges nearly always are (devval Middlebury: 2.8 % of depth-edge borders have a contrast
    below 0.02, the unmerged photo pairs 7.0 %; docs/synthetic.md). Merging is transitive (union-find).

    Returns:
        ``(H, W)`` int labels ``0 … n-1``, the same partition coarsened.
    """
    if threshold <= 0:
        return labels
    n = int(labels.max()) + 1
    dx, dy = border_contrast(img, step)
    a = np.concatenate([labels[:, :-1].ravel(), labels[:-1].ravel()])
    b = np.concatenate([labels[:, 1:].ravel(), labels[1:].ravel()])
    c = np.concatenate([dx.ravel(), dy.ravel()])
    cut = a != b
    a, b, c = a[cut], b[cut], c[cut]
    key = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    total = np.bincount(key, minlength=n * n)
    strong = np.bincount(key, weights=(c >= threshold).astype(np.float64), minlength=n * n)
    parent = np.arange(n)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k in np.nonzero((total > 0) & (strong < 0.5 * total))[0]:
        ra, rb = root(int(k // n)), root(int(k % n))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(i) for i in range(n)])
    _, lab = np.unique(roots[labels], return_inverse=True)
    return lab.reshape(labels.shape)


def generate_photo(rng: np.random.Generator, height: int, width: int, max_disp: float | None = None,
                   photometric_noise: bool = True, image: np.ndarray | None = None,
                   photos: list[np.ndarray] | None = None, antialias: bool = False, camera=None,
                   supersample: int = 1, edge_contrast: float = 0.0,
                   cutouts: list[np.ndarray] | None = None, street: float = 0.0) -> StereoSample:
    """A pair from one photograph (Watson et al. 2020) with a random piecewise-planar disparity.

    The disparity is a smooth global plane (often growing towards the bottom) plus a random plane
    per superpixel, so depth edges follow the photo's own colour edges. The right view is the
    forward warp of each scanline: consecutive left pixels of one segment span a linear piece that
    is rasterised at integer right positions with a z-buffer (nearer wins); holes (disocclusions
    and the border the left view never saw) are filled from the background side of each hole.

    ``image`` fixes the photo; else one of ``photos`` (``None``: :func:`~.photos.natural_images`).
    ``antialias``: box-filter the crop before shrinking it 2x or more (large photos; off
    for scikit-image's, as it always was). ``camera``: a :class:`~.camera.Camera` or ``None``.
    ``supersample`` ``k``: render the pair at ``k`` times the size (crop, segments, planes and warp)
    and reduce both views by ``k x k`` block means (:func:`~.sample.downsample_pair`), so the two
    views are equally band-limited; ``1`` (the default) is the pair as it always was.
    ``edge_contrast`` ``t`` > 0: segments whose shared border is flat (fewer than half its pixels
    with a colour contrast >= ``t``) are merged before the planes are drawn
    (:func:`merge_flat_borders`); ``0`` (the default) keeps every segment, as it always was.
    ``cutouts``: RGBA object photographs ``(h, w, 4)`` pasted in front of the scene before the warp
    (:func:`~.objects.paste_objects`); ``None``/empty (the default): none.
    ``street`` ``p`` in [0, 1]: with probability ``p`` the disparity takes the street-like layout of
    :func:`~.street.street_disparity` (ground plane to a horizon, walls, obstacles standing on the
    ground, a far field) instead of the global plane with per-segment planes; ``0`` (the default)
    draws nothing for it, so every pair is as it always was.
    """
    if height < 4 or width < 4:
        raise ValueError(f"image size must be at least 4x4, got {height}x{width}")
    max_disp = float(default_max_disp(width) if max_disp is None else max_disp)
    size = (height, width)
    if camera is not None:  # a stretching camera renders a source it resamples to (height, width)
        height, width, max_disp = camera.source_size(height, width, max_disp)
    k = check_supersample(supersample)
    height, width, max_disp = height * k, width * k, max_disp * k
    if image is None:
        photos = natural_images() if photos is None else photos
        if photos:
            src = photos[rng.integers(len(photos))]
        else:
            src = value_noise(rng, height, width, 3, base_cell=16.0, octaves=5)
    else:
        src = np.asarray(image, np.float32)
    sh, sw = src.shape[:2]
    # random crop with random scale, resized to (height, width)
    s = rng.uniform(0.5, 1.0) * min(sh / height, sw / width)
    ch, cw = max(2, int(height * s)), max(2, int(width * s))
    y0, x0 = rng.integers(0, sh - ch + 1), rng.integers(0, sw - cw + 1)
    crop = src[y0:y0 + ch, x0:x0 + cw]
    radius = int((ch / height - 1) / 2 + 0.5)  # a box about as wide as the shrink factor
    if antialias and radius >= 1:
        crop = _box_blur(crop, radius)
    left = _resize(crop, height, width)
    if rng.random() < 0.5:
        left = left[:, ::-1].copy()  # a mirrored photo is still a photo (the pair is built after)

    lab = _segments(left, rng, int(rng.integers(8, 40)))
    if edge_contrast > 0:
        lab = merge_flat_borders(lab, left, float(edge_contrast), step=k)
    if street > 0 and rng.random() < street:
        disp = street_disparity(rng, lab, max_disp)
    else:
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
        # global plane: disparity grows towards the bottom (ground-like) with prob. 0.6
        g_lo = rng.uniform(0.0, 0.3) * max_disp
        g_hi = rng.uniform(0.4, 0.9) * max_disp
        grad_y = (g_hi - g_lo) / height if rng.random() < 0.6 else 0.0
        base = g_lo + grad_y * ys
        # per-segment planes: the global plane plus, for some segments, an offset (a depth
        # discontinuity along the segment's colour edges) and a small extra slant
        big, mx, my = segment_stats(lab, xs, ys)  # small fragments stay on the global plane (no speckle)
        nseg = big.shape[0]
        off = rng.uniform(-0.15, 0.3, nseg) * max_disp * (rng.random(nseg) < 0.4) * big
        sa = rng.uniform(-0.05, 0.05, nseg) * (rng.random(nseg) < 0.5) * big
        sb = rng.uniform(-0.05, 0.05, nseg) * (rng.random(nseg) < 0.5) * big
        disp = base + off[lab] + sa[lab] * (xs - mx[lab]) + sb[lab] * (ys - my[lab])
        disp = np.clip(disp, 0.0, max_disp).astype(np.float32)
    if cutouts:
        left, disp, lab = paste_objects(rng, left, disp, lab, cutouts, max_disp)
    right, owner = forward_warp(left, disp, lab, fill_texture=noise_bank()[rng.integers(len(noise_bank()))],
                                fill_rng=rng)
    noc = visible_mask(disp, lab, owner)
    pair = downsample_pair(RenderedPair(left, right, disp, noc, lab, owner), k)
    return finish(rng, pair, photometric_noise, camera, size, clip=False)


def forward_warp(left: np.ndarray, disp: np.ndarray, labels: np.ndarray,
                 fill_texture: np.ndarray | None = None, fill_rng: np.random.Generator | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Render the right view from the left view and its disparity by scanline forward warping.

    Each pair of horizontally adjacent left pixels of the same segment (the same surface) spans a
    linear piece ``[x - d(x), x + 1 - d(x + 1)]`` in the right view; every integer right position
    inside it receives the linearly interpolated colour and disparity; a z-buffer keeps the
    largest disparity (nearest). Positions no piece covers are holes, filled from the hole's
    background side (the neighbour with smaller disparity), replicated along the row, plus the
    zero-mean detail of ``fill_texture`` (if given) so the holes are not flat streaks.

    Args:
        left: ``(H, W, 3)``; disp: ``(H, W)`` px; labels: ``(H, W)`` int segment ids.

    Returns:
        ``(right (H, W, 3) float32, owner (H, W) int)``: the segment label each right pixel was
        rendered from, ``-1`` at filled holes.
    """
    h, w = disp.shape
    # flat (row-major) indices throughout: np.take is much faster than 2-D fancy indexing
    dflat = disp.reshape(-1).astype(np.float32)
    xr = (np.arange(w, dtype=np.float32)[None, :] - disp).reshape(-1)  # right positions of left px
    same = np.zeros((h, w), bool)  # x and x+1 belong to one segment (one surface)
    same[:, :-1] = labels[:, 1:] == labels[:, :-1]
    fa = np.arange(h * w)
    fb = fa + same.reshape(-1)  # piece end: the next pixel, or the pixel itself (zero length)
    row_base = (fa // w) * w
    pa, pb = xr, np.take(xr, fb)
    lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
    span = int(np.ceil((hi - lo).max())) + 1
    start = np.ceil(lo).astype(np.int64)
    length = pb - pa
    inv_len = np.where(np.abs(length) > 1e-6, 1.0 / np.where(length == 0, 1, length), 0.0).astype(np.float32)
    keys, vals_d, src_a, src_b, ts = [], [], [], [], []
    for k in range(span + 1):
        xi = start + k
        ok = np.nonzero((xi <= hi + 1e-4) & (xi >= 0) & (xi <= w - 1))[0]
        if ok.size == 0:
            continue
        xk = np.take(xi, ok)
        t = np.clip((xk - np.take(pa, ok)) * np.take(inv_len, ok), 0, 1).astype(np.float32)
        a_, b_ = np.take(fa, ok), np.take(fb, ok)
        keys.append(np.take(row_base, ok) + xk)
        vals_d.append(np.take(dflat, a_) * (1 - t) + np.take(dflat, b_) * t)
        src_a.append(a_)
        src_b.append(b_)
        ts.append(t)
    right = np.zeros((h * w, 3), np.float32)
    zb = np.full(h * w, -1.0, np.float32)
    owner = np.full(h * w, -1, labels.dtype)
    if keys:
        key, vd = np.concatenate(keys), np.concatenate(vals_d)
        sa, sb, ts = np.concatenate(src_a), np.concatenate(src_b), np.concatenate(ts)
        order = np.lexsort((vd, key))  # by key, then disparity ascending: the last per key wins
        key_s = key[order]
        last = np.ones(key_s.size, bool)
        last[:-1] = key_s[1:] != key_s[:-1]
        sel = order[last]
        kk, a_, b_ = key[sel], sa[sel], sb[sel]
        t = ts[sel][:, None]
        lflat = left.reshape(-1, 3)
        right[kk] = np.take(lflat, a_, axis=0) * (1 - t) + np.take(lflat, b_, axis=0) * t
        zb[kk] = vd[sel]
        owner[kk] = np.take(labels.reshape(-1), a_)
    right, zb, owner = right.reshape(h, w, 3), zb.reshape(h, w), owner.reshape(h, w)
    covered = zb >= 0
    # hole filling: for each hole pixel take the nearer-in-x covered neighbour whose disparity is
    # smaller (background), found by running index scans to the left and right
    idx = np.where(covered, np.arange(w)[None, :], -1)
    left_idx = np.maximum.accumulate(idx, axis=1)
    idx_r = np.where(covered, np.arange(w)[None, :], w)
    right_idx = np.minimum.accumulate(idx_r[:, ::-1], axis=1)[:, ::-1]
    rr = np.arange(h)[:, None].repeat(w, 1)
    has_l, has_r = left_idx >= 0, right_idx < w
    dl = np.where(has_l, zb[rr, np.clip(left_idx, 0, w - 1)], np.inf)
    dr = np.where(has_r, zb[rr, np.clip(right_idx, 0, w - 1)], np.inf)
    use_l = dl <= dr
    src_x = np.where(use_l, left_idx, right_idx)
    hole = ~covered & (has_l | has_r)
    fill = right[rr[hole], src_x[hole]]
    if fill_texture is not None and hole.any():
        frng = fill_rng if fill_rng is not None else np.random.default_rng(0)
        hy, hx = np.nonzero(hole)
        ox, oy = frng.uniform(0, 1000, 2)
        detail = _bilinear(fill_texture, hx.astype(np.float32) + np.float32(ox),
                           hy.astype(np.float32) + np.float32(oy), mirror=True).mean(axis=1, keepdims=True)
        fill = fill + (detail - detail.mean(axis=0)) * np.float32(frng.uniform(0.2, 0.6))
    right[hole] = np.clip(fill, 0, 1)
    return right, owner
