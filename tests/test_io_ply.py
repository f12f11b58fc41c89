"""Binary PLY point clouds: back-projection against an explicit loop, and the file parses back."""
import numpy as np
import pytest

from frsnet.io.calib import disparity_to_depth
from frsnet.io.ply import depth_to_points, write_ply


def read_binary_ply(path):
    """A tiny independent PLY reader: ascii header, binary_little_endian vertex records."""
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    assert lines[0] == "ply" and lines[1] == "format binary_little_endian 1.0"
    n, props = None, []
    for ln in lines[2:]:
        parts = ln.split()
        if parts[0] == "element":
            assert parts[1] == "vertex"
            n = int(parts[2])
        elif parts[0] == "property":
            props.append((parts[2], {"float": "<f4", "uchar": "u1"}[parts[1]]))
    rec = np.dtype(props)
    assert len(data) - end == n * rec.itemsize, "payload size must match the vertex count"
    v = np.frombuffer(data[end:], rec, count=n)
    return np.stack([v["x"], v["y"], v["z"]], 1), np.stack([v["red"], v["green"], v["blue"]], 1)


def test_points_against_explicit_loop():
    rng = np.random.default_rng()
    h, w = 7, 9
    depth = (rng.random((h, w)) * 10).astype(np.float32)
    depth[rng.random((h, w)) < 0.3] = 0
    img = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    f, fy, cx, cy = 50.0, 52.0, 3.7, 2.2
    pts, cols = depth_to_points(depth, img, f, cx, cy, fy)
    want_p, want_c = [], []
    for v in range(h):
        for u in range(w):
            z = float(depth[v, u])
            if z > 0:
                want_p.append(((u - cx) * z / f, (v - cy) * z / fy, z))
                want_c.append(img[v, u])
    np.testing.assert_allclose(pts, np.array(want_p), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(cols, np.array(want_c))


def test_ply_round_trip_from_disparity(tmp_path):
    # synthetic disparity: a plane at 2 m (f = 100 px, B = 0.1 m -> 5 px) with one invalid pixel
    h, w = 4, 5
    disp = np.full((h, w), 5.0, np.float32)
    disp[1, 2] = 0.0
    img = np.zeros((h, w, 3), np.float32)
    img[..., 0] = 1.0  # red, float input is converted to uint8
    depth = disparity_to_depth(disp, 100.0, 0.1)
    pts, cols = depth_to_points(depth, img, 100.0)  # principal point = image centre (2, 1.5)
    write_ply(tmp_path / "c.ply", pts, cols)
    p, c = read_binary_ply(tmp_path / "c.ply")
    assert len(p) == h * w - 1
    np.testing.assert_allclose(p[:, 2], 2.0, rtol=1e-6)
    # the pixel at (u=0, v=0) is 2 px left and 1.5 px above the centre: X = -2*2/100, Y = -1.5*2/100
    np.testing.assert_allclose(p[0], [-0.04, -0.03, 2.0], rtol=1e-5)
    np.testing.assert_allclose(p[-1], [0.04, 0.03, 2.0], rtol=1e-5)
    assert (c == [255, 0, 0]).all()


def test_empty_cloud_and_errors(tmp_path):
    pts, cols = depth_to_points(np.zeros((3, 3)), np.zeros((3, 3, 3), np.uint8), 10.0)
    write_ply(tmp_path / "e.ply", pts, cols)
    p, _ = read_binary_ply(tmp_path / "e.ply")
    assert p.shape == (0, 3)
    with pytest.raises(ValueError):
        depth_to_points(np.zeros((3, 3)), np.zeros((3, 4, 3), np.uint8), 10.0)
    with pytest.raises(ValueError):
        write_ply(tmp_path / "x.ply", np.zeros((2, 3)), np.zeros((2, 3), np.float32))
