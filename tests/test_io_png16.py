"""16-bit PNG (KITTI disparity, millimetre depth): encoder checked by independent decoders."""
import numpy as np
import pytest
from PIL import Image

from frsnet.io.png16 import (
    depth_to_uint16,
    disparity_to_uint16,
    encode_png16,
    read_depth_png,
    read_disparity_png,
    read_png16,
    write_depth_png,
    write_disparity_png,
    write_png16,
)


@pytest.mark.parametrize("shape", [(1, 1), (7, 13), (40, 61)])
def test_encoder_matches_pillow_and_opencv(tmp_path, shape):
    rng = np.random.default_rng()
    v = rng.integers(0, 65536, size=shape, dtype=np.uint16)
    v.flat[0], v.flat[-1] = 65535, 0
    p = tmp_path / "v.png"
    write_png16(p, v)
    with Image.open(p) as img:
        assert img.mode.startswith("I")
        np.testing.assert_array_equal(np.asarray(img).astype(np.int64), v.astype(np.int64))
    cv2 = pytest.importorskip("cv2")
    got = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, v)


def test_disparity_round_trip_within_1_256(tmp_path):
    rng = np.random.default_rng()
    d = (rng.random((30, 50)) * 200).astype(np.float32) + 0.01
    invalid = rng.random(d.shape) < 0.2
    d[invalid] = 0
    d[0, 0], d[0, 1], d[0, 2] = np.nan, np.inf, -3.0
    invalid[0, :3] = True
    write_disparity_png(tmp_path / "d.png", d)
    back, valid = read_disparity_png(tmp_path / "d.png")
    assert back.dtype == np.float32 and back.shape == d.shape
    np.testing.assert_array_equal(valid, ~invalid)
    assert np.abs(back[valid] - d[valid]).max() <= 1 / 512 + 1e-6  # rounding: half of 1/256
    assert (back[~valid] == 0).all()


def test_kitti_encoding_explicit():
    d = np.array([[0.0, 1.0, 1 / 512 * 0.5, 300.0, 10.5, np.nan]], np.float32)
    v = disparity_to_uint16(d)
    # reference: explicit per-pixel rule
    want = []
    for x in d[0]:
        if not np.isfinite(x) or x <= 0:
            want.append(0)
        else:
            want.append(int(min(max(round(float(x) * 256), 1), 65535)))
    assert v[0].tolist() == want
    assert v[0].tolist() == [0, 256, 1, 65535, 2688, 0]


def test_reads_png_written_by_pillow(tmp_path):
    # a KITTI-style ground-truth file written by another library reads back the same
    v = np.array([[0, 256, 512], [1000, 65535, 7]], np.uint16)
    Image.fromarray(v).save(tmp_path / "gt.png")
    np.testing.assert_array_equal(read_png16(tmp_path / "gt.png"), v)


def test_depth_millimetres(tmp_path):
    z = np.array([[0.5, 1.2344, 0.0, 70.0], [np.inf, 65.535, 0.0004, 3.0]], np.float32)
    assert depth_to_uint16(z).tolist() == [[500, 1234, 0, 0], [0, 65535, 0, 3000]]
    write_depth_png(tmp_path / "z.png", z)
    back = read_depth_png(tmp_path / "z.png")
    np.testing.assert_allclose(back, [[0.5, 1.234, 0, 0], [0, 65.535, 0, 3.0]], atol=1e-6)


def test_text_chunk_and_errors(tmp_path):
    data = encode_png16(np.zeros((2, 3), np.uint16), text={"frsnet.note": "hello"})
    (tmp_path / "t.png").write_bytes(data)
    with Image.open(tmp_path / "t.png") as img:
        assert img.text["frsnet.note"] == "hello"
    with pytest.raises(ValueError):
        encode_png16(np.zeros((2, 3), np.float32))
    with pytest.raises(ValueError):
        encode_png16(np.zeros((0, 3), np.uint16))
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(ValueError, match="greyscale"):
        read_png16(tmp_path / "rgb.png")


def test_maps_taller_than_one_block_round_trip_exactly(tmp_path):
    """The encoders work ROWS rows at a time (bounded memory): seams between blocks must not show."""
    from frsnet.io import png16

    rng = np.random.default_rng(5)
    h = 2 * png16.ROWS + 37
    disp = rng.uniform(-2, 300, (h, 9)).astype(np.float32)
    disp[rng.random(disp.shape) < 0.1] = np.nan
    expect = np.zeros(disp.shape, np.uint16)  # the KITTI encoding, pixel by pixel
    for (y, x), d in np.ndenumerate(disp):
        if np.isfinite(d) and d > 0:
            expect[y, x] = min(max(int(np.rint(np.float64(d) * 256)), 1), 65535)
    got = png16.disparity_to_uint16(disp)
    np.testing.assert_array_equal(got, expect)
    png16.write_png16(tmp_path / "d.png", got)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "d.png")).astype(np.uint16), expect)
    depth = rng.uniform(0.1, 80, (h, 4))
    mm = png16.depth_to_uint16(depth)
    ref = np.where(np.rint(depth * 1000) > 65535, 0, np.rint(depth * 1000)).astype(np.uint16)
    np.testing.assert_array_equal(mm, ref)
