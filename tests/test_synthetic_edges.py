"""Photo pairs whose depth edges follow the photo's edges (``edge_contrast``, single_photo.py)."""
from __future__ import annotations

import numpy as np
import pytest

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.data.synthetic.single_photo import border_contrast, generate_photo, merge_flat_borders


def _contrast_loops(img, step):
    h, w = img.shape[:2]
    a = step // 2
    dx = np.zeros((h, w - 1), np.float32)
    dy = np.zeros((h - 1, w), np.float32)
    for y in range(h):
        for x in range(w - 1):  # the border between x and x + 1
            x0, x1 = min(max(x - (step - 1 - a), 0), w - 1), min(max(x + 1 + a, 0), w - 1)
            dx[y, x] = max(abs(float(img[y, x1, c]) - float(img[y, x0, c])) for c in range(img.shape[2]))
    for y in range(h - 1):
        for x in range(w):
            y0, y1 = min(max(y - (step - 1 - a), 0), h - 1), min(max(y + 1 + a, 0), h - 1)
            dy[y, x] = max(abs(float(img[y1, x, c]) - float(img[y0, x, c])) for c in range(img.shape[2]))
    return dx, dy


def _merge_loops(labels, img, threshold, step):
    """Reference: count every border pixel pair per segment pair, merge by relabelling until stable."""
    h, w = labels.shape
    dx, dy = _contrast_loops(img, step)
    total, strong = {}, {}
    for y in range(h):
        for x in range(w):
            for (yy, xx, c) in ((y, x + 1, dx[y, x] if x + 1 < w else 0), (y + 1, x, dy[y, x] if y + 1 < h else 0)):
                if yy >= h or xx >= w or labels[y, x] == labels[yy, xx]:
                    continue
                k = tuple(sorted((int(labels[y, x]), int(labels[yy, xx]))))
                total[k] = total.get(k, 0) + 1
                strong[k] = strong.get(k, 0) + (c >= threshold)
    group = {int(i): int(i) for i in np.unique(labels)}
    changed = True
    while changed:
        changed = False
        for (i, j), t in total.items():
            if strong[(i, j)] < 0.5 * t and group[i] != group[j]:
                gi, gj = group[i], group[j]
                for k in group:
                    if group[k] == gj:
                        group[k] = gi
                changed = True
    return np.vectorize(group.get)(labels)


def _same_partition(a, b):
    pairs = set(zip(a.ravel().tolist(), b.ravel().tolist()))
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


@pytest.mark.parametrize("step", [1, 2, 3])
def test_border_contrast_matches_loops(step):
    rng = np.random.default_rng(step)
    img = rng.random((7, 9, 3)).astype(np.float32)
    dx, dy = border_contrast(img, step)
    rx, ry = _contrast_loops(img, step)
    np.testing.assert_allclose(dx, rx, atol=1e-6)
    np.testing.assert_allclose(dy, ry, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_merge_flat_borders_matches_loops(seed):
    rng = np.random.default_rng(seed)
    h, w = 12, 14
    # blocky labels (4x4 cells) and an image that is flat in some cells and edged in others
    labels = rng.integers(0, 6, (h // 4 + 1, w // 4 + 1)).repeat(4, 0).repeat(4, 1)[:h, :w]
    _, labels = np.unique(labels, return_inverse=True)
    labels = labels.reshape(h, w)
    img = (rng.random((h // 4 + 1, w // 4 + 1, 3)) < 0.5).astype(np.float32).repeat(4, 0).repeat(4, 1)[:h, :w]
    img += rng.normal(0, 0.01, img.shape).astype(np.float32)
    step = int(rng.integers(1, 3))
    got = merge_flat_borders(labels, img, 0.3, step)
    ref = _merge_loops(labels, img, 0.3, step)
    assert _same_partition(got, ref)
    assert got.min() == 0 and got.max() == len(np.unique(got)) - 1  # relabelled 0 ... n-1
    # a coarsening: every new segment is a union of old ones
    assert all(len(np.unique(got[labels == i])) == 1 for i in np.unique(labels))


def test_merge_off_and_flat_image():
    labels = np.arange(4).repeat(5).reshape(4, 5)
    img = np.zeros((4, 5, 3), np.float32)
    assert merge_flat_borders(labels, img, 0.0) is labels
    assert np.unique(merge_flat_borders(labels, img, 0.05)).size == 1  # nothing to keep apart


def test_photo_depth_edges_only_at_photo_edges():
    """A photo of two flat halves: with merging, every depth edge lies on the one colour edge."""
    h, w = 64, 96
    img = np.zeros((h, w, 3), np.float32)
    img[:, w // 2:] = 0.8
    found = 0
    for seed in range(6):
        s0 = generate_photo(np.random.default_rng(seed), h, w, 24.0, photometric_noise=False, image=img)
        s1 = generate_photo(np.random.default_rng(seed), h, w, 24.0, photometric_noise=False, image=img,
                            edge_contrast=0.05)
        jump0 = np.abs(np.diff(s0.disp, axis=1)) > 1.0
        jump1 = np.abs(np.diff(s1.disp, axis=1)) > 1.0
        jump1 |= np.pad(np.abs(np.diff(s1.disp, axis=0)) > 1.0, ((0, 1), (0, 0)))[:, :-1]
        # the photo was mirrored with prob. 1/2, the edge stays at the centre column +-1 (crop scale)
        cols = np.nonzero(jump1.any(axis=0))[0]
        assert np.all(np.abs(cols - (w // 2 - 1)) <= 2), cols
        found += int(jump0[:, np.abs(np.arange(w - 1) - (w // 2 - 1)) > 2].any())
    assert found > 0  # without merging, the Voronoi cells cut the flat halves


def test_edge_contrast_zero_is_the_old_stream():
    a = SyntheticStereoDataset((32, 48), length=2, seed=5, mode="photo", photometric=False)
    b = SyntheticStereoDataset((32, 48), length=2, seed=5, mode="photo", photometric=False, edge_contrast=0.0)
    for i in range(2):
        np.testing.assert_array_equal(a.sample(i).right, b.sample(i).right)
        np.testing.assert_array_equal(a.sample(i).disp, b.sample(i).disp)


@pytest.mark.parametrize("bad", [-0.1, 1.0, "x"])
def test_edge_contrast_validated(bad):
    with pytest.raises(ValueError, match="edge_contrast"):
        SyntheticStereoDataset((32, 48), length=2, mode="photo", edge_contrast=bad)
