import math

import numpy as np
import pytest
import torch

from frsnet.eval.metrics import METRICS, MetricAccumulator, compute_metrics, error_counts, error_map


def _hand_made():
    """2x5 image; every error is picked to sit on one side of one threshold.

    gt / signed error / role:
      (0,0) 10   +0.5  below every threshold
      (0,1) 100  -4.0  > 3 px but NOT > 5 % of 100 (= 5 px): bad3 yes, D1 no
      (0,2) 0    +1000 no ground truth (gt = 0, default mask): ignored
      (0,3) 50   +1.5  bad1 only
      (0,4) 30   +10   gt present but masked out by `valid`: ignored
      (1,0) 2    +2.5  bad1, bad2, not bad3
      (1,1) 80   +4.5  > 3 px and > 4 px (5 % of 80): D1 yes
      (1,2) 20   -3.0  exactly 3 px: thresholds are strict, so not bad3 / not D1
      (1,3) 4    +3.5  > 3 px and > 0.2 px: D1 yes
      (1,4) 7    +0.0  exact
    """
    gt = np.array([[10, 100, 0, 50, 30], [2, 80, 20, 4, 7]], dtype=np.float32)
    err = np.array([[0.5, -4.0, 1000, 1.5, 10], [2.5, 4.5, -3.0, 3.5, 0.0]], dtype=np.float32)
    valid = gt > 0
    valid[0, 4] = False
    return gt + err, gt, valid


def test_hand_made_values():
    pred, gt, valid = _hand_made()
    m = compute_metrics(pred, gt, valid)
    n = 8  # valid pixels
    assert m["epe"] == pytest.approx((0.5 + 4 + 1.5 + 2.5 + 4.5 + 3 + 3.5 + 0) / n)
    assert m["bad1"] == pytest.approx(100 * 6 / n)  # 4, 1.5, 2.5, 4.5, 3, 3.5
    assert m["bad2"] == pytest.approx(100 * 5 / n)  # 4, 2.5, 4.5, 3, 3.5
    assert m["bad3"] == pytest.approx(100 * 3 / n)  # 4, 4.5, 3.5
    assert m["d1"] == pytest.approx(100 * 2 / n)  # 4.5 @ gt 80, 3.5 @ gt 4 (4 @ gt 100 is < 5 %)
    c = error_counts(pred, gt, valid)
    assert (c.n, c.bad1, c.bad2, c.bad3, c.d1) == (8, 6, 5, 3, 2)


def test_default_mask_and_torch_input():
    pred, gt, valid = _hand_made()
    # default mask = gt > 0: now (0,4) (err 10) counts too
    m = compute_metrics(torch.from_numpy(pred)[None], torch.from_numpy(gt)[None, None])
    assert m["epe"] == pytest.approx((19.5 + 10) / 9)
    assert m["d1"] == pytest.approx(100 * 3 / 9)  # 10 px @ gt 30 is > 1.5 px


def test_d1_needs_both_conditions():
    gt = np.array([[100.0, 10.0, 100.0]])
    # 4 px: > 3 but < 5 % of 100 | 0.8 px: > 5 % of 10 but < 3 | 6 px: both
    pred = gt + np.array([[4.0, 0.8, 6.0]])
    m = compute_metrics(pred, gt)
    assert m["d1"] == pytest.approx(100 / 3)
    assert m["bad3"] == pytest.approx(200 / 3)


def test_non_finite():
    gt = np.array([[1.0, np.inf, 5.0]])  # Middlebury marks "no GT" with inf
    pred = np.array([[1.0, 3.0, np.nan]])  # a NaN prediction is a wrong one, never skipped
    m = compute_metrics(pred, gt, np.ones((1, 3), bool))
    assert m["bad1"] == pytest.approx(50.0) and m["d1"] == pytest.approx(50.0)
    assert math.isinf(m["epe"])
    e = error_map(pred, gt, np.ones((1, 3), bool))
    assert e[0, 0] == 0 and np.isnan(e[0, 1])


def test_no_valid_pixel_is_nan():
    m = compute_metrics(np.ones((2, 2)), np.zeros((2, 2)))
    assert all(math.isnan(m[k]) for k in METRICS)


def test_shape_errors():
    with pytest.raises(ValueError, match="differs"):
        compute_metrics(np.zeros((2, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="valid mask"):
        compute_metrics(np.zeros((2, 3)), np.ones((2, 3)), np.ones((3, 3), bool))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        compute_metrics(np.zeros((2, 2, 3)), np.zeros((2, 2, 3)))


def _brute_force(pred, gt, valid):
    n = s = b1 = b2 = b3 = d1 = 0
    for y in range(gt.shape[0]):
        for x in range(gt.shape[1]):
            if not valid[y, x]:
                continue
            e = abs(float(pred[y, x]) - float(gt[y, x]))
            n += 1
            s += e
            b1 += e > 1
            b2 += e > 2
            b3 += e > 3
            d1 += e > 3 and e > 0.05 * abs(float(gt[y, x]))
    return {"epe": s / n, "bad1": 100 * b1 / n, "bad2": 100 * b2 / n, "bad3": 100 * b3 / n, "d1": 100 * d1 / n}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 120, (13, 17)).astype(np.float32)
    pred = (gt + rng.normal(0, 4, gt.shape)).astype(np.float32)
    valid = rng.random(gt.shape) > 0.3
    m, ref = compute_metrics(pred, gt, valid), _brute_force(pred, gt, valid)
    for k in METRICS:
        assert m[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-9), k


def test_pooled_vs_per_image():
    acc = MetricAccumulator()
    # image A: one valid pixel, 10 px off; image B: three valid pixels, exact
    gt_a, pred_a = np.array([[20.0, 0.0]]), np.array([[30.0, 5.0]])
    gt_b = np.array([[5.0, 6.0, 7.0]])
    acc.add("a", pred_a, gt_a)
    acc.add("b", gt_b.copy(), gt_b)
    pooled, mean = acc.pooled(), acc.per_image_mean()
    assert pooled["epe"] == pytest.approx(10 / 4)  # every pixel once
    assert mean["epe"] == pytest.approx((10 + 0) / 2)  # every image once
    assert pooled["bad3"] == pytest.approx(25.0) and mean["bad3"] == pytest.approx(50.0)
    assert pooled["d1"] == pytest.approx(25.0)
    # an image without valid GT: no metric, left out of the per-image mean, adds no pixels
    acc.add("empty", np.ones((1, 2)), np.zeros((1, 2)))
    assert acc.per_image_mean()["epe"] == pytest.approx(5.0)
    assert acc.pooled()["epe"] == pytest.approx(2.5)
    acc.add_failure("broken", "file x.png unreadable")
    s = acc.summary()
    assert s["n_pairs"] == 4 and s["n_ok"] == 3 and s["n_failed"] == 1
    assert s["failed"] == [{"name": "broken", "error": "file x.png unreadable"}]
    assert "pooled" in s["aggregation"] and "per_image_mean" in s["aggregation"]
    assert list(s["pooled"]) == ["all"]  # no noc split without a noc mask


def test_noc_split():
    acc = MetricAccumulator()
    gt = np.array([[10.0, 20.0, 30.0, 40.0]])
    pred = gt + np.array([[0.0, 0.0, 0.0, 8.0]])  # the only big error is in the occluded pixel
    noc = np.array([[True, True, True, False]])
    row = acc.add("x", pred, gt, gt > 0, valid_noc=noc)
    assert row["bad3_all"] == pytest.approx(25.0) and row["bad3_noc"] == pytest.approx(0.0)
    assert row["n_valid_all"] == 4 and row["n_valid_noc"] == 3
    assert acc.splits == ["all", "noc"]
    # a separate non-occluded GT map (KITTI disp_noc) is used for the noc split
    row = acc.add("y", pred, gt, gt > 0, gt_noc=pred, valid_noc=noc)
    assert row["epe_noc"] == 0.0 and row["epe_all"] == pytest.approx(2.0)
