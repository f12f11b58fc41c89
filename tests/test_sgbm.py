import numpy as np
import pytest
import torch

from frsnet.eval.metrics import compute_metrics
from frsnet.eval.sgbm import SGBMMatcher, fill_invalid_background


def _fill_reference(disp, invalid):
    out = disp.astype(np.float32).copy()
    h, w = disp.shape
    for y in range(h):
        for x in range(w):
            if not invalid[y, x]:
                continue
            cands = []
            for xl in range(x - 1, -1, -1):
                if not invalid[y, xl]:
                    cands.append(disp[y, xl])
                    break
            for xr in range(x + 1, w):
                if not invalid[y, xr]:
                    cands.append(disp[y, xr])
                    break
            out[y, x] = min(cands) if cands else 0.0
    return out


def test_fill_hand_made():
    d = np.array([[5, -1, -1, 2, -1], [-1, -1, -1, -1, -1], [-1, 7, 3, -1, -1]], np.float32)
    f = fill_invalid_background(d, d < 0)
    # row 0: holes between 5 and 2 take the background 2; the trailing hole only has 2 on its left
    # row 1: nothing valid -> 0; row 2: leading hole only has 7 on its right
    np.testing.assert_array_equal(f, [[5, 2, 2, 2, 2], [0, 0, 0, 0, 0], [7, 7, 3, 3, 3]])


@pytest.mark.parametrize("seed", [0, 1])
def test_fill_against_loop(seed):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0, 50, (9, 23)).astype(np.float32)
    invalid = rng.random(d.shape) < 0.5
    invalid[3] = True
    np.testing.assert_array_equal(fill_invalid_background(d, invalid), _fill_reference(d, invalid))


def test_params_follow_the_documented_formulae():
    m = SGBMMatcher(max_disparity=70, block_size=7)
    p = m.params
    assert p["numDisparities"] == 80  # rounded up to 16
    assert p["P1"] == 8 * 3 * 49 and p["P2"] == 32 * 3 * 49
    assert p["mode"] == "MODE_SGBM_3WAY"
    assert SGBMMatcher(max_disparity=64).params["numDisparities"] == 64
    with pytest.raises(ValueError, match="odd"):
        SGBMMatcher(block_size=4)
    with pytest.raises(ValueError, match="max_disparity"):
        SGBMMatcher(max_disparity=0)


def synthetic_pair(h=64, w=112, seed=0):
    """A textured fronto-parallel background at 6 px with a 14 px box in front.

    Returns ``left, right`` ``(H, W, 3)`` uint8 and the left view's disparity ``(H, W)`` px; the left
    image is built from the right one (``left[y, x] = right[y, x - d]``), so every left pixel has its
    exact match.
    """
    rng = np.random.default_rng(seed)
    right = rng.integers(0, 256, (h, w + 32, 3)).astype(np.float32)
    right = (right + np.roll(right, 1, 0) + np.roll(right, 1, 1) + np.roll(right, (1, 1), (0, 1))) / 4
    right = right.astype(np.uint8)
    disp = np.full((h, w), 6, np.int64)
    disp[20:44, 50:80] = 14
    xs = np.arange(w)[None, :] - disp + 16  # right image carries a 16 px margin on the left
    left = right[np.arange(h)[:, None], xs]
    return left, np.ascontiguousarray(right[:, 16:16 + w]), disp.astype(np.float32)


def test_sgbm_recovers_synthetic_disparity():
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    left, right, gt = synthetic_pair()
    m = SGBMMatcher(max_disparity=32, block_size=5)
    # the network calling convention: (B, 3, H, W) float in [0, 1] -> (B, 1, H, W) px
    lt = torch.from_numpy(left).permute(2, 0, 1)[None].float() / 255
    rt = torch.from_numpy(right).permute(2, 0, 1)[None].float() / 255
    out = m(lt, rt)
    assert out.shape == (1, 1, 64, 112) and out.dtype == torch.float32
    disp = out[0, 0].numpy()
    assert (disp >= 0).all()  # holes filled, nothing left negative
    # away from the left border (no match range there) SGBM is near-perfect on this texture
    valid = np.zeros_like(gt, bool)
    valid[:, 32:] = True
    m_ = compute_metrics(disp, gt, valid)
    assert m_["bad1"] < 5.0 and m_["epe"] < 0.5, m_
    # uint8 HWC input gives the same answer; without filling, rejected pixels are -1
    d2, invalid = m.compute(left, right)
    np.testing.assert_allclose(d2, disp)
    raw = SGBMMatcher(max_disparity=32, fill=False).compute(left, right)[0]
    assert (raw[invalid] == -1).all() and invalid[:, :16].all()


def test_too_narrow_image_is_a_value_error():
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    img = np.zeros((8, 34, 3), np.uint8)
    with pytest.raises(ValueError, match="too narrow"):
        SGBMMatcher(max_disparity=32, block_size=5).compute(img, img)
    SGBMMatcher(max_disparity=32, block_size=5).compute(np.zeros((8, 35, 3), np.uint8), np.zeros((8, 35, 3), np.uint8))
