"""Bad inputs through every writing subcommand (issue 18): each is refused before any work with exit
status 2 and exactly one line on stderr, leaves nothing behind and never touches an input.

Cases run in-process (``frsnet.cli.main.main``) with a stand-in network and 40x60 images; two run
in a subprocess to check the real exit status and stderr end to end.
"""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

import frsnet.api
from frsnet.cli.main import main
from frsnet.io.pfm import write_pfm

SRC = Path(__file__).resolve().parents[1] / "src"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"


class ConstModel(nn.Module):
    """Stand-in network: 4 px everywhere."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.ones(()))

    def forward(self, left, right):
        return self.w * torch.full((left.shape[0], 1, *left.shape[-2:]), 4.0)


@pytest.fixture
def fake_model(monkeypatch):
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: ConstModel().eval())


def _image(path: Path, seed=0, h=40, w=60):
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    Image.fromarray(img).save(path)
    return path


def _png16(path: Path, h=40, w=60):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((h, w), 4 * 256, np.uint16)).save(path)


def build_world(t: Path) -> None:
    """Inputs every case may use (all under ``t``, so the snapshot covers them)."""
    _image(t / "in" / "s_l.png", 0), _image(t / "in" / "s_r.png", 1)
    _image(t / "d" / "X.png", 2), _image(t / "d" / "X_disp.png", 3)  # the right image is called X_disp
    for sub, seed in (("left", 4), ("right", 5)):
        _image(t / "data" / sub / "a.png", seed)
    (t / "data" / "disp").mkdir()
    write_pfm(t / "data" / "disp" / "a.pfm", np.full((40, 60), 4.0, np.float32))
    (t / "data" / "predictions").mkdir()
    write_pfm(t / "data" / "predictions" / "left_a_disp.pfm", np.full((40, 60), 3.0, np.float32))
    k = t / "kitti" / "training"
    _image(k / "image_2" / "000000_10.png", 6), _image(k / "image_3" / "000000_10.png", 7)
    _png16(k / "disp_occ_0" / "000000_10.png"), _png16(k / "disp_noc_0" / "000000_10.png")
    (t / "afile").write_text("a regular file\n")
    (t / "w.safetensors").write_bytes(b"weights a user wants to keep")


def snapshot(root: Path) -> dict:
    """Every path under ``root``: files with bytes and mtime, links with their target, folders by name."""
    snap = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            rel = str(p.relative_to(root))
            if p.is_symlink():
                snap[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                snap[rel] = ("dir",)
            else:
                snap[rel] = ("file", p.read_bytes(), p.stat().st_mtime_ns)
    return snap


def _symlink_right(t):
    (t / "out").mkdir()
    os.symlink(t / "in" / "s_r.png", t / "out" / "s_l_disp.png")


def _hardlink_right(t):
    (t / "out").mkdir()
    os.link(t / "in" / "s_r.png", t / "out" / "s_l_disp.pfm")


def _dir_in_the_way(t):
    (t / "out" / "s_l_disp_color.png").mkdir(parents=True)


def _calib(text):
    def setup(t):
        (t / "calib.txt").write_text(text)
    return setup


def _nan_weights(t):
    from frsnet.weights_io import save_weights

    m = frsnet.create_model("frsnet_aa_fast_tiny")
    with torch.no_grad():
        next(m.parameters()).view(-1)[0] = float("nan")
    save_weights(m, t / "nan.safetensors", dtype=None)


def _config(text):
    def setup(t):
        (t / "cfg.yaml").write_text(f"base: {CONFIG}\n{text}")
    return setup


def _readonly(t):
    (t / "ro").mkdir()
    os.chmod(t / "ro", 0o555)


PAIR = ["predict", "{t}/in/s_l.png", "{t}/in/s_r.png", "-o", "{t}/out"]
EVAL = ["evaluate", "--dataset", "folder", "--data-root", "{t}/data", "--method", "sgbm"]
TRAIN = ["train", "--config", "{t}/cfg.yaml"]
CALIB = ["calibrate", "{t}/data/left", "{t}/data/right", "--board", "9x6"]
PGT = ["pseudo-gt", "--data-root", "{t}/kitti", "--weights", "none"]
MIDDLEBURY = "cam0=[{f} 0 30; 0 {f} 20; 0 0 1]\ndoffs=0\nbaseline={b}\n"

# (id, argv, setup, the text stderr must contain, use the stand-in network)
CASES = [
    # 1. outputs never replace inputs
    ("predict-right-is-an-output", ["predict", "{t}/d/X.png", "{t}/d/X_disp.png", "-o", "{t}/d"], None,
     "X_disp.png: output would replace an input", True),
    ("predict-output-symlink-to-input", PAIR, _symlink_right, "s_r.png", True),
    ("predict-output-hardlink-of-input", PAIR, _hardlink_right, "s_r.png", True),
    ("predict-weights-would-be-output", PAIR + ["--npy", "--weights", "{t}/out/s_l_disp.npy"],
     lambda t: (t / "out").mkdir() or (t / "out" / "s_l_disp.npy").write_bytes(b"w"), "s_l_disp.npy", True),
    ("evaluate-saved-predictions-over-scored-ones",
     ["evaluate", "--dataset", "folder", "--data-root", "{t}/data", "--predictions", "{t}/data/predictions",
      "-o", "{t}/data", "--save-predictions"], None, "left_a_disp.pfm: output would replace", True),
    ("pseudo-gt-into-its-own-dataset", PGT + ["-o", "{t}/kitti", "--overwrite"], None,
     "disp_occ_0/000000_10.png: output would replace", True),
    ("train-export-over-init-weights",
     TRAIN + ["out_dir={t}", "init_weights={t}/w.safetensors", "export.name=w.safetensors"],
     _config(""), "w.safetensors: output would replace", True),
    # 2. destinations checked before any work
    ("predict-directory-in-the-way", PAIR, _dir_in_the_way, "s_l_disp_color.png: a directory", True),
    # 4. bad numbers refused up front
    ("predict-focal-nan", PAIR + ["--focal", "nan", "--baseline", "0.1"], None, "--focal", True),
    ("predict-baseline-inf", PAIR + ["--focal", "100", "--baseline", "inf"], None, "--baseline", True),
    ("predict-doffs-nan", PAIR + ["--focal", "100", "--baseline", "0.1", "--doffs", "nan"], None, "--doffs", True),
    ("predict-vmax-inf", PAIR + ["--vmax", "inf"], None, "--vmax", True),
    ("predict-calib-focal-0", PAIR + ["--calib", "{t}/calib.txt"], _calib(MIDDLEBURY.format(f=0, b=100)),
     "calib.txt", True),
    ("predict-calib-baseline-negative", PAIR + ["--calib", "{t}/calib.txt"],
     _calib(MIDDLEBURY.format(f=200, b=-100)), "baseline", True),
    ("predict-calib-baseline-nan", PAIR + ["--calib", "{t}/calib.txt"],
     _calib(MIDDLEBURY.format(f=200, b="nan")), "baseline", True),
    ("evaluate-max-disp-negative", EVAL + ["--max-disp", "-16", "-o", "{t}/eout"], None, "--max-disp", True),
    ("evaluate-max-disp-nan", EVAL + ["--max-disp", "nan", "-o", "{t}/eout"], None, "--max-disp", True),
    ("evaluate-max-disp-inf", EVAL + ["--max-disp", "inf", "-o", "{t}/eout"], None, "--max-disp", True),
    ("synth-max-disp-nan", ["synth", "{t}/sout", "--max-disp", "nan"], None, "--max-disp", True),
    ("synth-seed-negative", ["synth", "{t}/sout", "--seed", "-1"], None, "--seed", True),
    ("synth-count-negative", ["synth", "{t}/sout", "--count", "-2"], None, "--count", True),
    ("synth-edge-contrast-negative", ["synth", "{t}/sout", "--edge-contrast", "-0.1"], None, "--edge-contrast", True),
    ("synth-objects-missing", ["synth", "{t}/sout", "--objects", "{t}/nope"], None, "--objects", True),
    ("train-lr-nan", TRAIN + ["out_dir={t}/tout"], _config("train: {lr: .nan}\n"), "train.lr", True),
    ("train-lr-inf", TRAIN + ["out_dir={t}/tout", "train.lr=.inf"], _config(""), "train.lr", True),
    ("train-lr-negative", TRAIN + ["out_dir={t}/tout", "train.lr=-1e-3"], _config(""), "train.lr", True),
    ("train-steps-negative", TRAIN + ["out_dir={t}/tout", "train.steps=-5"], _config(""), "train.steps", True),
    ("train-batch-size-0", TRAIN + ["out_dir={t}/tout"], _config("train: {batch_size: 0}\n"),
     "train.batch_size", True),
    ("bench-large-mp-nan", ["bench", "--models", "frsnet_aa_tiny", "--large-mp", "nan", "-o", "{t}/bout"], None,
     "--large-mp", True),
    # 5. output locations checked before the work
    ("evaluate-out-is-a-file", EVAL + ["-o", "{t}/afile"], None, "afile", True),
    ("evaluate-out-under-a-file", EVAL + ["-o", "{t}/afile/sub"], None, "afile", True),
    ("bench-out-is-a-file", ["bench", "--models", "frsnet_aa_tiny", "-o", "{t}/afile"], None, "afile", True),
    ("bench-out-under-a-file", ["bench", "--models", "frsnet_aa_tiny", "-o", "{t}/afile/b"], None, "afile", True),
    ("train-out-is-a-file", TRAIN + ["out_dir={t}/afile"], _config(""), "afile", True),
    ("train-out-under-a-file", TRAIN + ["--out-dir", "{t}/afile/run"], _config(""), "afile", True),
    ("pseudo-gt-out-is-a-file", PGT + ["-o", "{t}/afile"], None, "afile", True),
    ("pseudo-gt-out-under-a-file", PGT + ["-o", "{t}/afile/x"], None, "afile", True),
    ("synth-out-under-a-file", ["synth", "{t}/afile/s"], None, "afile", True),
    ("evaluate-out-read-only", EVAL + ["-o", "{t}/ro/e"], _readonly, "not writable", True),
    ("calibrate-out-under-a-file", CALIB + ["--square", "25", "-o", "{t}/afile/rig.yml"], None, "afile", True),
    ("calibrate-square-nan", CALIB + ["--square", "nan", "-o", "{t}/rig.yml"], None, "--square", True),
    ("calibrate-board-one-number", ["calibrate", "{t}/data/left", "{t}/data/right", "--board", "9", "--square", "2",
                                    "-o", "{t}/rig.yml"], None, "--board", True),
    ("predict-rectify-missing-file", PAIR + ["--rectify", "{t}/nope.yml"], None, "nope.yml: no such file", True),
    ("predict-rectify-not-a-calibration", PAIR + ["--rectify", "{t}/calib.txt"], _calib("hello: 1\n"),
     "not a rig calibration", True),
    # 6. silent wrong outputs
    ("predict-nan-weights", PAIR + ["--model", "frsnet_aa_fast_tiny", "--weights", "{t}/nan.safetensors"],
     _nan_weights, "nan.safetensors contain NaN", False),
]


def run_case(t: Path, argv, capsys):
    rc = main([a.format(t=t) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_refused(rc, err, expect, before, after):
    assert rc == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err and "error:" in err, err
    assert expect in err, err
    assert after == before  # nothing created, removed or changed: inputs untouched, no leftovers


@pytest.mark.parametrize("argv,setup,expect,fake", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_refused_cleanly(tmp_path, capsys, monkeypatch, argv, setup, expect, fake):
    if setup is _readonly and os.geteuid() == 0:  # root writes anywhere: make the check see what a user would
        import frsnet.cli.guards as guards

        real = os.access
        monkeypatch.setattr(guards.os, "access", lambda p, m: real(p, m) and Path(p).name != "ro")
    if fake:
        monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: ConstModel().eval())
    monkeypatch.chdir(tmp_path)
    build_world(tmp_path)
    if setup is not None:
        setup(tmp_path)
    before = snapshot(tmp_path)
    rc, _out, err = run_case(tmp_path, argv, capsys)
    assert_refused(rc, err, expect, before, snapshot(tmp_path))


# ------------------------------------------------------------------------------------ numeric options
BAD = [math.nan, math.inf, -math.inf]
# (argv, option, which finite values are valid); bench names an unknown model, so a valid value is
# refused for that (after the numbers are checked) instead of starting a benchmark
NUMERIC = [
    (PAIR + ["--baseline", "0.1"], "--focal", lambda v: v > 0),
    (PAIR + ["--focal", "100"], "--baseline", lambda v: v > 0),
    (PAIR + ["--focal", "100", "--baseline", "0.1"], "--doffs", lambda v: True),
    (PAIR, "--vmax", lambda v: v > 0),
    (PAIR, "--pass-factor", lambda v: v > 1),
    (["synth", "{t}/sout", "--count", "1", "--height", "8", "--width", "16"], "--max-disp", lambda v: 0 < v <= 16),
    (EVAL + ["-o", "{t}/eout"], "--max-disp", lambda v: v > 0),
    (["bench", "--models", "nope", "-o", "{t}/bout"], "--large-mp", lambda v: v > 0),
    (["bench", "--models", "nope", "-o", "{t}/bout"], "--timeout", lambda v: v > 0),
    (["bench", "--models", "nope", "-o", "{t}/bout"], "--mem-limit", lambda v: v > 0),
]
VALUES = [math.nan, math.inf, -math.inf, 0.0, -1.0, -1e308, 1e-300, 1e308]


@pytest.mark.parametrize("argv,option,valid", NUMERIC, ids=[f"{a[0]}{o}" for a, o, _ in NUMERIC])
def test_numeric_options_never_crash(tmp_path, capsys, monkeypatch, fake_model, argv, option, valid):
    """NaN, +-inf, 0, negative, tiny and huge: every value either works (exit 0, no traceback) or is
    refused before any work (exit 2, one line naming the option, nothing written)."""
    monkeypatch.chdir(tmp_path)
    build_world(tmp_path)
    for v in VALUES:
        before = snapshot(tmp_path)
        rc, _out, err = run_case(tmp_path, argv + [f"{option}={v!r}" if math.isfinite(v) else f"{option}={v}"],
                                 capsys)
        if not (math.isfinite(v) and valid(v)):
            assert_refused(rc, err, option, before, snapshot(tmp_path))
        elif argv[0] == "bench":
            assert_refused(rc, err, "unknown model(s) nope", before, snapshot(tmp_path))
        elif argv[0] == "evaluate" and rc == 2:  # SGBM: a range the 60 px image cannot hold, one clean line
            assert "needs >" in err.splitlines()[-1] and "Traceback" not in err, (v, err)
        else:
            assert rc == 0 and "Traceback" not in err and "Warning" not in err, (v, err)


def test_train_config_numbers(tmp_path, capsys):
    """Non-finite or negative numbers anywhere in a training config are refused, naming the key."""
    (tmp_path / "cfg.yaml").write_text(f"base: {CONFIG}\n")
    for key, v in [("train.lr", ".nan"), ("train.lr", "-.inf"), ("train.lr", "0"), ("train.weight_decay", ".nan"),
                   ("train.gamma", "-1"), ("train.grad_clip", ".inf"), ("train.betas", "[0.9, .nan]"),
                   ("train.steps", "1e30"), ("train.batch_size", "true"), ("data.max_disp", ".nan"),
                   ("val.every", "-1"), ("loss.max_disp", "-4"), ("data.length", "0"), ("train.seed", "-3")]:
        before = snapshot(tmp_path)
        rc, _out, err = run_case(tmp_path, ["train", "--config", "{t}/cfg.yaml", "out_dir={t}/tout", f"{key}={v}"],
                                 capsys)
        assert_refused(rc, err, key, before, snapshot(tmp_path))


# ------------------------------------------------------------------------------------ end to end
def _cli(args, cwd):
    env = {**os.environ, "PYTHONPATH": str(SRC), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "frsnet.cli.main", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_subprocess_predict_refuses_to_overwrite_the_right_image(tmp_path):
    build_world(tmp_path)
    before = snapshot(tmp_path)
    r = _cli(["predict", "d/X.png", "d/X_disp.png", "-o", "d", "--weights", "none", "--device", "cpu"], tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "X_disp.png" in r.stderr, r.stderr
    assert snapshot(tmp_path) == before


def test_subprocess_synth_bad_seed_and_argparse_errors_are_one_line(tmp_path):
    r = _cli(["synth", "s", "--seed", "-1"], tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--seed" in r.stderr, r.stderr
    r = _cli(["evaluate", "--dataset", "motorcycle", "-o", "e", "--max-disp", "-16"], tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--max-disp" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------ outputs
def test_clipped_kitti_png_warns_and_pfm_keeps_values(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: _Big().eval())
    build_world(tmp_path)
    rc, _out, err = run_case(tmp_path, PAIR, capsys)
    assert rc == 0 and err.count("\n") == 1 and "warning" in err and "_disp.pfm" in err, err
    from frsnet.io.pfm import read_pfm

    np.testing.assert_allclose(read_pfm(tmp_path / "out" / "s_l_disp.pfm"), 300.0)


class _Big(ConstModel):
    def forward(self, left, right):
        return self.w * torch.full((left.shape[0], 1, *left.shape[-2:]), 300.0)


def test_synth_pairs_are_published_whole_and_leftovers_cleaned(tmp_path, capsys):
    dead = tmp_path / "s" / "disp" / ".000001.pfm.frsnet-tmp-999999999-zz.pfm"  # a SIGKILLed run's
    dead.parent.mkdir(parents=True)
    dead.write_bytes(b"")
    old = os.umask(0o022)
    try:
        rc = main(["synth", str(tmp_path / "s"), "--count", "2", "--height", "16", "--width", "24"])
    finally:
        os.umask(old)
    assert rc == 0, capsys.readouterr().err
    for sub, ext in (("left", "png"), ("right", "png"), ("disp", "pfm"), ("disp_png", "png"), ("noc", "png")):
        files = sorted(p.name for p in (tmp_path / "s" / sub).iterdir())
        assert files == [f"000000.{ext}", f"000001.{ext}"], files
        assert all((tmp_path / "s" / sub / f).stat().st_mode & 0o777 == 0o644 for f in files)


def test_predict_rolls_back_a_pair_when_a_rename_fails(tmp_path, capsys, monkeypatch, fake_model):
    build_world(tmp_path)
    real, calls = os.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    before = snapshot(tmp_path)
    rc, _out, err = run_case(tmp_path, PAIR, capsys)
    assert_refused(rc, err, "No space left", before, snapshot(tmp_path))  # the first file rolled back too


def test_sigterm_removes_temporaries_and_keeps_pairs_whole(tmp_path):
    import signal
    import time

    # PYTHONFAULTHANDLER: if the child ever hangs after the signal (it did once, under a loaded suite),
    # the SIGABRT below makes it print every thread's stack into the failure message
    env = {**os.environ, "PYTHONPATH": str(SRC), "OMP_NUM_THREADS": "1", "PYTHONFAULTHANDLER": "1"}
    # 5,000 pairs: far more than the child can write before the signal (500 took 11 s in a CI run, and once
    # the child had finished before the parent saw its second pair). stderr goes to a file, not a pipe
    # nobody reads until the end, so the progress bar can never block the child.
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err_file:
        proc = subprocess.Popen([sys.executable, "-m", "frsnet.cli.main", "synth", "s", "--count", "5000",
                                 "--height", "48", "--width", "64"], cwd=tmp_path, env=env,
                                stdout=subprocess.DEVNULL, stderr=err_file)
    def finished_pairs() -> int:  # pathlib's glob also matches the hidden temporaries: skip them
        noc = tmp_path / "s" / "noc"
        return sum(not p.name.startswith(".") for p in noc.glob("*.png")) if noc.is_dir() else 0

    # 300 s: a child that starts beside two trainings and a scoring can take minutes to import torch;
    # signalled before its second pair the test would fail on the pair count, not on what it checks
    deadline = time.time() + 300
    while time.time() < deadline and finished_pairs() < 2 and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, f"synth ended (rc {proc.returncode}) before it was signalled"
    if finished_pairs() < 2:
        proc.kill()
        proc.wait(timeout=30)
        pytest.fail("synth wrote fewer than 2 pairs in 300 s (a starved machine?); its stderr:\n"
                    + err_path.read_text()[-3000:])
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)  # faulthandler dumps the stacks, then the child dies
        proc.wait(timeout=30)
        pytest.fail("synth did not exit within 60 s of SIGTERM; its stderr:\n" + err_path.read_text()[-6000:])
    err = err_path.read_text()
    assert proc.returncode == 143 and err.strip().endswith("frsnet: terminated"), err
    names = {sub: sorted(p.name for p in (tmp_path / "s" / sub).iterdir())
             for sub in ("left", "right", "disp", "disp_png", "noc")}
    assert not any(".frsnet-tmp-" in n for v in names.values() for n in v), names
    stems = {sub: [n.split(".")[0] for n in v] for sub, v in names.items()}
    assert len({tuple(v) for v in stems.values()}) == 1 and len(stems["noc"]) >= 2  # every pair whole


def test_internal_error_is_one_line_exit_1_and_debug_shows_it(capsys, monkeypatch):
    import frsnet.cli.main as M

    def boom(args):
        raise RuntimeError("something\nunexpected")

    orig = M.build_parser

    def build():  # the `models` subcommand fails with a bug-like exception
        p = orig()
        for action in p._subparsers._group_actions:
            action.choices["models"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(M, "build_parser", build)
    assert M.main(["models"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: RuntimeError: something unexpected" in err
    assert "Traceback" not in err and "--debug" in err
    with pytest.raises(RuntimeError):
        M.main(["--debug", "models"])


def test_fifo_input_is_refused_not_waited_on(tmp_path, capsys):
    import os

    from frsnet.cli.main import main as cli_main

    fifo = tmp_path / "left.png"
    os.mkfifo(fifo)
    other = tmp_path / "right.png"
    other.write_bytes(b"x")
    rc = cli_main(["predict", str(fifo), str(other), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "not a regular file" in err
