import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from frsnet.eval.errormap import LOG_COLORS, error_image, normalised_error
from frsnet.eval.evaluate import FilePredictor, PairError, evaluate, resize_disparity, write_reports
from frsnet.io.pfm import write_pfm
from frsnet.io.png16 import write_disparity_png

SRC = str(Path(__file__).resolve().parents[1] / "src")


# ---------------------------------------------------------------- error maps


def _colour_reference(pred, gt, valid, noc):
    h, w = gt.shape
    out = np.zeros((h, w, 3), np.uint8)
    for y in range(h):
        for x in range(w):
            if not valid[y, x]:
                continue
            e = abs(pred[y, x] - gt[y, x])
            n = min(e / 3.0, e / abs(gt[y, x]) / 0.05)
            for lo, hi, r, g, b in LOG_COLORS:
                if lo <= n < hi:
                    c = np.array([r, g, b], float)
                    if noc is not None and not noc[y, x]:
                        c *= 0.5
                    out[y, x] = c.astype(np.uint8)
    return out


def test_error_image_bins_against_loop():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 100, (11, 13))
    pred = gt + rng.normal(0, 3, gt.shape) * rng.choice([0.01, 1, 10], gt.shape)
    valid = rng.random(gt.shape) > 0.2
    noc = rng.random(gt.shape) > 0.3
    got = error_image(pred, gt, valid, noc, dilate=False)
    np.testing.assert_array_equal(got, _colour_reference(pred, gt, valid, noc))


def test_error_image_known_colours_and_dilation():
    gt = np.full((5, 5), 50.0)
    pred = gt.copy()
    pred[2, 2] = 60.0  # 10 px off: n = min(10/3, 10/50/0.05 = 4) = 3.33 -> bin [2, 4)
    valid = np.zeros((5, 5), bool)
    valid[2, 2] = valid[0, 0] = True  # (0, 0) exact -> the first (dark blue) bin
    img = error_image(pred, gt, valid, dilate=False)
    assert tuple(img[2, 2]) == (253, 174, 97)
    assert tuple(img[0, 0]) == (49, 54, 149)
    assert tuple(img[4, 4]) == (0, 0, 0)  # no ground truth: black
    img = error_image(pred, gt, valid)  # devkit: each valid pixel painted over its 3x3 neighbourhood
    assert tuple(img[1, 1]) in ((253, 174, 97), (49, 54, 149))
    assert tuple(img[3, 3]) == (253, 174, 97) and tuple(img[2, 2]) == (253, 174, 97)
    assert tuple(img[4, 4]) == (0, 0, 0)
    # n >= 1 exactly at D1 outliers
    n = normalised_error(np.array([[104.0, 106.0, 3.5]]), np.array([[100.0, 100.0, 4.0]]))
    assert n[0, 0] < 1 and n[0, 1] > 1 and n[0, 2] < 1


# ---------------------------------------------------------------- library loop


def _item(name, gt, valid=None, h=None, w=None):
    h, w = gt.shape
    return {
        "name": name,
        "left": torch.zeros(3, h, w),
        "right": torch.zeros(3, h, w),
        "disp": torch.from_numpy(np.where(valid if valid is not None else gt > 0, gt, 0))[None].float(),
        "valid": torch.from_numpy(valid if valid is not None else gt > 0)[None],
    }


def test_file_predictor_keeps_going_and_ranks(tmp_path):
    gt = np.full((4, 6), 20.0, np.float32)
    ds = [_item("a", gt), _item("b", gt), _item("c", gt), _item("d", gt)]
    write_pfm(tmp_path / "a_disp.pfm", gt + 1.5)
    write_disparity_png(tmp_path / "b.png", gt + 5.0)
    write_pfm(tmp_path / "c.pfm", np.zeros((3, 3), np.float32))  # wrong size
    # d: missing
    with pytest.raises(PairError, match=r"c\.pfm.*3x3.*'c' is 6x4"):
        evaluate(ds, FilePredictor(tmp_path), progress=False)
    acc, worst = evaluate(ds, FilePredictor(tmp_path), keep_going=True, keep_worst=1, progress=False)
    s = acc.summary()
    assert s["n_ok"] == 2 and s["n_failed"] == 2
    failed = {f["name"]: f["error"] for f in s["failed"]}
    assert "no prediction for pair 'd'" in failed["d"] and "c.pfm" in failed["c"]
    assert s["pooled"]["all"]["epe"] == pytest.approx((1.5 + 5.0) / 2)
    assert s["pooled"]["all"]["d1"] == pytest.approx(50.0)  # 5 px > 3 and > 1 px (5 % of 20)
    assert [w["name"] for w in worst] == ["b"]
    out = write_reports(tmp_path / "out", acc, {"method": "test", "dataset": "mem"})
    assert "2 of 4 pairs scored; 2 failed." in out["markdown"]
    data = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert data["n_failed"] == 2 and set(data["timing"]["per_pair_s"]) == {"a", "b"}
    rows = (tmp_path / "out" / "per_image.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("name,status,epe_all")


def test_prediction_holes_are_filled_with_background(tmp_path):
    gt = np.full((2, 5), 10.0, np.float32)
    pred = np.array([[30, 0, 0, 10, 10], [10, 10, 10, 10, 0]], np.float32)  # 0 = no value in KITTI PNGs
    write_disparity_png(tmp_path / "x_disp.png", pred)
    fp = FilePredictor(tmp_path)
    d = fp(_item("x", gt))
    np.testing.assert_allclose(d, [[30, 10, 10, 10, 10], [10, 10, 10, 10, 10]])
    assert fp.last_holes == pytest.approx(0.3)


def test_resize_disparity_scales_values():
    d = torch.full((1, 1, 4, 6), 3.0)
    up = resize_disparity(d, (8, 12))
    assert up.shape == (1, 1, 8, 12) and torch.allclose(up, torch.full_like(up, 6.0))
