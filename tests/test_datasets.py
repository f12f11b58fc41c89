"""Each dataset class on a tiny fixture folder written here in the real file formats."""
import json

import numpy as np
import pytest
import torch
from PIL import Image

from frsnet.data.datasets import (FolderDataset, KITTIDataset, MiddleburyDataset, MotorcycleDataset,
                                  SceneFlowDataset, build_dataset, parse_middlebury_calib)
from frsnet.io.pfm import write_pfm

H, W = 6, 10


def _rgb(path, seed):
    path.parent.mkdir(parents=True, exist_ok=True)
    a = np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)
    Image.fromarray(a).save(path)
    return a


def _disp(seed, lo=1.0, hi=50.0):
    return np.random.default_rng(seed).uniform(lo, hi, (H, W)).astype(np.float32)


def _png16(path, d):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.round(d * 256).astype(np.uint16)).save(path)


def _pfm(path, d):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_pfm(path, d)


def _check_item(item):
    assert item["left"].shape == (3, H, W) and item["left"].dtype == torch.float32
    assert item["right"].shape == (3, H, W)
    assert item["disp"].shape == (1, H, W) and item["disp"].dtype == torch.float32
    assert item["valid"].shape == (1, H, W) and item["valid"].dtype == torch.bool
    assert 0 <= item["left"].min() and item["left"].max() <= 1
    assert (item["disp"][~item["valid"]] == 0).all()
    assert isinstance(item["name"], str)


def test_sceneflow(tmp_path):
    truth = {}
    for sub, rel in (("FlyingThings3D", "TRAIN/A/0000"), ("FlyingThings3D", "TEST/B/0001"),
                     ("Driving", "35mm_focallength/scene_forwards/fast"), ("Monkaa", "a_rain_of_stones_x2")):
        for frame in ("0006", "0007"):
            for p in ("cleanpass", "finalpass"):
                _rgb(tmp_path / sub / f"frames_{p}" / rel / "left" / f"{frame}.png", 1)
                _rgb(tmp_path / sub / f"frames_{p}" / rel / "right" / f"{frame}.png", 2)
            d = _disp(hash((sub, rel, frame)) % 1000)
            _pfm(tmp_path / sub / "disparity" / rel / "left" / f"{frame}.pfm", d)
            truth[(sub, rel, frame)] = d
    tr = SceneFlowDataset(tmp_path, split="train")
    assert len(tr) == 6  # FT3D TRAIN + Driving + Monkaa, 2 frames each
    te = build_dataset("sceneflow", tmp_path, split="test", pass_="finalpass")
    assert len(te) == 2 and all("finalpass" in s[0] for s in te.samples)
    item = te[0]
    _check_item(item)
    np.testing.assert_allclose(item["disp"][0].numpy(), truth[("FlyingThings3D", "TEST/B/0001", "0006")])
    assert item["valid"].all()
    assert len(SceneFlowDataset(tmp_path / "Monkaa")) == 2  # a subset folder as root
    assert len(SceneFlowDataset(tmp_path, subsets=["driving"])) == 2


def test_sceneflow_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope")):
        SceneFlowDataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="empty"):
        SceneFlowDataset(tmp_path / "empty")
    with pytest.raises(ValueError, match="split"):
        SceneFlowDataset(tmp_path / "empty", split="bogus")


@pytest.mark.parametrize("year", [2012, 2015])
def test_kitti(tmp_path, year):
    lname, rname, occ, noc = KITTIDataset.LAYOUT[year]
    truth = {}
    for i in range(6):
        for sub in ("training", "testing"):
            _rgb(tmp_path / sub / lname / f"{i:06d}_10.png", i)
            _rgb(tmp_path / sub / rname / f"{i:06d}_10.png", i + 100)
            _rgb(tmp_path / sub / lname / f"{i:06d}_11.png", i)  # flow frame: must be ignored
        d = np.round(_disp(i) * 256) / 256
        d[0, :3] = 0  # no ground truth
        dn = d.copy()
        dn[1, :4] = 0  # occluded: absent from the noc map
        _png16(tmp_path / "training" / occ / f"{i:06d}_10.png", d)
        _png16(tmp_path / "training" / noc / f"{i:06d}_10.png", dn)
        truth[i] = (d, dn)
    ds = build_dataset(f"kitti{year}", tmp_path)
    assert len(ds) == 6
    item = ds[2]
    _check_item(item)
    d, dn = truth[2]
    np.testing.assert_allclose(item["disp"][0].numpy(), d, atol=1e-6)
    assert torch.equal(item["valid"][0], torch.from_numpy(d > 0))
    np.testing.assert_allclose(item["disp_noc"][0].numpy(), dn, atol=1e-6)
    assert torch.equal(item["valid_noc"][0], torch.from_numpy(dn > 0))
    assert len(KITTIDataset(tmp_path, year, split="val")) == 2  # frames 0 and 5
    assert len(KITTIDataset(tmp_path, year, split="train")) == 4
    te = KITTIDataset(tmp_path, year, split="test")
    assert len(te) == 6 and not te[0]["valid"].any()
    assert len(KITTIDataset(tmp_path / "training", year)) == 6  # the training folder as root
    other = 2012 if year == 2015 else 2015
    with pytest.raises(FileNotFoundError, match=KITTIDataset.LAYOUT[other][0]):
        KITTIDataset(tmp_path, other)  # the other year's layout is absent


CALIB = """cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]
cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]
doffs=131.111
baseline=193.001
width=2964
height=1988
ndisp=280
isint=0
vmin=31
vmax=257
"""


def test_middlebury(tmp_path):
    for scene in ("Adirondack-perfect", "Jadeplant-perfect"):
        _rgb(tmp_path / scene / "im0.png", 1)
        _rgb(tmp_path / scene / "im1.png", 2)
        d = _disp(3)
        d[2, 2] = np.inf
        _pfm(tmp_path / scene / "disp0.pfm", d)
        (tmp_path / scene / "calib.txt").write_text(CALIB)
    _rgb(tmp_path / "testF" / "Australia" / "im0.png", 1)  # MiddEval3-style test scene, no GT
    _rgb(tmp_path / "testF" / "Australia" / "im1.png", 2)
    ds = build_dataset("middlebury", tmp_path)
    assert len(ds) == 3
    item = ds[0]
    _check_item(item)
    assert not item["valid"][0, 2, 2] and item["disp"][0, 2, 2] == 0 and item["valid"].sum() == H * W - 1
    c = item["calib"]
    assert c["focal"] == 3997.684 and c["cx"] == 1176.728 and c["cy"] == 1011.728
    assert c["doffs"] == 131.111 and c["baseline"] == 193.001 and c["ndisp"] == 280
    assert len(MiddleburyDataset(tmp_path, split="train")) == 2
    te = MiddleburyDataset(tmp_path, split="test")
    assert len(te) == 1 and not te[0]["valid"].any()
    (tmp_path / "bad.txt").write_text("cam0=[1 2 3]\n")
    with pytest.raises(ValueError, match="cam0"):
        parse_middlebury_calib(tmp_path / "bad.txt")
    (tmp_path / "x").mkdir()
    with pytest.raises(FileNotFoundError, match="im0.png"):
        MiddleburyDataset(tmp_path / "x")


def test_folder(tmp_path):
    for i in range(3):
        _rgb(tmp_path / "L" / f"{i}.png", i)
        _rgb(tmp_path / "R" / f"{i}.png", i + 10)
        _png16(tmp_path / "D" / f"{i}.png", np.round(_disp(i) * 256) / 256)
    ds = FolderDataset(tmp_path, "L/*.png", "R/*.png", "D/*.png")
    assert len(ds) == 3 and ds[1]["name"] == "L/1"
    _check_item(ds[1])
    nogt = FolderDataset(tmp_path, "L/*.png", "R/*.png")
    assert not nogt[0]["valid"].any()
    _rgb(tmp_path / "R" / "3.png", 3)
    with pytest.raises(ValueError, match="3 left files"):
        FolderDataset(tmp_path, "L/*.png", "R/*.png")
    with pytest.raises(FileNotFoundError, match="nothing"):
        FolderDataset(tmp_path, "nothing/*.png", "R/*.png")


def test_motorcycle():
    pytest.importorskip("skimage")
    ds = build_dataset("motorcycle")
    item = ds[0]
    assert item["left"].shape == (3, 500, 741) and item["disp"].shape == (1, 500, 741)
    assert 0.5 < item["valid"].float().mean() < 1.0
    assert item["disp"][item["valid"]].min() > 0 and (item["disp"][~item["valid"]] == 0).all()
    assert item["calib"]["focal"] == 994.978 and item["calib"]["baseline"] == 193.001


def test_build_dataset_unknown_and_synthetic():
    with pytest.raises(ValueError, match="unknown dataset"):
        build_dataset("imagenet", "/tmp")
    ds = build_dataset("synthetic", None, size=(16, 32), length=2, seed=0)
    val = build_dataset("synthetic", None, split="val", size=(16, 32), length=2)
    assert len(ds) == 2 and not torch.equal(ds[0]["left"], val[0]["left"])


def test_synth_cli_round_trip_through_folder_dataset(tmp_path):
    from frsnet.cli import synth
    from frsnet.data.synthetic import SyntheticStereoDataset

    import argparse

    parser = argparse.ArgumentParser()
    synth.add_parser(parser.add_subparsers())
    out = tmp_path / "syn"
    args = parser.parse_args(["synth", str(out), "--count", "2", "--seed", "5", "--height", "16",
                              "--width", "32", "--mode", "layers"])
    assert args.func(args) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["count"] == 2 and meta["seed"] == 5
    back = FolderDataset(out, "left/*.png", "right/*.png", "disp/*.pfm")
    png = FolderDataset(out, "left/*.png", "right/*.png", "disp_png/*.png")
    ref = SyntheticStereoDataset((16, 32), length=2, seed=5, mode="layers")
    assert len(back) == 2
    for i in range(2):
        a, r = back[i], ref[i]
        assert torch.equal(a["disp"], r["disp"])  # PFM is lossless
        assert (a["left"] - r["left"]).abs().max() <= 0.5 / 255 + 1e-6  # 8-bit quantisation only
        assert (a["right"] - r["right"]).abs().max() <= 0.5 / 255 + 1e-6
        p = png[i]
        assert (p["disp"] - r["disp"])[p["valid"]].abs().max() <= 0.5 / 256 + 1e-6
    bad = parser.parse_args(["synth", str(out), "--count", "0"])
    assert bad.func(bad) == 2
