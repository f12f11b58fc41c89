import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from cli_helpers import run_inprocess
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


# ---------------------------------------------------------------- `frsnet evaluate` end to end


def _subprocess_cli(*args):
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "frsnet.cli.main", "evaluate", *map(str, args), "--quiet"],
                          capture_output=True, text=True, env=env, timeout=300)


def _cli(*args):
    """``frsnet evaluate ARGS --quiet`` in this process (:mod:`cli_helpers`); ``_subprocess_cli`` for
    the real entry point."""
    return run_inprocess("evaluate", *args, "--quiet")


def _write_rgb(path, arr):
    from PIL import Image

    Image.fromarray(arr).save(path)


def _kitti_root(root, pairs):
    """Write a KITTI 2015 training layout: {stem: (left, right, disp_occ, disp_noc)}; 0 = no GT."""
    t = root / "training"
    for sub in ("image_2", "image_3", "disp_occ_0", "disp_noc_0"):
        (t / sub).mkdir(parents=True, exist_ok=True)
    for stem, (left, right, occ, noc) in pairs.items():
        _write_rgb(t / "image_2" / f"{stem}.png", left)
        _write_rgb(t / "image_3" / f"{stem}.png", right)
        write_disparity_png(t / "disp_occ_0" / f"{stem}.png", occ)
        write_disparity_png(t / "disp_noc_0" / f"{stem}.png", noc)
    return root


@pytest.fixture
def known_errors(tmp_path):
    """Two 8x12 KITTI pairs and predictions with known errors (one KITTI PNG, one PFM).

    A (000000_10): GT 20 px on rows 0-3 only (sparse, 48 px); error +0.5 on rows 0-1, +4 on rows 2-3;
       noc = rows 0-1.  -> EPE 2.25, D1 50 % (4 > 3 and > 1 = 5 % of 20); noc: EPE 0.5, D1 0.
    B (000001_10): GT 40 px dense (96 px); error +1.5, and +10 on columns 0-2 (a quarter);
       noc = all.  -> EPE 3.625, D1 25 % (1.5 is not > 3).
    """
    rng = np.random.default_rng(0)
    img = lambda: rng.integers(0, 256, (8, 12, 3), dtype=np.uint8)  # noqa: E731
    gt_a = np.zeros((8, 12), np.float32)
    gt_a[:4] = 20.0
    noc_a = np.zeros_like(gt_a)
    noc_a[:2] = 20.0
    gt_b = np.full((8, 12), 40.0, np.float32)
    root = _kitti_root(tmp_path / "kitti", {"000000_10": (img(), img(), gt_a, noc_a),
                                            "000001_10": (img(), img(), gt_b, gt_b)})
    preds = tmp_path / "preds"
    preds.mkdir()
    pa = np.full((8, 12), 20.5, np.float32)
    pa[2:] = 24.0
    write_disparity_png(preds / "000000_10.png", pa)
    pb = gt_b + 1.5
    pb[:, :3] = 50.0
    write_pfm(preds / "000001_10_disp.pfm", pb)
    return root, preds


def test_cli_predictions_known_errors(known_errors, tmp_path):
    root, preds = known_errors
    out = tmp_path / "out"
    r = _subprocess_cli("--dataset", "kitti2015", "--data-root", root, "--predictions", preds, "-o", out,
             "--save-errors", "1")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["n_ok"] == 2 and s["n_failed"] == 0
    pooled, mean = s["pooled"]["all"], s["per_image_mean"]["all"]
    assert pooled["epe"] == pytest.approx((48 * 2.25 + 96 * 3.625) / 144, abs=1e-5)
    assert pooled["d1"] == pytest.approx(100 * (24 + 24) / 144, abs=1e-5)
    assert mean["epe"] == pytest.approx((2.25 + 3.625) / 2, abs=1e-5)
    assert mean["d1"] == pytest.approx((50 + 25) / 2, abs=1e-5)
    assert s["pooled"]["noc"]["epe"] == pytest.approx((24 * 0.5 + 96 * 3.625) / 120, abs=1e-5)
    assert s["pooled"]["noc"]["d1"] == pytest.approx(100 * 24 / 120, abs=1e-5)
    assert "pooled over pixels (benchmark)" in r.stdout and "mean over images" in r.stdout
    rows = (out / "per_image.csv").read_text().splitlines()
    assert len(rows) == 3 and "epe_noc" in rows[0]
    # the worst pair by D1 (KITTI default) is A
    maps = [p.name for p in (out / "errors").iterdir()]
    assert len(maps) == 1 and maps[0].startswith("001_") and maps[0].endswith("000000_10_error.png")


def test_cli_bad_inputs(known_errors, tmp_path):
    root, preds = known_errors
    # a dataset root without pairs
    empty = tmp_path / "empty"
    (empty / "training" / "image_2").mkdir(parents=True)
    r = _cli("--dataset", "kitti2015", "--data-root", empty, "--predictions", preds, "-o", tmp_path / "o1")
    assert r.returncode == 2 and "frsnet: error:" in r.stderr and str(empty) in r.stderr, r.stderr
    # a prediction missing for a GT pair; then --keep-going reports it as failed
    (preds / "000001_10_disp.pfm").unlink()
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--predictions", preds, "-o", tmp_path / "o2")
    assert r.returncode == 2 and "000001_10" in r.stderr and "--keep-going" in r.stderr, r.stderr
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--predictions", preds, "-o", tmp_path / "o3",
             "--keep-going")
    assert r.returncode == 1, r.stderr
    s = json.loads((tmp_path / "o3" / "summary.json").read_text())
    assert s["n_ok"] == 1 and s["n_failed"] == 1 and s["failed"][0]["name"].endswith("000001_10")
    assert s["pooled"]["all"]["epe"] == pytest.approx(2.25, abs=1e-5)
    assert "FAILED" in r.stdout and "1 of 2 pairs scored" in r.stdout
    # a prediction of another size, and an unreadable one: the message names the file
    write_pfm(preds / "000001_10_disp.pfm", np.ones((4, 6), np.float32))
    (preds / "000000_10.png").write_bytes(b"not a png")
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--predictions", preds, "-o", tmp_path / "o4",
             "--keep-going")
    s = json.loads((tmp_path / "o4" / "summary.json").read_text())
    errors = " ".join(f["error"] for f in s["failed"])
    assert r.returncode == 1 and s["n_failed"] == 2
    assert "000000_10.png" in errors and "000001_10_disp.pfm" in errors and "6x4" in errors
    # unreadable ground truth (the predictions are fine again)
    write_pfm(preds / "000000_10.pfm", np.full((8, 12), 20.0, np.float32))
    write_pfm(preds / "000001_10_disp.pfm", np.full((8, 12), 40.0, np.float32))
    (preds / "000000_10.png").unlink()
    gt_file = root / "training" / "disp_occ_0" / "000001_10.png"
    gt_file.write_bytes(b"broken")
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--predictions", preds, "-o", tmp_path / "o5")
    assert r.returncode == 2 and str(gt_file) in r.stderr, r.stderr
    # SGBM on images narrower than its range: a clear per-pair error, not a crash
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--method", "sgbm", "-o", tmp_path / "o6")
    assert r.returncode == 2 and "too narrow" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_cli_sgbm_synthetic(tmp_path):
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for --method sgbm")
    from test_sgbm import synthetic_pair

    left, right, gt = synthetic_pair()
    root = _kitti_root(tmp_path / "kitti", {"000000_10": (left, right, gt, gt)})
    out = tmp_path / "out"
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--method", "sgbm", "--max-disp", "32",
             "-o", out, "--save-predictions")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["method"] == "sgbm" and s["settings"]["sgbm"]["numDisparities"] == [32]
    assert s["settings"]["sgbm"]["P1"] == 8 * 3 * 25
    # the left 32 columns cannot be searched and are background-filled; the rest is near exact
    assert s["pooled"]["all"]["bad1"] < 10.0 and s["pooled"]["all"]["epe"] < 1.0, s["pooled"]
    assert s["machine"]["torch"] == torch.__version__ and "opencv" in s["machine"]
    # the saved predictions score the same when read back
    r2 = _cli("--dataset", "kitti2015", "--data-root", root, "--predictions", out / "predictions",
              "-o", tmp_path / "again")
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert s2["pooled"]["all"]["epe"] == pytest.approx(s["pooled"]["all"]["epe"], abs=1e-4)


def test_cli_network_needs_weights(tmp_path):
    # a registered model that ships no bundled weights: --weights default (the default) must say so
    r = _cli("--dataset", "motorcycle", "-o", tmp_path / "o", "--model", "aanet")
    assert r.returncode == 2 and "--weights none" in r.stderr, r.stderr


def test_cli_network_tiny_random(known_errors, tmp_path):
    root, _ = known_errors
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
             "-o", tmp_path / "o", "--limit", "1", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["n_pairs"] == 1 and s["method"] == "frsnet_aa_tiny" and s["weights"].startswith("none")
    assert s["pooled"]["all"]["epe"] is not None and s["timing"]["mean_s"] > 0


def test_cli_folder_dataset_pfm_gt_png_predictions(tmp_path):
    """Folder layout (left/, right/, disp/*.pfm GT); predictions as KITTI PNGs named after the stem."""
    root, preds = tmp_path / "mine", tmp_path / "preds"
    for sub in ("left", "right", "disp"):
        (root / sub).mkdir(parents=True)
    preds.mkdir()
    rng = np.random.default_rng(1)
    gt = np.full((6, 10), 8.0, np.float32)
    gt[0, 0] = np.inf  # PFM "no ground truth"
    for stem, err in (("a", 0.25), ("b", 2.0)):
        for side in ("left", "right"):
            _write_rgb(root / side / f"{stem}.png", rng.integers(0, 256, (6, 10, 3), dtype=np.uint8))
        write_pfm(root / "disp" / f"{stem}.pfm", gt)
        write_disparity_png(preds / f"{stem}_disp.png", np.full((6, 10), 8.0 + err, np.float32))
    r = _cli("--dataset", "folder", "--data-root", root, "--disp-pattern", "disp/*.pfm",
             "--predictions", preds, "-o", tmp_path / "o")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["n_valid_pixels"]["all"] == 2 * 59
    assert s["pooled"]["all"]["epe"] == pytest.approx((0.25 + 2.0) / 2, abs=1e-6)
    assert s["pooled"]["all"]["bad1"] == pytest.approx(50.0) and s["pooled"]["all"]["d1"] == 0.0


def test_reports_are_published_together_or_not_at_all(tmp_path):
    """A report that cannot be placed (a folder sits at summary.md) leaves no report behind."""
    import numpy as np
    import pytest as _pytest

    from frsnet.eval.evaluate import write_reports
    from frsnet.eval.metrics import MetricAccumulator

    acc = MetricAccumulator()
    gt = np.full((4, 5), 3.0, np.float32)
    acc.add("a", gt + 1, gt)
    out = tmp_path / "rep"
    (out / "summary.md").mkdir(parents=True)
    with _pytest.raises(OSError):
        write_reports(out, acc, {"method": "x", "dataset": "y"})
    assert sorted(p.name for p in out.iterdir()) == ["summary.md"]  # only the folder that was in the way
    (out / "summary.md").rmdir()
    summary = write_reports(out, acc, {"method": "x", "dataset": "y"})
    assert sorted(p.name for p in out.iterdir()) == ["per_image.csv", "summary.json", "summary.md"]
    assert "markdown" in summary


def test_cli_confidence_sparsification(tmp_path):
    """--confidence: per-pair AUC columns and the summary's per-set figures; SGBM's validity mask is
    its confidence (density < 1 where it rejects the unsearchable left band)."""
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for --method sgbm")
    from test_sgbm import synthetic_pair

    left, right, gt = synthetic_pair()
    root = _kitti_root(tmp_path / "kitti", {"000000_10": (left, right, gt, gt)})
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--method", "sgbm", "--max-disp", "32",
             "--confidence", "-o", tmp_path / "s")
    assert r.returncode == 0, r.stderr
    assert "Confidence: sparsification of bad-3" in r.stdout
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    c = s["confidence_sparsification"]["all"]
    assert c["pairs"] == 1 and 0 < c["conf_density"] < 1
    assert c["conf_auc_oracle"] <= c["conf_auc"] + 1e-9 and c["conf_auc_random"] == pytest.approx(
        s["pooled"]["all"]["bad3"], abs=1e-3)
    assert len(c["conf_curve"]) == len(c["densities"]) == 20
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
             "--confidence", "--lr-check", "-o", tmp_path / "n", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "n" / "summary.json").read_text())
    assert s["confidence"] == "cues + left-right check" and s["confidence_sparsification"]["all"]["pairs"] == 1
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--method", "sgbm", "--lr-check", "-o", tmp_path / "x")
    assert r.returncode == 2 and "--lr-check checks a network's map" in r.stderr
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
             "--confidence", "--sgbm-check", "-o", tmp_path / "g", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "g" / "summary.json").read_text())
    assert s["confidence"] == "cues, ranked first by SGBM's verdict"
    r = _cli("--dataset", "kitti2015", "--data-root", root, "--method", "sgbm", "--confidence", "--sgbm-check",
             "-o", tmp_path / "y")
    assert r.returncode == 2 and "--sgbm-check ranks a network's confidence" in r.stderr


def test_cli_gated_hybrid(tmp_path):
    """--hybrid gated scores (with and without --lr-check) and says what it ran; no confidence with it."""
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for the hybrid")
    from test_sgbm import synthetic_pair

    left, right, gt = synthetic_pair()
    root = _kitti_root(tmp_path / "kitti", {"000000_10": (left, right, gt, gt)})
    common = ("--dataset", "kitti2015", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
              "--device", "cpu", "--hybrid", "gated")
    for extra in ((), ("--lr-check",)):
        r = _cli(*common, *extra, "-o", tmp_path / f"g{len(extra)}")
        assert r.returncode == 0, r.stderr
        s = json.loads((tmp_path / f"g{len(extra)}" / "summary.json").read_text())
        assert s["hybrid"].startswith("gated") and s["lr_check"] == bool(extra)
    r = _cli(*common, "--confidence", "-o", tmp_path / "x")
    assert r.returncode == 2 and "--hybrid gated has no confidence yet" in r.stderr
