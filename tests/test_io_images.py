"""Image reading: formats, bit depths, channel handling, and clear errors for bad files."""
import numpy as np
import pytest
from PIL import Image

from frsnet.io.images import ImageReadError, image_size, list_images, read_image, to_float_rgb


def _rgb(h=9, w=14):
    return np.random.default_rng().integers(0, 256, size=(h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("ext", ["png", "ppm", "tif", "bmp"])
def test_lossless_8bit_rgb(tmp_path, ext):
    a = _rgb()
    Image.fromarray(a).save(tmp_path / f"a.{ext}")
    got = read_image(tmp_path / f"a.{ext}")
    assert got.dtype == np.float32 and got.shape == (9, 14, 3)
    np.testing.assert_allclose(got, a / 255.0, atol=1e-7)


def test_jpeg_is_close(tmp_path):
    a = np.full((16, 16, 3), 120, np.uint8)
    Image.fromarray(a).save(tmp_path / "a.jpg", quality=95)
    assert np.abs(read_image(tmp_path / "a.jpg") - 120 / 255).max() < 3 / 255


@pytest.mark.parametrize("ext", ["png", "pgm", "tif"])
def test_grey_replicated(tmp_path, ext):
    g = _rgb()[..., 0]
    Image.fromarray(g).save(tmp_path / f"g.{ext}")
    got = read_image(tmp_path / f"g.{ext}")
    assert got.shape == (9, 14, 3)
    for c in range(3):
        np.testing.assert_allclose(got[..., c], g / 255.0, atol=1e-7)


def test_grey_16bit_png_and_tiff(tmp_path):
    g = np.random.default_rng().integers(0, 65536, size=(5, 7), dtype=np.uint16)
    Image.fromarray(g).save(tmp_path / "g.png")
    Image.fromarray(g).save(tmp_path / "g.tif")
    for name in ("g.png", "g.tif"):
        got = read_image(tmp_path / name)
        np.testing.assert_allclose(got[..., 1], g / 65535.0, atol=1e-7)


@pytest.mark.parametrize("name,alpha", [("c16.png", False), ("c16a.png", True), ("c16.tif", False)])
def test_colour_16bit_keeps_all_bits(tmp_path, name, alpha):
    cv2 = pytest.importorskip("cv2")
    a = np.random.default_rng().integers(0, 65536, size=(6, 8, 3), dtype=np.uint16)
    bgr = a[..., ::-1]  # OpenCV writes BGR(A)
    if alpha:
        bgr = np.concatenate([bgr, np.zeros_like(a[..., :1])], axis=2)
    cv2.imwrite(str(tmp_path / name), np.ascontiguousarray(bgr))
    got = read_image(tmp_path / name)
    np.testing.assert_allclose(got, a / 65535.0, atol=1e-7)


def test_rgba_and_palette(tmp_path):
    a = _rgb()
    rgba = np.concatenate([a, np.zeros((9, 14, 1), np.uint8)], axis=2)  # fully transparent alpha
    Image.fromarray(rgba).save(tmp_path / "a.png")
    np.testing.assert_allclose(read_image(tmp_path / "a.png"), a / 255.0, atol=1e-7)
    Image.fromarray(a).convert("P").save(tmp_path / "p.png")
    got = read_image(tmp_path / "p.png")
    assert got.shape == (9, 14, 3)


def test_missing_corrupt_truncated(tmp_path):
    with pytest.raises(ImageReadError, match="no such file"):
        read_image(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"this is not an image at all")
    with pytest.raises(ImageReadError, match="junk.png"):
        read_image(tmp_path / "junk.png")
    Image.fromarray(_rgb(64, 64)).save(tmp_path / "full.png")
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    assert image_size(tmp_path / "cut.png") == (64, 64)  # the header is intact...
    with pytest.raises(ImageReadError, match="cut.png.*truncated"):  # ...the data is not
        read_image(tmp_path / "cut.png")
    with pytest.raises(ImageReadError, match="directory"):
        read_image(tmp_path)


def test_to_float_rgb_rules():
    assert to_float_rgb(np.zeros((2, 3), np.uint8)).shape == (2, 3, 3)
    np.testing.assert_allclose(to_float_rgb(np.full((1, 1, 4), 65535, np.uint16)), 1.0)
    np.testing.assert_allclose(to_float_rgb(np.full((1, 1), 0.25, np.float64)), 0.25)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        to_float_rgb(np.full((2, 2, 3), 200.0))
    with pytest.raises(ValueError):
        to_float_rgb(np.zeros((2, 2, 5), np.uint8))
    with pytest.raises(ValueError):
        to_float_rgb(np.zeros((0, 2, 3), np.uint8))


def test_list_images_sorted_and_filtered(tmp_path):
    for n in ("b.png", "a.jpg", "c.txt", ".hidden.png", "d.TIF"):
        (tmp_path / n).write_bytes(b"x")
    assert [p.name for p in list_images(tmp_path)] == ["a.jpg", "b.png", "d.TIF"]


def test_compact_read_keeps_8_bit_files_as_decoded(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    Image.fromarray(rgb[..., 0]).save(tmp_path / "g.png")
    Image.fromarray((rgb[..., 0].astype(np.uint16) * 257)).save(tmp_path / "g16.png")
    got = read_image(tmp_path / "c.png", compact=True)
    assert got.dtype == np.uint8 and got.shape == (5, 7, 3)
    np.testing.assert_array_equal(got, rgb)
    # the same values the float reader gives, once divided by 255 as FRSNet does
    np.testing.assert_array_equal(got.astype(np.float32) / np.float32(255), read_image(tmp_path / "c.png"))
    grey = read_image(tmp_path / "g.png", compact=True)
    assert grey.dtype == np.uint8 and grey.shape == (5, 7, 3) and (grey == rgb[..., :1]).all()
    deep = read_image(tmp_path / "g16.png", compact=True)  # not 8-bit: float as usual
    assert deep.dtype == np.float32


def _with_orientation(path, a, orientation, **save):
    img = Image.fromarray(a)
    exif = img.getexif()
    exif[0x0112] = orientation
    img.save(path, exif=exif.tobytes(), **save)


@pytest.mark.parametrize("ext", ["png", "jpg", "tif"])
@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_is_applied_as_pillow_does(tmp_path, ext, orientation):
    """A camera's portrait shot is stored as landscape data plus an EXIF tag: read as displayed
    (the reference: Pillow's own ImageOps.exif_transpose of the same file)."""
    from PIL import ImageOps

    path = tmp_path / f"o.{ext}"
    _with_orientation(path, _rgb(9, 14), orientation, **({"quality": 95} if ext == "jpg" else {}))
    with Image.open(path) as img:
        ref = np.asarray(ImageOps.exif_transpose(img).convert("RGB"))
    assert ref.shape[:2] == ((14, 9) if orientation >= 5 else (9, 14))  # TIFF: Pillow's decoder turns it
    np.testing.assert_allclose(read_image(path), ref / 255.0, atol=1e-7)
    np.testing.assert_array_equal(read_image(path, compact=True), ref)
    assert image_size(path) == ref.shape[:2]


def test_a_pair_with_a_rotation_tag_is_predicted_as_displayed(tmp_path):
    """Both views tagged 'turn a quarter clockwise': the disparity has the displayed shape."""
    import frsnet

    a = _rgb(40, 64)
    _with_orientation(tmp_path / "l.png", a, 6)
    _with_orientation(tmp_path / "r.png", np.roll(a, -3, axis=0), 6)  # rows: columns once turned
    disp = np.asarray(frsnet.predict(tmp_path / "l.png", tmp_path / "r.png", model="frsnet_aa_fast_tiny",
                                     weights=None, hybrid="none", device="cpu"))
    assert disp.shape == (64, 40)
