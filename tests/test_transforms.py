import numpy as np
import pytest
import torch

from frsnet.data.transforms import ColorJitter, Compose, RandomCrop, RandomVerticalFlip


def _item(h=20, w=30, seed=0):
    g = torch.Generator().manual_seed(seed)
    disp = torch.rand(1, h, w, generator=g) * 10
    valid = disp > 2
    return {"left": torch.rand(3, h, w, generator=g), "right": torch.rand(3, h, w, generator=g),
            "disp": disp * valid, "valid": valid, "disp_noc": disp * valid, "valid_noc": valid.clone(),
            "name": "x", "calib": {"cx": 15.0, "cy": 10.0, "focal": 100.0}}


@pytest.mark.parametrize("rng", [np.random.default_rng(0), torch.Generator().manual_seed(0)])
def test_crop_equals_slicing(rng):
    item = _item()
    crop = RandomCrop((8, 12))
    for _ in range(5):
        out = crop(item, rng)
        # find the offset from the left image, then every map must be the same slice
        found = None
        for y0 in range(20 - 8 + 1):
            for x0 in range(30 - 12 + 1):
                if torch.equal(item["left"][:, y0:y0 + 8, x0:x0 + 12], out["left"]):
                    found = (y0, x0)
        assert found is not None
        y0, x0 = found
        for k in ("right", "disp", "valid", "disp_noc", "valid_noc"):
            assert torch.equal(out[k], item[k][:, y0:y0 + 8, x0:x0 + 12]), k
        assert out["calib"]["cx"] == 15.0 - x0 and out["calib"]["cy"] == 10.0 - y0
    assert item["left"].shape == (3, 20, 30) and item["calib"]["cx"] == 15.0  # caller's dict untouched


@pytest.mark.parametrize("pad_mode", ["replicate", "zero"])
def test_crop_pads_when_smaller(pad_mode):
    item = _item(6, 9)
    out = RandomCrop((10, 12), pad_mode=pad_mode)(item, np.random.default_rng(1))
    assert out["left"].shape == (3, 10, 12) and out["valid"].shape == (1, 10, 12)
    assert torch.equal(out["left"][:, :6, :9], item["left"])
    assert torch.equal(out["disp"][:, :6, :9], item["disp"])
    assert not out["valid"][:, 6:].any() and not out["valid"][:, :, 9:].any()
    assert (out["disp"][:, 6:] == 0).all() and (out["disp"][:, :, 9:] == 0).all()
    if pad_mode == "replicate":
        assert torch.equal(out["left"][:, 9, :9], item["left"][:, 5, :9])
        assert torch.equal(out["right"][:, :6, 11], item["right"][:, :, 8])
    else:
        assert (out["left"][:, 6:] == 0).all()
    # only one dimension smaller: pad that one, crop the other
    out = RandomCrop((10, 4))(item, np.random.default_rng(2))
    assert out["left"].shape == (3, 10, 4)


def test_vertical_flip_flips_everything_and_never_horizontally():
    item = _item()
    out = RandomVerticalFlip(p=1.0)(item, np.random.default_rng(0))
    for k in ("left", "right", "disp", "valid", "disp_noc", "valid_noc"):
        assert torch.equal(out[k], item[k].flip(-2)), k
        assert not torch.equal(out[k], item[k].flip(-1))
    assert out["calib"]["cy"] == 19 - 10.0
    same = RandomVerticalFlip(p=0.0)(item, np.random.default_rng(0))
    assert torch.equal(same["left"], item["left"])


def test_full_pipeline_never_flips_horizontally():
    # rows must stay rows and columns keep their left-to-right order: tag each column by its index
    h, w = 16, 24
    cols = torch.arange(w, dtype=torch.float32).view(1, 1, w).expand(1, h, w)
    item = {"left": torch.rand(3, h, w), "right": torch.rand(3, h, w), "disp": cols.clone(),
            "valid": torch.ones(1, h, w, dtype=torch.bool), "name": "t"}
    t = Compose([RandomCrop((8, 10)), ColorJitter(), RandomVerticalFlip(0.5)])
    rng = np.random.default_rng(3)
    for _ in range(20):
        d = t(item, rng)["disp"][0]
        assert (d[:, 1:] - d[:, :-1] == 1).all()


def test_color_jitter_is_asymmetric_in_range_and_leaves_gt():
    item = _item()
    item["right"] = item["left"].clone()
    out = ColorJitter()(item, np.random.default_rng(5))
    assert not torch.allclose(out["left"], out["right"])  # separately sampled per view
    for k in ("left", "right"):
        assert out[k].min() >= 0 and out[k].max() <= 1 and out[k].shape == item[k].shape
    assert out["disp"] is item["disp"] and out["valid"] is item["valid"]
    sym = ColorJitter(asymmetric_prob=0.0)(item, np.random.default_rng(5))
    assert torch.allclose(sym["left"], sym["right"])


def test_color_jitter_apply_matches_per_pixel_reference():
    img = torch.rand(3, 4, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(6))
    b, c, s, g = 1.1, 0.8, 1.3, 0.9
    out = ColorJitter.apply(img, (b, c, s, g))
    x = img.numpy() * b
    m = x.mean()
    ref = np.empty_like(x)
    for i in range(4):
        for j in range(5):
            px = (x[:, i, j] - m) * c + m
            grey = 0.299 * px[0] + 0.587 * px[1] + 0.114 * px[2]
            ref[:, i, j] = np.clip((px - grey) * s + grey, 0, 1) ** g
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError):
        RandomCrop((0, 4))
    with pytest.raises(ValueError):
        RandomCrop((4, 4), pad_mode="reflect")
    with pytest.raises(ValueError):
        ColorJitter(gamma=(1.2, 0.8))
    with pytest.raises(ValueError):
        RandomVerticalFlip(p=2)
    with pytest.raises(ValueError, match="rng"):
        RandomCrop((4, 4))(_item(), 123)
