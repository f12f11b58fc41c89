"""Street-like photo pairs (``street``, street.py): the layout against an explicit per-pixel loop,
the geometry it promises, the option's plumbing and the old stream when it is off."""
from __future__ import annotations

import json

import numpy as np
import pytest

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.data.synthetic.sample import warp_residual
from frsnet.data.synthetic.single_photo import _segments, generate_photo
from frsnet.data.synthetic.street import FAR, GROUND, OBSTACLE, WALL, street_disparity, street_roles


def _roles_loop(r, below, big, wall_side):
    out = []
    for i in range(len(r)):
        if not big[i]:
            out.append(GROUND if below[i] else FAR)
        elif below[i]:
            role = GROUND if r[i] < 0.5 else OBSTACLE if r[i] < 0.85 else WALL
            out.append(OBSTACLE if role == WALL and not wall_side[i] else role)
        else:
            role = FAR if r[i] < 0.5 else WALL if r[i] < 0.8 else OBSTACLE
            out.append(OBSTACLE if role == WALL and not wall_side[i] else role)
    return np.array(out)


def _street_loop(rng, labels, max_disp):
    """Reference: the same draws in the same order, every segment statistic and pixel by explicit loops."""
    h, w = labels.shape
    n = int(labels.max()) + 1
    y_h = rng.uniform(0.2, 0.5) * h
    d_far = rng.uniform(0.0, 0.03) * max_disp
    k = (rng.uniform(0.5, 0.95) * max_disp - d_far) / (h - y_h)
    x_v = rng.uniform(0.3, 0.7) * w
    walls = rng.random(2) < 0.6
    reach = rng.uniform(0.3, 1.0, 2) * max_disp - d_far
    sx, sy, cnt, bottom = [0.0] * n, [0.0] * n, [0] * n, [0.0] * n
    for y in range(h):
        for x in range(w):
            s = labels[y, x]
            sx[s] += x
            sy[s] += y
            cnt[s] += 1
            bottom[s] = max(bottom[s], y)
    mx = [sx[i] / max(cnt[i], 1) for i in range(n)]
    my = [sy[i] / max(cnt[i], 1) for i in range(n)]
    big = [cnt[i] > 0.005 * h * w for i in range(n)]
    side = [bool(walls[1]) if mx[i] >= x_v else bool(walls[0]) for i in range(n)]
    role = _roles_loop(rng.random(n), [my[i] > y_h for i in range(n)], big, side)
    far = d_far * rng.uniform(0.5, 1.5, n)
    spread = rng.uniform(1.0, 2.0, n)
    tilt = rng.uniform(-0.05, 0.05, n) * (rng.random(n) < 0.3)
    out = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            s = labels[y, x]
            ground = d_far + k * max(y - y_h, 0.0)
            if role[s] == GROUND:
                d = ground
            elif role[s] == OBSTACLE:
                stand = d_far + k * (bottom[s] - y_h) if bottom[s] > y_h else d_far * spread[s]
                d = stand + tilt[s] * (x - mx[s])
            elif role[s] == WALL:
                d = d_far + (reach[1] / (w - x_v) * (x - x_v) if x >= x_v else reach[0] / x_v * (x_v - x))
            else:
                d = far[s]
            out[y, x] = min(max(max(d, ground), 0.0), max_disp)
    return out


def _labels(seed, h=36, w=60):
    rng = np.random.default_rng(seed)
    img = rng.random((h, w, 3)).astype(np.float32)
    return _segments(img, rng, int(rng.integers(8, 40)))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_street_disparity_matches_loops(seed):
    labels = _labels(seed)
    got = street_disparity(np.random.default_rng(100 + seed), labels, 30.0)
    ref = _street_loop(np.random.default_rng(100 + seed), labels, 30.0)
    assert got.dtype == np.float32 and got.shape == labels.shape
    np.testing.assert_allclose(got, ref, atol=1e-3)


def test_street_roles_match_loops():
    rng = np.random.default_rng(7)
    below, big, side = rng.random(200) < 0.5, rng.random(200) < 0.8, rng.random(200) < 0.5
    r = np.random.default_rng(8).random(200)
    got = street_roles(np.random.default_rng(8), below, big, side)
    np.testing.assert_array_equal(got, _roles_loop(r, below, big, side))
    assert set(got[below & big]) <= {GROUND, OBSTACLE, WALL} and set(got[~below & big]) <= {FAR, WALL, OBSTACLE}
    assert not np.any((got == WALL) & ~side)


def test_street_geometry():
    """The bottom rows hold the near ground (at least half the range before clipping) and the top
    rows lie farther than the bottom ones: a camera over a road."""
    for seed in range(6):
        labels = _labels(seed, 48, 96)
        d = street_disparity(np.random.default_rng(seed), labels, 40.0)
        assert d.min() >= 0 and d.max() <= 40.0
        assert np.median(d[-1]) > 0.45 * 40.0  # the ground near the camera: >= 0.5 max_disp minus clipping
        assert np.median(d[:3]) < np.median(d[-3:])


def test_street_pairs_fit_their_ground_truth():
    """The right view is the same z-buffered forward warp: the ground truth explains a street pair as
    well as a default one (same photos and seeds), and the pair is still a pure function of its seed."""
    def residual(street):
        ds = SyntheticStereoDataset((48, 96), length=6, seed=11, mode="photo", max_disp=[8, 32],
                                    photometric=False, street=street)
        return np.mean([warp_residual(ds.sample(i)) for i in range(6)])
    r0, r1 = residual(0.0), residual(1.0)
    assert r1 < 1.5 * r0 + 0.005, (r0, r1)
    a = generate_photo(np.random.default_rng(3), 40, 64, max_disp=20, street=1.0)
    b = generate_photo(np.random.default_rng(3), 40, 64, max_disp=20, street=1.0)
    np.testing.assert_array_equal(a.right, b.right)
    np.testing.assert_array_equal(a.disp, b.disp)
    assert a.disp.shape == (40, 64) and a.left.shape == (40, 64, 3) and 0 <= a.disp.min() <= a.disp.max() <= 20


def test_street_zero_is_the_old_stream():
    a = SyntheticStereoDataset((32, 48), length=2, seed=5, mode="photo", photometric=False)
    b = SyntheticStereoDataset((32, 48), length=2, seed=5, mode="photo", photometric=False, street=0.0)
    c = SyntheticStereoDataset((32, 48), length=2, seed=5, mode="photo", photometric=False, street=1.0)
    for i in range(2):
        np.testing.assert_array_equal(a.sample(i).right, b.sample(i).right)
        np.testing.assert_array_equal(a.sample(i).disp, b.sample(i).disp)
        assert not np.array_equal(a.sample(i).disp, c.sample(i).disp)


@pytest.mark.parametrize("bad", [-0.1, 1.5, "x", True])
def test_street_validated(bad):
    with pytest.raises(ValueError, match="street"):
        SyntheticStereoDataset((32, 48), length=2, mode="photo", street=bad)


def test_synth_cli_street(tmp_path, capsys):
    from frsnet.cli.main import main

    out = tmp_path / "s"
    assert main(["synth", str(out), "--count", "1", "--height", "32", "--width", "64", "--mode", "photo",
                 "--street", "1"]) == 0
    assert json.loads((out / "meta.json").read_text())["street"] == 1.0
    capsys.readouterr()
    assert main(["synth", str(tmp_path / "bad"), "--count", "1", "--street", "2"]) == 2
    assert "--street" in capsys.readouterr().err
