"""Index manifests (frsnet.data.index): every GT decoding, bad lines, `frsnet evaluate --dataset index`
with per-dataset pooling, and the trainer's real-pair validation (val_real) — all on fixtures written here."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from cli_helpers import run_inprocess
from frsnet.data.datasets import build_dataset
from frsnet.data.index import COLUMNS, IndexDataset, read_manifest
from frsnet.eval.evaluate import safe_stem
from frsnet.io.pfm import write_pfm

ROOT = Path(__file__).resolve().parents[1]
SRC = str(ROOT / "src")
H, W = 16, 40
HEADER = "\t".join(COLUMNS)


def _img(path, seed, grey=False):
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 256, (H, W) if grey else (H, W, 3), dtype=np.uint8)
    Image.fromarray(a).save(path)
    return a


def _dense(seed):
    """A 'true' disparity for every pixel (px), in the range an 8-bit /8 file can hold exactly."""
    return np.round(np.random.default_rng(seed).uniform(1.0, 12.0, (H, W)) * 8) / 8


def write_fixture(root: Path) -> dict:
    """Five pairs in four groups, one per decoding; returns {name: (dense disp, valid, group)}.

    kitti/a, kitti/b  png16 (v/256, 0 = invalid)   group "KITTI"
    mb/art            png8  (v/2, 0 = invalid)     group "Middlebury half", grey left/right images
    mb2001/map        pgm8  (v/8, dense)           group "Middlebury 2001", PGM images
    eth/terrace       pfm   (inf = invalid)        group "ETH3D"
    """
    truth, lines = {}, [HEADER, "# a comment line, then a blank one", ""]

    def add(src, scene, group, decoding, disp_file, dense, valid, grey=False, ext="png"):
        base = root / src
        _img(base / scene / f"left.{ext}", len(truth) * 2, grey)
        _img(base / scene / f"right.{ext}", len(truth) * 2 + 1, grey)
        truth[f"{src}/{scene}"] = (dense, valid, group)
        lines.append("\t".join([src, scene, group, f"{scene}/left.{ext}", f"{scene}/right.{ext}",
                                f"{scene}/{disp_file}", decoding, str(W), str(H)]))

    for k, scene in enumerate(("a", "b")):
        d = _dense(k)
        valid = np.random.default_rng(10 + k).random((H, W)) < 0.4  # sparse, like LiDAR
        (root / "kitti" / scene).mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.where(valid, np.round(d * 256), 0).astype(np.uint16)).save(root / "kitti" / scene / "gt.png")
        add("kitti", scene, "KITTI", "png16: d=v/256, 0=invalid", "gt.png", d, valid)
    d = np.round(_dense(2) * 2) / 2
    valid = np.ones((H, W), bool)
    valid[:, :5] = False  # occluded strip: 0 in the file
    (root / "mb" / "art").mkdir(parents=True)
    Image.fromarray(np.where(valid, d * 2, 0).astype(np.uint8)).save(root / "mb" / "art" / "disp1.png")
    add("mb", "art", "Middlebury half", "png8: d=v/2, 0=invalid", "disp1.png", d, valid, grey=True)
    d = _dense(3)
    d[0, 0] = 0.0  # dense: a 0 is a valid zero disparity, not a hole
    (root / "mb2001" / "map").mkdir(parents=True)
    Image.fromarray((d * 8).astype(np.uint8)).save(root / "mb2001" / "map" / "disp0.pgm")
    add("mb2001", "map", "Middlebury 2001", "pgm8: d=v/8 (dense)", "disp0.pgm", d, np.ones((H, W), bool),
        grey=True, ext="pgm")
    d = _dense(4).astype(np.float32)
    valid = np.ones((H, W), bool)
    valid[H // 2:, W // 2:] = False
    (root / "eth" / "terrace").mkdir(parents=True)
    write_pfm(root / "eth" / "terrace" / "disp0.pfm", np.where(valid, d, np.inf).astype(np.float32))
    add("eth", "terrace", "ETH3D", "pfm: d=v, inf=invalid", "disp0.pfm", d, valid)
    (root / "INDEX.tsv").write_text("\n".join(lines) + "\n")
    return truth


@pytest.fixture
def index_root(tmp_path):
    root = tmp_path / "devval_like"
    return root, write_fixture(root)


# ---------------------------------------------------------------- the reader, every decoding


def test_every_decoding_reads_to_the_data_contract(index_root):
    root, truth = index_root
    ds = build_dataset("index", root)
    assert isinstance(ds, IndexDataset) and len(ds) == 5
    assert ds.groups == ["KITTI", "KITTI", "Middlebury half", "Middlebury 2001", "ETH3D"]
    for i, (name, (dense, valid, group)) in enumerate(truth.items()):
        item = ds[i]
        assert item["name"] == name and item["group"] == group
        for k in ("left", "right"):
            assert item[k].shape == (3, H, W) and item[k].dtype == torch.float32
            assert 0.0 <= float(item[k].min()) and float(item[k].max()) <= 1.0
        assert item["disp"].shape == (1, H, W) and item["disp"].dtype == torch.float32
        assert item["valid"].shape == (1, H, W) and item["valid"].dtype == torch.bool
        np.testing.assert_array_equal(item["valid"][0].numpy(), valid)
        np.testing.assert_allclose(item["disp"][0].numpy(), np.where(valid, dense, 0), atol=1 / 512)
        assert float(item["disp"][~item["valid"]].abs().sum()) == 0.0
    grey = ds[2]["left"]
    assert torch.equal(grey[0], grey[1]) and torch.equal(grey[1], grey[2])  # grey expanded to 3 channels
    assert bool(ds[3]["valid"][0, 0, 0]) and float(ds[3]["disp"][0, 0, 0]) == 0.0  # pgm8: dense


def test_manifest_without_header_and_with_crlf(index_root):
    root, _ = index_root
    lines = (root / "INDEX.tsv").read_text().splitlines()[1:]
    (root / "other.tsv").write_text("\r\n".join(lines) + "\r\n")
    ds = IndexDataset(root, manifest="other.tsv")
    assert len(ds) == 5 and ds.samples[0].line == 3  # after the comment and the blank line


BAD_LINES = {
    "columns": (lambda f: f[:-1], "expected 9 tab-separated columns"),
    "decoding": (lambda f: f[:6] + ["png12: d=v/4"] + f[7:], "unknown gt_decoding"),
    "contradiction": (lambda f: f[:6] + ["png16: d=v/100"] + f[7:], "d=v/100"),
    "missing file": (lambda f: f[:3] + ["nope.png"] + f[4:], "left image 'nope.png' not found"),
    "width": (lambda f: f[:7] + ["wide"] + f[8:], "width 'wide' is not an integer"),
    "height": (lambda f: f[:8] + ["16.5"], "height '16.5' is not an integer"),
    "empty": (lambda f: f[:2] + [""] + f[3:], "empty column(s) dataset"),
}


@pytest.mark.parametrize("case", sorted(BAD_LINES))
def test_bad_line_names_file_and_line(index_root, case):
    root, _ = index_root
    lines = (root / "INDEX.tsv").read_text().splitlines()
    edit, words = BAD_LINES[case]
    lines[4] = "\t".join(edit(lines[4].split("\t")))  # line 5: kitti/b
    (root / "INDEX.tsv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as exc:
        IndexDataset(root)
    msg = str(exc.value)
    assert msg.startswith(f"{root / 'INDEX.tsv'}:5: ") and words in msg and "\n" not in msg, msg


def test_bad_header_duplicates_and_empty(index_root, tmp_path):
    root, _ = index_root
    text = (root / "INDEX.tsv").read_text()
    lines = text.splitlines()
    (root / "h.tsv").write_text("\n".join(["source_dir\tscene\tgroup" + HEADER[len("source_dir\tscene\tdataset"):]]
                                          + lines[1:]))
    with pytest.raises(ValueError, match=r"h\.tsv:1: header"):
        read_manifest(root / "h.tsv")
    (root / "d.tsv").write_text("\n".join(lines + [lines[3]]))
    with pytest.raises(ValueError, match=r"d\.tsv:9: pair 'kitti/a' is listed twice \(also on line 4\)"):
        read_manifest(root / "d.tsv")
    (root / "e.tsv").write_text(HEADER + "\n")
    with pytest.raises(ValueError, match=r"e\.tsv: no pairs listed"):
        read_manifest(root / "e.tsv")
    with pytest.raises(FileNotFoundError, match="missing.tsv"):
        IndexDataset(root, manifest="missing.tsv")


def test_file_errors_when_read_name_the_line(index_root):
    root, _ = index_root
    lines = (root / "INDEX.tsv").read_text().splitlines()
    f = lines[3].split("\t")
    lines[3] = "\t".join(f[:7] + [str(W + 1), f[8]])  # line 4: kitti/a listed one px too wide
    f = lines[5].split("\t")
    lines[5] = "\t".join(f[:6] + ["png16"] + f[7:])  # line 6: an 8-bit file decoded as 16-bit
    (root / "INDEX.tsv").write_text("\n".join(lines) + "\n")
    ds = IndexDataset(root)
    with pytest.raises(ValueError, match=rf"INDEX\.tsv:4: left image .* is {W}x{H} px but the manifest says "
                                         rf"{W + 1}x{H}"):
        ds[0]
    with pytest.raises(ValueError, match=r"INDEX\.tsv:6: .*disp1\.png: decoding png16 expects a single-channel "
                                         r"16-bit image"):
        ds[2]
    with pytest.raises(ValueError, match="no splits"):
        build_dataset("index", root, split="train")


# ---------------------------------------------------------------- `frsnet evaluate --dataset index`


def _subprocess_cli(*args):
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "frsnet.cli.main", "evaluate", *map(str, args), "--quiet"],
                          capture_output=True, text=True, env=env, timeout=300)


def _cli(*args):
    """``frsnet evaluate ARGS --quiet`` in this process (:mod:`cli_helpers`)."""
    return run_inprocess("evaluate", *args, "--quiet")


ERRORS = {"kitti/a": 0.5, "kitti/b": 4.0, "mb/art": 2.5, "mb2001/map": 1.0, "eth/terrace": 3.5}


def test_cli_pools_per_dataset_and_prints_it_last(index_root, tmp_path):
    root, truth = index_root
    preds = tmp_path / "preds"
    preds.mkdir()
    for name, (dense, _, _) in truth.items():  # known errors: a constant offset per pair
        write_pfm(preds / f"{safe_stem(name)}_disp.pfm", (dense + ERRORS[name]).astype(np.float32))
    out = tmp_path / "out"
    r = _subprocess_cli("--dataset", "index", "--data-root", root, "--predictions", preds, "-o", out)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["n_ok"] == 5 and list(s["groups"]) == ["KITTI", "Middlebury half", "Middlebury 2001", "ETH3D"]
    expect = {}
    for name, (_, valid, group) in truth.items():
        e = expect.setdefault(group, {"n": 0, "sum": 0.0, "bad2": 0, "bad3": 0, "pairs": 0})
        n, err = int(valid.sum()), ERRORS[name]
        e["n"] += n
        e["sum"] += n * err
        e["bad2"] += n * (err > 2)
        e["bad3"] += n * (err > 3)  # every GT here is <= 12 px, so err > 3 is also > 5 %: D1 = bad3
        e["pairs"] += 1
    for group, e in expect.items():
        g = s["groups"][group]
        assert g["pixels"] == e["n"] and g["pairs"] == e["pairs"]
        assert g["epe"] == pytest.approx(e["sum"] / e["n"], abs=1e-4)
        assert g["bad2"] == pytest.approx(100 * e["bad2"] / e["n"], abs=1e-6)
        assert g["bad3"] == pytest.approx(100 * e["bad3"] / e["n"], abs=1e-6)
        assert g["d1"] == pytest.approx(g["bad3"], abs=1e-6)
    # stdout: one line per pair, then the pooled per-dataset figures as its last lines
    lines = r.stdout.rstrip("\n").splitlines()
    for name in truth:
        assert any(ln.startswith(f"| {name} | ") for ln in lines), name
    tail = lines[-len(expect):]
    for line, group in zip(tail, expect):
        g = s["groups"][group]
        assert line.startswith(f"| {group} | {g['pairs']} | {g['pixels']} | {g['epe']:.3f} | {g['bad2']:.2f} |"), line
    assert "pooled per dataset" in lines[-len(expect) - 4]
    rows = list(csv.DictReader(open(out / "per_image.csv")))
    assert [r["group"] for r in rows] == [g for _, _, g in truth.values()]
    assert "pooled per dataset" in (out / "summary.md").read_text()


def test_cli_sgbm_range_from_each_pairs_gt(index_root, tmp_path):
    pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is needed for --method sgbm")
    root, truth = index_root
    out = tmp_path / "sgbm"
    r = _cli("--dataset", "index", "--data-root", root, "--method", "sgbm", "-o", out)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert set(s["groups"]) == {g for _, _, g in truth.values()}
    assert s["settings"]["sgbm_max_disp"].startswith("per pair")
    rows = {r["name"]: r for r in csv.DictReader(open(out / "per_image.csv"))}
    for name, (dense, valid, _) in truth.items():
        want = 16 * -(-(int(np.floor(dense[valid].max())) + 1) // 16)
        assert int(rows[name]["sgbm_num_disp"]) == want
    assert r.stdout.rstrip("\n").splitlines()[-1].startswith("| ETH3D | 1 | ")
    # a fixed range still wins when given
    r = _cli("--dataset", "index", "--data-root", root, "--method", "sgbm", "--max-disp", "16", "-o", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "f" / "summary.json").read_text())["settings"]["sgbm"]["numDisparities"] == [16]


def test_cli_bad_manifest_is_one_line_exit_2(index_root, tmp_path):
    root, _ = index_root
    lines = (root / "INDEX.tsv").read_text().splitlines()
    lines[5] = lines[5].replace("png8: d=v/2", "png9")
    (root / "INDEX.tsv").write_text("\n".join(lines) + "\n")
    r = _cli("--dataset", "index", "--data-root", root, "--method", "sgbm", "-o", tmp_path / "o")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("frsnet: error:") and f"{root / 'INDEX.tsv'}:6:" in err[0], err


# ---------------------------------------------------------------- training: val_real


def test_stratified_subset_shares_the_limit_between_groups():
    from frsnet.train.validation import stratified_subset

    groups = ["M"] * 23 + ["K15"] * 2 + ["K12"] * 2 + ["E"] * 2 + ["M01"]
    pick = stratified_subset(groups, 8)
    assert len(pick) == 8 and pick == sorted(pick)
    assert [groups[i] for i in pick].count("M") == 2 and {groups[i] for i in pick} == set(groups)
    assert pick[:2] == [0, 11]  # evenly spaced inside the 23
    assert stratified_subset(groups, None) == list(range(30)) == stratified_subset(groups, 99)
    assert stratified_subset(["a", "b", "b"], 1) == [0]


def test_real_validation_matches_evaluate_with_max_side(index_root):
    from frsnet.eval.evaluate import NetworkPredictor, evaluate
    from frsnet.registry import create_model
    from frsnet.train.validation import RealValidation

    root, _ = index_root
    model = create_model("frsnet_aa_tiny").train()
    rv = RealValidation(root, limit=None, max_side=24)
    res = rv.run(model, torch.device("cpu"))
    assert model.training  # mode restored
    acc, _ = evaluate(IndexDataset(root), NetworkPredictor(model, "cpu", None, max_side=24), progress=False)
    ref = acc.summary()["groups"]
    assert list(res["groups"]) == list(ref) and res["n_pairs"] == 5 and res["all"]["pairs"] == 5
    for g, m in res["groups"].items():
        for k in ("epe", "bad2", "bad3", "d1", "pixels", "pairs"):
            assert m[k] == pytest.approx(ref[g][k], rel=1e-5, abs=1e-5), (g, k)


def test_real_validation_with_two_passes_matches_evaluate(index_root):
    from frsnet.eval.evaluate import NetworkPredictor, evaluate
    from frsnet.models.passes import TwoPass
    from frsnet.registry import create_model
    from frsnet.train.validation import RealValidation

    root, _ = index_root
    model = create_model("frsnet_aa_tiny").train()
    res = RealValidation(root, limit=None, max_side=48, passes=2).run(model, torch.device("cpu"))
    assert model.training
    model.eval()
    acc, _ = evaluate(IndexDataset(root), NetworkPredictor(TwoPass(model), "cpu", None, max_side=48),
                      progress=False)
    for g, m in res["groups"].items():
        assert m["epe"] == pytest.approx(acc.summary()["groups"][g]["epe"], rel=1e-5, abs=1e-5), g
    with pytest.raises(ValueError, match="val_real.passes"):
        RealValidation(root, passes=3)


def test_trainer_val_real_logs_per_group(index_root, tmp_path):
    from frsnet.train import trainer as T
    from frsnet.train.config import load_config
    from frsnet.weights_io import read_metadata

    root, _ = index_root
    out = tmp_path / "run"
    cfg = load_config(ROOT / "configs" / "tiny_test.yaml",
                      [f"out_dir={out}", "train.steps=2", "val.every=1", f"val_real.root={root}",
                       "val_real.limit=3", "val_real.max_side=24", "export.snapshots=true"])
    summary = T.train(cfg)
    rows = list(csv.DictReader(open(out / "val_real.csv")))
    # 3 pairs shared out over the first 3 groups; validations at step 1 and at the end (step 2)
    assert [(r["step"], r["group"]) for r in rows] == [
        (s, g) for s in ("1", "2") for g in ("KITTI", "Middlebury half", "Middlebury 2001", "(all)")]
    assert all(float(r["epe"]) >= 0 and 0 <= float(r["bad3"]) <= 100 and float(r["time_s"]) > 0 for r in rows)
    assert rows[3]["pairs"] == "3" and int(rows[3]["pixels"]) == sum(int(r["pixels"]) for r in rows[:3])
    assert len(list(csv.DictReader(open(out / "val.csv")))) == 2  # the synthetic validation is unchanged
    meta = read_metadata(out / "frsnet_aa_tiny_step0000001.safetensors")
    assert set(meta["metrics"]["val_real"]["groups"]) == {"KITTI", "Middlebury half", "Middlebury 2001"}
    assert meta["val_real_data"]["pairs"] == ["kitti/a", "mb/art", "mb2001/map"]
    assert summary["val_real"]["n_pairs"] == 3
    # config checks; a bad manifest fails before training starts, naming the line
    with pytest.raises(ValueError, match="val_real.max_side"):
        load_config(ROOT / "configs" / "tiny_test.yaml", ["val_real.max_side=8"])
    with pytest.raises(ValueError, match="val_real.passes"):
        load_config(ROOT / "configs" / "tiny_test.yaml", ["val_real.passes=3"])
    (root / "INDEX.tsv").write_text(HEADER + "\nx\ty\n")
    with pytest.raises(ValueError, match=r"INDEX\.tsv:2: expected 9"):
        T.train(load_config(ROOT / "configs" / "tiny_test.yaml", [f"out_dir={tmp_path / 'bad'}",
                                                                  f"val_real.root={root}"]))


# ---------------------------------------------------------------- --max-disp picks the passes


def test_max_disp_hint_picks_one_pass_up_to_the_trained_range():
    from frsnet.api import ONE_PASS_MAX_DISP, passes_for_max_disp
    from frsnet.registry import DEFAULT_PASSES, create_model

    net = create_model("frsnet_aa_tiny")
    assert passes_for_max_disp(net, ONE_PASS_MAX_DISP) == 1 and passes_for_max_disp(net, 10.0) == 1
    assert passes_for_max_disp(net, ONE_PASS_MAX_DISP + 0.5) == DEFAULT_PASSES
    assert passes_for_max_disp(net, None) == DEFAULT_PASSES
    # far beyond: enough passes that the first sees at most 64 px (4 up to 512, 5 up to 1024, at most 8)
    for px, n in ((256.0, 3), (256.5, 4), (512.0, 4), (513.0, 5), (1024.0, 5), (1e6, 8)):
        assert passes_for_max_disp(net, px) == max(n, DEFAULT_PASSES), px
    assert passes_for_max_disp(torch.nn.Conv2d(3, 1, 1), 500.0) == 1  # cannot be seeded: always one
    for bad in (0.0, -3.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="max_disp"):
            passes_for_max_disp(net, bad)


def test_hinted_passes_routes_each_pair_by_its_expected_range(index_root):
    from frsnet.api import passes_for_max_disp
    from frsnet.eval.evaluate import HintedPasses, NetworkPredictor
    from frsnet.models.passes import ThreePass
    from frsnet.registry import create_model

    root, _ = index_root
    torch.manual_seed(0)
    model = create_model("frsnet_aa_tiny").eval()
    one, two = NetworkPredictor(model, "cpu", max_side=32), NetworkPredictor(ThreePass(model), "cpu", max_side=32)
    # full-resolution hint 100 px: 80 px at the prediction size (32 of 40 columns) -> the default three;
    # 70 px -> 56 px -> one pass (the hint is scaled with the image, like SGBM's range)
    hint = {"KITTI": 100.0, "ETH3D": 70.0}
    pred = HintedPasses(one, two, lambda item: hint.get(item["group"], 10.0),
                        lambda px: passes_for_max_disp(model, px))
    ds = IndexDataset(root)
    for i in range(len(ds)):
        item = ds[i]
        want = 3 if item["group"] == "KITTI" else 1
        out = pred(item)
        assert pred.last_passes == want, item["name"]
        np.testing.assert_array_equal(out, (two if want == 3 else one)(item))


def test_cli_max_disp_picks_passes_per_pair(index_root, tmp_path):
    from frsnet.registry import DEFAULT_PASSES

    root, _ = index_root
    common = ("--dataset", "index", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
              "--device", "cpu", "--max-side", "32")
    r = _cli(*common, "--max-disp", "gt", "-o", tmp_path / "gt")  # every GT here is <= 12 px: one pass
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(tmp_path / "gt" / "per_image.csv")))
    assert len(rows) == 5 and {row["passes"] for row in rows} == {"1"}
    s = json.loads((tmp_path / "gt" / "summary.json").read_text())
    assert str(s["passes"]).startswith("per pair")
    r = _cli(*common, "--max-disp", "200", "-o", tmp_path / "far")
    assert r.returncode == 0, r.stderr
    assert {row["passes"] for row in csv.DictReader(open(tmp_path / "far" / "per_image.csv"))} == {str(DEFAULT_PASSES)}
    r = _cli(*common, "--max-disp", "200", "--pass-factor", "3", "-o", tmp_path / "far3")  # three halve by 2 only
    assert r.returncode == 0, r.stderr
    assert {row["passes"] for row in csv.DictReader(open(tmp_path / "far3" / "per_image.csv"))} == {"2"}
    r = _cli(*common, "--max-disp", "200", "--passes", "1", "-o", tmp_path / "fixed")  # --passes wins
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "fixed" / "summary.json").read_text())["passes"] == 1


def test_cli_auto_passes_report_each_pairs_choice(index_root, tmp_path, monkeypatch):
    """``--passes auto`` writes the passes it chose per pair into per_image.csv: a
    network whose half-size pass answers 40 px (80 px full size) gets two, one answering 10 px one."""
    import frsnet.models.passes as P

    root, _ = index_root
    common = ("--dataset", "index", "--data-root", root, "--model", "frsnet_aa_tiny", "--weights", "none",
              "--device", "cpu", "--max-side", "32")
    monkeypatch.setattr(P, "passes_that_fit", lambda model, h, w, passes, factor=2.0: passes)  # 32 px: all passes
    for half_px, want in ((40.0, "2"), (10.0, "1")):
        monkeypatch.setattr(P.TwoPass, "seed", lambda self, left, right, v=half_px: torch.full(
            (left.shape[0], 1, *left.shape[-2:]), 2 * v))  # the up-sampled first pass, full-size px
        r = _cli(*common, "--passes", "auto", "-o", tmp_path / want)
        assert r.returncode == 0, r.stderr
        assert json.loads((tmp_path / want / "summary.json").read_text())["passes"] == "auto"
        rows = list(csv.DictReader(open(tmp_path / want / "per_image.csv")))
        assert len(rows) == 5 and {row["passes"] for row in rows} == {want}
