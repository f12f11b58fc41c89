import struct

import numpy as np
import pytest

from frsnet.io.pfm import read_pfm, write_pfm


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("shape", [(5, 7), (4, 6, 3)])
def test_round_trip(tmp_path, little_endian, shape):
    rng = np.random.default_rng(0)
    a = rng.normal(size=shape).astype(np.float32) * 100
    a.flat[0] = np.inf
    p = tmp_path / "x.pfm"
    write_pfm(p, a, little_endian=little_endian)
    b = read_pfm(p)
    assert b.dtype == np.float32 and b.shape == shape
    np.testing.assert_array_equal(a, b)
    scale = p.read_bytes().split(b"\n")[2]
    assert (float(scale) < 0) == little_endian


@pytest.mark.parametrize("endian,scale", [("<", b"-1.0"), (">", b"1.0")])
def test_bottom_up_order_hand_written(tmp_path, endian, scale):
    # 2 rows x 3 cols; the file stores the bottom image row first.
    top, bottom = [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]
    payload = struct.pack(endian + "6f", *(bottom + top))
    p = tmp_path / "h.pfm"
    p.write_bytes(b"Pf\n3 2\n" + scale + b"\n" + payload)
    np.testing.assert_array_equal(read_pfm(p), np.array([top, bottom], np.float32))


def test_colour_interleaved_hand_written(tmp_path):
    # 1x2 colour image: pixel (r,g,b) interleaved.
    payload = struct.pack("<6f", 1, 2, 3, 4, 5, 6)
    p = tmp_path / "c.pfm"
    p.write_bytes(b"PF\n2 1\n-1\n" + payload)
    np.testing.assert_array_equal(read_pfm(p), np.array([[[1, 2, 3], [4, 5, 6]]], np.float32))


def test_errors(tmp_path):
    p = tmp_path / "bad.pfm"
    p.write_bytes(b"P6\n1 1\n255\n\0\0\0")
    with pytest.raises(ValueError, match="bad.pfm"):
        read_pfm(p)
    p.write_bytes(b"Pf\n4 4\n-1\n" + b"\0" * 8)
    with pytest.raises(ValueError, match="truncated"):
        read_pfm(p)
    with pytest.raises(FileNotFoundError):
        read_pfm(tmp_path / "missing.pfm")
    with pytest.raises(ValueError):
        write_pfm(tmp_path / "y.pfm", np.zeros((2, 2, 2)))


def test_tall_map_round_trips_across_write_blocks(tmp_path):
    a = np.random.default_rng(2).standard_normal((600, 7)).astype(np.float32)  # > 2 blocks of 256 rows
    write_pfm(tmp_path / "a.pfm", a)
    np.testing.assert_array_equal(read_pfm(tmp_path / "a.pfm"), a)
