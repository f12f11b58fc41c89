"""A street-like disparity layout for photo pairs: a ground plane to the horizon, things standing on it.

The default photo layout (:func:`~.single_photo.generate_photo`) is a global plane plus random
per-segment planes: fine for indoor clutter, but it never shows the geometry of a driving scene,
where most pixels lie on a few planes a pinhole camera over a road sees (KITTI's frames, a robot's):

* the **ground**: a plane below the horizon row ``y_h`` whose disparity grows linearly towards the
  bottom, ``d = d_far + k * (y - y_h)`` (a flat road: ``d = f B / Z`` and ``y - y_h = f H / Z``);
* **walls** along the road (façades, hedges, parked rows): vertical planes parallel to the driving
  direction, whose disparity grows linearly towards their side of the image from the vanishing
  point ``x_v``, ``d = d_far + a * |x - x_v|``, and is constant down a column;
* **obstacles** (cars, poles, people): fronto-parallel, standing on the ground, so their disparity
  is the ground's at their bottom row (no depth edge where they touch the road, one on their sides
  and top), with a small slant across some of them;
* the **far** field above the horizon (sky, distant buildings): near ``d_far``, a few px at most.

Below the horizon nothing lies behind the ground (``d >= d_ground(y)``), as a camera above a road sees.

Each colour segment of the photo takes one of these roles, so the depth edges still follow the
photo's colour edges, and the right view is rendered by the same z-buffered forward warp.

    disp = street_disparity(rng, labels, max_disp)   # (H, W) float32 px in [0, max_disp]
"""
from __future__ import annotations

import numpy as np

from .sample import segment_stats

GROUND, OBSTACLE, WALL, FAR = 0, 1, 2, 3  # segment roles (``street_roles``)


def street_roles(rng: np.random.Generator, below: np.ndarray, big: np.ndarray,
                 wall_side: np.ndarray) -> np.ndarray:
    """Each segment's role ``(n,)`` int (``GROUND|OBSTACLE|WALL|FAR``).

    Args:
        below: ``(n,)`` bool, the segment's centroid lies below the horizon.
        big: ``(n,)`` bool, the segment is large enough to stand out (small fragments lie on the
            ground below the horizon and in the far field above it: no speckle).
        wall_side: ``(n,)`` bool, a wall exists on the segment's side of the vanishing point.

    Below the horizon: ground 50 %, obstacle 35 %, wall 15 %; above: far 50 %, wall 30 %,
    obstacle 20 %; a wall where its side has none becomes an obstacle.
    """
    r = rng.random(below.shape[0])
    role = np.where(below, np.where(r < 0.5, GROUND, np.where(r < 0.85, OBSTACLE, WALL)),
                    np.where(r < 0.5, FAR, np.where(r < 0.8, WALL, OBSTACLE)))
    role = np.where((role == WALL) & ~wall_side, OBSTACLE, role)
    return np.where(big, role, np.where(below, GROUND, FAR))


def street_disparity(rng: np.random.Generator, labels: np.ndarray, max_disp: float) -> np.ndarray:
    """A street-like piecewise-planar disparity ``(H, W)`` float32 px in ``[0, max_disp]`` over the
    segments ``labels`` ``(H, W)`` int ``0 … n-1`` (module docstring).

    Draws: horizon ``y_h`` in ``[0.2, 0.5] H``, far disparity ``d_far`` in ``[0, 0.03] max_disp``,
    bottom-row ground disparity in ``[0.5, 0.95] max_disp``, vanishing point ``x_v`` in
    ``[0.3, 0.7] W``, a wall on each side with probability 0.6 (reaching ``[0.3, 1.0] max_disp``
    at the image border), each segment's role (:func:`street_roles`), the far field's spread and
    the obstacles' slants. An obstacle's bottom row is its segment's lowest pixel; one whose bottom
    lies above the horizon is far away (``d_far`` to ``2 d_far``). Every pixel is at least as near
    as the ground at its row (a point seen below the horizon stands on or above the ground, so in
    front of it): a wall near the vanishing point or a far segment reaching below the horizon
    follows the ground there instead of opening a hole through it.
    """
    h, w = labels.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    y_h = rng.uniform(0.2, 0.5) * h
    d_far = rng.uniform(0.0, 0.03) * max_disp
    k = (rng.uniform(0.5, 0.95) * max_disp - d_far) / (h - y_h)  # ground px of disparity per row
    x_v = rng.uniform(0.3, 0.7) * w
    walls = rng.random(2) < 0.6  # (left of x_v, right of x_v)
    reach = rng.uniform(0.3, 1.0, 2) * max_disp - d_far
    slope = reach / np.array([x_v, w - x_v])  # px of disparity per column away from x_v

    big, mx, my = segment_stats(labels, xs, ys)
    n = big.shape[0]
    bottom = np.zeros(n, np.float32)
    np.maximum.at(bottom, labels.ravel(), ys.ravel())
    right_side = mx >= x_v
    role = street_roles(rng, my > y_h, big, np.where(right_side, walls[1], walls[0]))
    far = d_far * rng.uniform(0.5, 1.5, n)
    stand = np.where(bottom > y_h, d_far + k * (bottom - y_h), d_far * rng.uniform(1.0, 2.0, n))
    tilt = rng.uniform(-0.05, 0.05, n) * (rng.random(n) < 0.3)  # px per column across an obstacle

    ground = d_far + k * np.maximum(ys - y_h, 0.0)
    wall = d_far + np.where(xs >= x_v, slope[1] * (xs - x_v), slope[0] * (x_v - xs))
    obstacle = stand[labels] + tilt[labels] * (xs - mx[labels])
    r = role[labels]
    disp = np.select([r == GROUND, r == OBSTACLE, r == WALL], [ground, obstacle, wall], far[labels])
    disp = np.maximum(disp, ground)  # nothing below the horizon lies behind the ground
    return np.clip(disp, 0.0, max_disp).astype(np.float32)
