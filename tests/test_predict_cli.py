"""``frsnet predict``: outputs, depth, batches, hybrids, confidence, the memory budget and every bad input
(exit 2, one line, nothing written). Passes and seeds: ``test_predict_passes.py``; sharded batches:
``test_predict_sharding.py``."""
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import frsnet.api
from frsnet.io.pfm import read_pfm
from frsnet.io.png16 import read_depth_png, read_disparity_png
from predict_helpers import SRC, fake_model, make_pair, nothing_written, run_cli  # noqa: F401  (fake_model: a fixture)


def truncate(path: Path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def huge_png(path: Path, w=100_000, h=100_000):
    """A PNG whose header claims w x h pixels (only the header is valid: nothing may decode it)."""
    def chunk(kind, payload):
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)))


# ------------------------------------------------------------------------------------ outputs
def test_one_pair_all_outputs(tmp_path, fake_model, capsys):
    lp, rp = make_pair(tmp_path / "in", "scene")
    out = tmp_path / "out"
    rc, so, se = run_cli([lp, rp, "-o", out, "--focal", 100, "--baseline", 0.1, "--ply", "--npy"], capsys)
    assert rc == 0, se
    assert se == ""
    names = sorted(p.name for p in out.iterdir())
    stem = "scene_l"
    assert names == sorted(f"{stem}{s}" for s in ("_disp.png", "_disp.pfm", "_disp_color.png", "_disp.npy",
                                                  "_depth.pfm", "_depth.png", "_cloud.ply"))
    disp, valid = read_disparity_png(out / f"{stem}_disp.png")
    assert valid.all() and np.allclose(disp, 4.0)
    np.testing.assert_allclose(read_pfm(out / f"{stem}_disp.pfm"), 4.0)
    np.testing.assert_allclose(np.load(out / f"{stem}_disp.npy"), 4.0)
    np.testing.assert_allclose(read_pfm(out / f"{stem}_depth.pfm"), 100 * 0.1 / 4.0, rtol=1e-6)  # 2.5 m
    np.testing.assert_allclose(read_depth_png(out / f"{stem}_depth.png"), 2.5)
    ply = (out / f"{stem}_cloud.ply").read_bytes()
    assert b"element vertex 2400\n" in ply and len(ply.split(b"end_header\n", 1)[1]) == 2400 * 15
    with Image.open(out / f"{stem}_disp_color.png") as img:
        assert img.size == (60, 40) and img.mode == "RGB"
        assert img.text["frsnet.range_px"] == "0 4"
    assert "colour range 0-4.0 px" in so and "1/1 pairs" in so
    assert fake_model.seen == [(40, 60)]


def test_calib_file_and_max_side(tmp_path, fake_model, capsys):
    lp, rp = make_pair(tmp_path / "in", "m")
    calib = tmp_path / "calib.txt"
    calib.write_text("cam0=[200 0 10; 0 200 5; 0 0 1]\ncam1=[200 0 12; 0 200 5; 0 0 1]\ndoffs=2\nbaseline=150\n")
    out = tmp_path / "out"
    rc, so, se = run_cli([lp, rp, "-o", out, "--calib", calib, "--max-side", 30, "--vmax", 10], capsys)
    assert rc == 0, se
    assert fake_model.seen == [(20, 30)]
    disp = read_pfm(out / "m_l_disp.pfm")
    np.testing.assert_allclose(disp, 4.0 * 60 / 30, rtol=1e-6)  # scaled back to full-resolution px
    np.testing.assert_allclose(read_pfm(out / "m_l_depth.pfm"), 200 * 0.15 / (8.0 + 2.0), rtol=1e-6)
    assert "colour range 0-10 px" in so


def test_directory_batch_and_pair_list(tmp_path, fake_model, capsys):
    for i in range(3):
        lp, rp = make_pair(tmp_path / "tmp", f"p{i}")
        (tmp_path / "L").mkdir(exist_ok=True), (tmp_path / "R").mkdir(exist_ok=True)
        lp.rename(tmp_path / "L" / f"{i:03d}.png"), rp.rename(tmp_path / "R" / f"{i:03d}.png")
    rc, so, se = run_cli([tmp_path / "L", tmp_path / "R", "-o", tmp_path / "out"], capsys)
    assert rc == 0, se
    assert sorted(p.name for p in (tmp_path / "out").glob("*_disp.pfm")) == [f"{i:03d}_disp.pfm" for i in range(3)]
    assert "3/3 pairs" in so

    # pair list: relative to the list file, comments, the same left name in two folders
    a = make_pair(tmp_path / "lists" / "A", "im")
    b = make_pair(tmp_path / "lists" / "B", "im")
    lst = tmp_path / "lists" / "pairs.txt"
    lst.write_text(f"# left right\nA/im_l.png A/im_r.png\n\n'{b[0]}' {b[1]}  # absolute, quoted\n")
    rc, so, se = run_cli([lst, "-o", tmp_path / "out2"], capsys)
    assert rc == 0, se
    assert sorted(p.name for p in (tmp_path / "out2").glob("*_disp.pfm")) == ["A_im_l_disp.pfm", "B_im_l_disp.pfm"]


def test_keep_going_batch_with_a_corrupt_pair(tmp_path, fake_model, capsys):
    L, R = tmp_path / "L", tmp_path / "R"
    for i in range(3):
        lp, rp = make_pair(tmp_path / "tmp", f"p{i}")
        L.mkdir(exist_ok=True), R.mkdir(exist_ok=True)
        lp.rename(L / f"{i}.png"), rp.rename(R / f"{i}.png")
    truncate(L / "1.png")  # header fine, data cut: only found while decoding
    (R / "2.png").write_bytes(b"garbage")  # found by the header pre-check

    out = tmp_path / "stop"
    rc, so, se = run_cli([L, R, "-o", out], capsys)
    assert rc == 2
    assert se.count("\n") == 1 and "2.png" in se and "frsnet: error:" in se
    assert not out.exists()  # the pre-check stops before anything is created

    (R / "2.png").unlink()
    make_pair(tmp_path / "tmp2", "x")[1].rename(R / "2.png")
    rc, so, se = run_cli([L, R, "-o", out], capsys)
    assert rc == 2 and "1.png" in se and "truncated" in se and "pair 2 of 3" in se
    assert sorted(p.name for p in out.iterdir()) == ["0_disp.pfm", "0_disp.png", "0_disp_color.png"]

    (R / "2.png").write_bytes(b"garbage")
    out = tmp_path / "kg"
    rc, so, se = run_cli([L, R, "-o", out, "--keep-going"], capsys)
    assert rc == 1
    assert sorted(p.name for p in out.iterdir()) == ["0_disp.pfm", "0_disp.png", "0_disp_color.png"]
    assert "1/3 pairs" in so and "2 failed" in so and "1.png" in so and "2.png" in so
    assert "skipping" in se


# ------------------------------------------------------------------------------------ bad input
def _bad_cases(tmp_path):
    """(name, argv-without-output, text the one-line error must contain)."""
    lp, rp = make_pair(tmp_path / "in", "a")
    small = make_pair(tmp_path / "in", "small", h=20, w=30)
    junk = tmp_path / "in" / "junk.png"
    junk.write_bytes(b"\x89PNG not really")
    cut = tmp_path / "in" / "cut.png"
    cut.write_bytes(lp.read_bytes())
    truncate(cut)
    big_l, big_r = tmp_path / "in" / "big_l.png", tmp_path / "in" / "big_r.png"
    huge_png(big_l), huge_png(big_r)
    (tmp_path / "L").mkdir(), (tmp_path / "R").mkdir()
    for i in range(2):
        Image.open(lp).save(tmp_path / "L" / f"{i}.png")
    Image.open(rp).save(tmp_path / "R" / "0.png")
    lst = tmp_path / "pairs.txt"
    lst.write_text(f"{lp} {rp} extra\n")
    calib = tmp_path / "calib.txt"
    calib.write_text("nothing useful\n")
    return {
        "missing": ([tmp_path / "nope.png", rp], "nope.png: no such file"),
        "corrupt": ([junk, rp], "junk.png"),
        "truncated": ([lp, cut], "cut.png: corrupt or truncated"),
        "size": ([lp, small[1]], "small_r.png: size 30x20 differs"),
        "count": ([tmp_path / "L", tmp_path / "R"], "has 2 images but"),
        "too_large": ([big_l, big_r], "big_l.png: even decoding a 100000x100000 image"),
        "pair_list": ([lst], "pairs.txt:1: expected 'left right'"),
        "calib": ([lp, rp, "--calib", calib], "calib.txt: unknown calibration format"),
        "focal_only": ([lp, rp, "--focal", 100], "both --focal and --baseline"),
        "ply_no_depth": ([lp, rp, "--ply"], "--ply needs depth"),
        "dir_and_file": ([tmp_path / "L", rp], "is a directory but"),
        "pass_factor": ([lp, rp, "--passes", 2, "--pass-factor", 1], "--pass-factor must be a number > 1"),
        "pass_factor_nan": ([lp, rp, "--passes", 2, "--pass-factor", "nan"], "--pass-factor must be"),
        "init_scale_one_pass": ([lp, rp, "--passes", 1, "--init-scale", 12], "--init-scale needs --passes 2"),
        "seed_and_passes": ([lp, rp, "--seed", "sgbm", "--passes", 2], "exclude each other"),
        "seed_and_auto": ([lp, rp, "--seed", "sgbm", "--passes", "auto"], "exclude each other"),
        "seed_and_three": ([lp, rp, "--seed", "sgbm", "--passes", 3], "exclude each other"),
        "three_pass_factor": ([lp, rp, "--passes", 3, "--pass-factor", 3], "--passes 3 halves the pair twice"),
        "three_onnx": ([lp, rp, "--passes", 3, "--backend", "onnxruntime"], "--passes 3 needs --backend torch"),
        "auto_onnx": ([lp, rp, "--passes", "auto", "--backend", "onnxruntime"], "--passes auto decides per pair"),
        "seed_range_nan": ([lp, rp, "--seed", "sgbm", "--seed-max-disp", "nan"], "--seed-max-disp must be"),
        "min_conf_high": ([lp, rp, "--min-confidence", 1.5], "--min-confidence must be a finite number >= 0"),
        "min_conf_neg": ([lp, rp, "--min-confidence", -0.1], "--min-confidence must be"),
        "min_conf_nan": ([lp, rp, "--min-confidence", "nan"], "--min-confidence must be"),
        "lr_check_hybrid": ([lp, rp, "--lr-check", "--hybrid", "sgbm"], "--hybrid sgbm runs with"),
        "hybrid_and_seed": ([lp, rp, "--hybrid", "sgbm", "--seed", "sgbm"], "exclude each other"),
        "hybrid_confidence": ([lp, rp, "--hybrid", "sgbm", "--confidence"], "--hybrid sgbm runs with"),
        "sgbm_check_alone": ([lp, rp, "--sgbm-check"], "--sgbm-check ranks the confidence: add --confidence"),
        "gated_confidence": ([lp, rp, "--hybrid", "gated", "--confidence"], "--hybrid gated runs with --backend torch, without --sequence and"),
        "one_image": ([lp], "a_l.png: one image is not a pair; give LEFT RIGHT images"),
    }


CASES = ["missing", "corrupt", "truncated", "size", "count", "too_large", "pair_list", "calib",
         "focal_only", "ply_no_depth", "dir_and_file", "pass_factor", "pass_factor_nan", "init_scale_one_pass", "seed_and_passes", "seed_range_nan",
         "seed_and_auto", "auto_onnx", "min_conf_high", "min_conf_neg", "min_conf_nan", "lr_check_hybrid", "hybrid_and_seed", "hybrid_confidence",
         "sgbm_check_alone", "gated_confidence", "one_image"]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, fake_model, capsys, case):
    argv, expect = _bad_cases(tmp_path)[case]
    out = tmp_path / "out"
    rc, so, se = run_cli([*argv, "-o", out], capsys)
    assert rc == 2
    assert se.startswith("frsnet: error: ") and se.count("\n") == 1, se
    assert expect in se
    assert nothing_written(out)


def test_output_not_writable(tmp_path, fake_model, capsys):
    lp, rp = make_pair(tmp_path / "in", "a")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for out, expect in [(blocker, "exists and is not a directory"), (blocker / "sub", "not writable")]:
        rc, so, se = run_cli([lp, rp, "-o", out], capsys)
        assert rc == 2 and se.count("\n") == 1 and expect in se and str(blocker) in se
    assert blocker.read_text() == "x"
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            rc, so, se = run_cli([lp, rp, "-o", ro], capsys)
            assert rc == 2 and "not writable" in se and list(ro.iterdir()) == []
        finally:
            ro.chmod(0o700)


def test_missing_default_weights_is_a_clear_error(tmp_path, capsys, monkeypatch):
    lp, rp = make_pair(tmp_path / "in", "a")

    def no_weights(model, weights, device):
        raise FileNotFoundError("no bundled default weights")

    monkeypatch.setattr(frsnet.api, "load_model", no_weights)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out"], capsys)
    assert rc == 2 and "--weights none" in se and se.count("\n") == 1
    assert nothing_written(tmp_path / "out")
    # a name that is not registered says so, not that its weights are missing
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--model", "nope"], capsys)
    assert rc == 2 and "unknown model 'nope'" in se and "frsnet models" in se and se.count("\n") == 1
    assert nothing_written(tmp_path / "out")


# ------------------------------------------------------------------------------------ end to end
def _subprocess(args, cwd):
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run([sys.executable, "-m", "frsnet.cli.main", "predict", *map(str, args),
                           "--model", "frsnet_aa_tiny", "--weights", "none", "--device", "cpu"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_end_to_end_one_pair_subprocess(tmp_path):
    lp, rp = make_pair(tmp_path, "tiny", h=40, w=60)
    r = _subprocess([lp, rp, "-o", "out", "--focal", 50, "--baseline", 0.2, "--ply", "--npy"], tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    disp = read_pfm(out / "tiny_l_disp.pfm")
    assert disp.shape == (40, 60) and np.isfinite(disp).all() and (disp >= 0).all()
    np.testing.assert_array_equal(np.load(out / "tiny_l_disp.npy"), disp)
    png, valid = read_disparity_png(out / "tiny_l_disp.png")
    np.testing.assert_array_equal(valid, disp > 0)
    # within 1/256 px (values below 1/256 px are stored as 1/256 so that they stay valid)
    assert np.abs(png - disp)[valid].max(initial=0) <= 1 / 256 + 1e-6
    assert (png[~valid] == 0).all()
    assert (out / "tiny_l_cloud.ply").read_bytes().startswith(b"ply\n")
    assert "random weights" in r.stderr and "1/1 pairs" in r.stdout


def test_end_to_end_directory_batch_subprocess(tmp_path):
    for i in range(2):
        lp, rp = make_pair(tmp_path / "tmp", f"p{i}", h=40, w=60)
        (tmp_path / "L").mkdir(exist_ok=True), (tmp_path / "R").mkdir(exist_ok=True)
        lp.rename(tmp_path / "L" / f"{i}.png"), rp.rename(tmp_path / "R" / f"{i}.png")
    r = _subprocess(["L", "R", "-o", "out"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        f"{i}{s}" for i in range(2) for s in ("_disp.png", "_disp.pfm", "_disp_color.png"))
    assert "2/2 pairs" in r.stdout


def test_hybrid_keeps_sgbm_where_it_is_sure_and_the_network_elsewhere(tmp_path, fake_model, capsys):
    pytest.importorskip("cv2")
    from frsnet.eval.sgbm import SGBMMatcher
    from frsnet.io.images import read_image

    lp, rp = make_pair(tmp_path / "in", "h", h=48, w=96)  # the right view is the left shifted by 3 px
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out", "--hybrid", "sgbm", "--seed-max-disp", 16], capsys)
    assert rc == 0, se
    got = read_pfm(tmp_path / "out" / "h_l_disp.pfm")
    sgbm, invalid = SGBMMatcher(max_disparity=16, fill=False).compute(read_image(lp), read_image(rp))
    assert invalid.any() and (~invalid).any()
    for y in range(got.shape[0]):  # explicit reference: per pixel, SGBM if kept, else the stand-in's 4 px
        for x in range(got.shape[1]):
            assert got[y, x] == pytest.approx(4.0 if invalid[y, x] else sgbm[y, x]), (y, x)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "narrow", "--hybrid", "sgbm", "--seed-max-disp", 128], capsys)
    assert rc == 2 and "too narrow for SGBM" in se and se.count("\n") == 1


def test_gated_hybrid_lets_sgbm_overrule_a_wrong_unsure_map(tmp_path, fake_model, capsys):
    """--hybrid gated: a stand-in 9 px off (12 against the pair's 3) on random texture is unsure
    everywhere, so SGBM's value replaces it wherever SGBM accepted the pixel; the rest stays 12.
    With --lr-check the mirrored pair runs too (its confidence uses the check)."""
    pytest.importorskip("cv2")
    from frsnet.eval.sgbm import SGBMMatcher, range_for
    from frsnet.io.images import read_image

    fake_model.value = 12.0
    lp, rp = make_pair(tmp_path / "in", "g", h=48, w=96)
    sgbm, invalid = SGBMMatcher(max_disparity=range_for(12.0, 96), fill=False).compute(read_image(lp), read_image(rp))
    for extra, runs in (([], 1), (["--lr-check"], 2)):
        fake_model.seen.clear()
        out = tmp_path / f"out{runs}"
        rc, so, se = run_cli([lp, rp, "-o", out, "--hybrid", "gated", *extra], capsys)
        assert rc == 0, se
        assert len(fake_model.seen) == runs
        got = read_pfm(out / "g_l_disp.pfm")
        took = np.isclose(got, sgbm) & ~invalid & (np.abs(sgbm - 12.0) > 3)
        assert (took | np.isclose(got, 12.0)).all()  # each pixel: SGBM's value or the map's
        assert took[~invalid].mean() > 0.9 and not took[invalid].any()


def test_degenerate_pair_warns_and_gives_zeros(tmp_path, fake_model, capsys):
    lp, rp = make_pair(tmp_path / "in", "thin", h=40, w=1)
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "out"], capsys)
    assert rc == 0 and "warning" in se and "returning 0" in se and se.count("\n") == 1
    np.testing.assert_array_equal(read_pfm(tmp_path / "out" / "thin_l_disp.pfm"), 0.0)
    assert fake_model.seen == []  # the network never ran on it


def test_confidence_outputs_and_masking(tmp_path, fake_model, capsys):
    """--confidence writes the 16-bit PNG and the PFM; --min-confidence zeroes the disparity below it
    in every output; the right view comes from the mirrored pair with --lr-check."""
    lp, rp = make_pair(tmp_path / "in", "scene")
    out = tmp_path / "out"
    rc, so, se = run_cli([lp, rp, "-o", out, "--confidence", "--lr-check", "--focal", 100, "--baseline", 0.1], capsys)
    assert rc == 0, se
    stem = "scene_l"
    assert {f"{stem}_conf.png", f"{stem}_conf.pfm"} <= {p.name for p in out.iterdir()}
    conf = read_pfm(out / f"{stem}_conf.pfm")
    assert conf.shape == (40, 60) and conf.min() >= 0 and conf.max() <= 1
    with Image.open(out / f"{stem}_conf.png") as img:
        q = np.asarray(img)
    np.testing.assert_allclose(q / 65535.0, conf, atol=1 / 65535.0)
    assert len(fake_model.seen) == 2  # the pair and the mirrored pair
    # the threshold is a value the map takes: the pixels below it (some, not all) become 0
    t = float(np.quantile(conf, 0.5))
    assert 0 < (conf < t).mean() < 1
    out2 = tmp_path / "out2"
    rc, so, se = run_cli([lp, rp, "-o", out2, "--min-confidence", t, "--lr-check", "--focal", 100,
                          "--baseline", 0.1], capsys)
    assert rc == 0, se
    assert not (out2 / f"{stem}_conf.png").exists()  # masking alone writes no confidence files
    disp, depth = read_pfm(out2 / f"{stem}_disp.pfm"), read_pfm(out2 / f"{stem}_depth.pfm")
    assert ((disp == 0) == (conf < t)).all() and ((depth == 0) == (conf < t)).all()
    assert np.allclose(disp[conf >= t], 4.0)


def test_sgbm_check_ranks_the_written_confidence(tmp_path, fake_model, capsys):
    """--confidence --sgbm-check: where SGBM agrees with the map (4 px against the pair's 3) the
    confidence lies in the top third; the disparity is the same as without the check."""
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for SGBM")
    lp, rp = make_pair(tmp_path / "in", "scene")
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "a", "--confidence", "--sgbm-check"], capsys)
    assert rc == 0, se
    conf = read_pfm(tmp_path / "a" / "scene_l_conf.pfm")
    assert conf.shape == (40, 60) and conf.min() >= 0 and conf.max() <= 1
    assert np.median(conf[:, 20:]) >= 2 / 3  # SGBM accepts and agrees right of its unsearchable band
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "b", "--confidence"], capsys)
    assert rc == 0, se
    assert np.array_equal(read_pfm(tmp_path / "a" / "scene_l_disp.pfm"), read_pfm(tmp_path / "b" / "scene_l_disp.pfm"))


# ------------------------------------------------------------------------------------ memory budget
def test_max_memory_tiles_a_pair_that_does_not_fit_and_says_so(tmp_path, capsys, monkeypatch):
    from frsnet import memory

    lp, rp = make_pair(tmp_path / "in", "big", h=384, w=768)
    common = ["--model", "frsnet_aa_fast_tiny", "--weights", "none", "--npy"]
    rc, _, se = run_cli([lp, rp, "-o", tmp_path / "whole", *common], capsys)
    assert rc == 0 and "tiles" not in se, se
    # pretend the network needs 20 kB a pixel, so that 384 x 768 needs 5.7 GiB whole and 4G forces tiles
    monkeypatch.setattr(memory, "MODEL_BYTES_PER_PIXEL", 20_000)
    monkeypatch.setattr(memory, "MIN_TILE_PIXELS", 64)
    rc, _, se = run_cli([lp, rp, "-o", tmp_path / "tiled", *common, "--max-memory", "4G", "--halo", "0"], capsys)
    assert rc == 0, se
    assert "frsnet: note:" in se and "tiles of up to" in se
    tiled = np.load(tmp_path / "tiled" / "big_l_disp.npy")
    assert tiled.shape == (384, 768) and np.isfinite(tiled).all()
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "none", *common, "--max-memory", "300M"], capsys)
    errors = [line for line in se.splitlines() if line.startswith("frsnet: error")]
    assert rc == 2 and so == "" and len(errors) == 1 and "cannot be tiled" in errors[0], se
    assert not (tmp_path / "none").exists()
    rc, _, se = run_cli([lp, rp, "-o", tmp_path / "bad", *common, "--max-memory", "lots"], capsys)
    assert rc == 2 and "--max-memory" in se and len(se.strip().splitlines()) == 1


def test_default_hybrid_is_gated_for_an_frsnet_on_a_cpu_and_steps_aside_for_a_confidence(tmp_path, monkeypatch,
                                                                                         capsys):
    """--hybrid auto (the default): the gated SGBM hybrid for an FRSNet on a CPU, said in the summary;
    none with --confidence (which it does not combine with) or for other networks."""
    pytest.importorskip("cv2", reason="the gated hybrid needs OpenCV")
    from frsnet.registry import create_model

    torch.manual_seed(0)
    net = create_model("frsnet_aa_fast_tiny", weights=None).eval()
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)
    lp, rp = make_pair(tmp_path / "in", "scene", h=48, w=96)
    maps = {}
    for tag, extra in (("auto", []), ("none", ["--hybrid", "none"]), ("gated", ["--hybrid", "gated"])):
        rc, so, se = run_cli([lp, rp, "-o", tmp_path / tag, "--npy", "--device", "cpu", *extra], capsys)
        assert rc == 0, se
        assert ("--hybrid gated" in so) == (tag != "none"), so
        maps[tag] = np.load(tmp_path / tag / "scene_l_disp.npy")
    np.testing.assert_array_equal(maps["auto"], maps["gated"])
    assert np.abs(maps["auto"] - maps["none"]).max() > 1.0
    rc, so, se = run_cli([lp, rp, "-o", tmp_path / "conf", "--npy", "--confidence", "--device", "cpu"], capsys)
    assert rc == 0 and "--hybrid" not in so, se
    np.testing.assert_array_equal(np.load(tmp_path / "conf" / "scene_l_disp.npy"), maps["none"])


class _ViewSpy(torch.nn.Module):
    """Stand-in network: keeps the views it was given (``(B, 3, H, W)`` in [0, 1]); 4 px everywhere."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(()))
        self.views = []

    def forward(self, left, right):
        self.views.append((left.clone(), right.clone()))
        return self.w * torch.full((left.shape[0], 1, *left.shape[-2:]), 4.0)


def test_side_by_side_images_are_split_into_their_views(tmp_path, capsys, monkeypatch):
    spy = _ViewSpy()
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: spy.eval())
    rng = np.random.default_rng(0)
    folder = tmp_path / "sbs"
    folder.mkdir()
    frames = []
    for i, width in enumerate((60, 61)):  # an odd width: the middle column belongs to neither view
        img = rng.integers(0, 256, (40, width, 3), dtype=np.uint8)
        Image.fromarray(img).save(folder / f"frame{i}.png")
        frames.append(img)
    rc, out, err = run_cli([folder, "-o", tmp_path / "out", "--side-by-side", "--pair-check", "none"], capsys)
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "out").glob("*_disp.pfm")) == ["frame0_disp.pfm", "frame1_disp.pfm"]
    assert read_pfm(tmp_path / "out" / "frame1_disp.pfm").shape == (40, 30)
    for img, (left, right) in zip(frames, spy.views):
        w = img.shape[1]
        as_tensor = lambda a: torch.from_numpy(a.astype(np.float32) / 255.0).permute(2, 0, 1)[None]  # noqa: E731
        assert torch.allclose(left, as_tensor(img[:, :30]), atol=1e-6)
        assert torch.allclose(right, as_tensor(img[:, w - 30:]), atol=1e-6)
    one = folder / "frame0.png"
    rc, _, err = run_cli([one, one, "-o", tmp_path / "bad", "--side-by-side"], capsys)
    assert rc == 2 and "--side-by-side takes one image" in err and not (tmp_path / "bad").exists()
