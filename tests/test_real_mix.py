"""``data.real``: windows of real pairs with ground truth mixed into the synthetic stream
(frsnet/data/mix.py), the resize that makes them (``RandomScale``) and scripts/fetch_stereo.py."""
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from torch.utils.data import Dataset

from frsnet.data.mix import RealMix, real_pairs
from frsnet.data.transforms import RandomScale
from frsnet.io.pfm import write_pfm
from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.data import build_data
from reference_helpers import load_script

TINY = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"


def _smooth_pair(h=60, w=90, shift=8.0, seed=0):
    """A low-frequency left view and its right view shifted by ``shift`` px (a fronto-parallel plane):
    ``R(x) = L(x + shift)`` up to sampling, so the disparity is ``shift`` everywhere (no border holes
    inside the valid part)."""
    g = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    waves = g.uniform([0.05, 0.03, 0], [0.2, 0.15, 6], (4, 3))  # (x frequency, y frequency, phase) rad
    f = lambda x: sum(np.sin(a * x + b * ys + c) for a, b, c in waves)  # noqa: E731
    left = np.stack([f(xs) + k for k in range(3)], -1)
    right = np.stack([f(xs + shift) + k for k in range(3)], -1)
    lo, hi = min(left.min(), right.min()), max(left.max(), right.max())
    left, right = (left - lo) / (hi - lo), (right - lo) / (hi - lo)
    disp = np.full((h, w), shift, np.float32)
    valid = np.ones((h, w), bool)
    valid[:, : int(np.ceil(shift))] = False  # no match left of the shift
    return left.astype(np.float32), right.astype(np.float32), disp, valid


def _item(left, right, disp, valid, name="pair"):
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))  # noqa: E731
    return {"left": t(left), "right": t(right), "disp": torch.from_numpy(disp * valid)[None],
            "valid": torch.from_numpy(valid)[None], "name": name,
            "calib": {"cx": 40.0, "cy": 30.0, "focal": 100.0, "doffs": 2.0}}


def _write_middlebury(root: Path, scene: str, seed: int = 0, shift: float = 8.0) -> Path:
    left, right, disp, valid = _smooth_pair(seed=seed, shift=shift)
    sd = root / scene
    sd.mkdir(parents=True)
    Image.fromarray((left * 255).round().astype(np.uint8)).save(sd / "im0.png")
    Image.fromarray((right * 255).round().astype(np.uint8)).save(sd / "im1.png")
    write_pfm(sd / "disp0.pfm", np.where(valid, disp, np.inf).astype(np.float32))
    return root


def test_resize_maps_by_nearest_neighbour_and_scales_disparity_against_a_loop_reference():
    g = torch.Generator().manual_seed(1)
    h, w = 13, 21
    disp = torch.rand(1, h, w, generator=g) * 30
    valid = torch.rand(1, h, w, generator=g) > 0.4
    item = {"left": torch.rand(3, h, w, generator=g), "right": torch.rand(3, h, w, generator=g),
            "disp": disp * valid, "valid": valid, "name": "x"}
    for s in (0.37, 0.5, 1.6):
        out = RandomScale.resize(item, s)
        oh, ow = round(s * h), round(s * w)
        assert out["left"].shape == (3, oh, ow) and out["valid"].dtype == torch.bool
        assert 0 <= float(out["left"].min()) and float(out["right"].max()) <= 1
        sx = ow / w
        for y in range(oh):  # explicit loops: the nearest source pixel, floor(dst * src / dst_size)
            for x in range(ow):
                sy_, sx_ = min(int(y * h / oh), h - 1), min(int(x * w / ow), w - 1)
                assert bool(out["valid"][0, y, x]) == bool(valid[0, sy_, sx_])
                assert float(out["disp"][0, y, x]) == pytest.approx(float(item["disp"][0, sy_, sx_]) * sx, rel=1e-6)


def test_resize_keeps_the_geometry_of_a_pair():
    """A plane at 8 px resized by 0.5 is a plane at 4 px: the right view warped by the new disparity
    matches the left one about as well as at full size, far better than unwarped."""
    left, right, disp, valid = _smooth_pair(h=80, w=120, shift=8.0)
    out = RandomScale.resize(_item(left, right, disp, valid), 0.5)
    assert float(out["disp"][out["valid"]].mean()) == pytest.approx(4.0)
    L, R, d = out["left"], out["right"], out["disp"][0]
    H, W = d.shape
    xs = torch.arange(W).float()[None].expand(H, W) - d
    x0 = xs.floor().long().clamp(0, W - 2)
    a = (xs - x0.float()).clamp(0, 1)
    rows = torch.arange(H)[:, None].expand(H, W)
    warped = R[:, rows, x0] * (1 - a) + R[:, rows, x0 + 1] * a
    m = out["valid"][0].clone()
    m[:, :2] = False
    m[:, -2:] = False
    err_warped = float((L - warped).abs().mean(0)[m].mean())
    err_plain = float((L - R).abs().mean(0)[m].mean())
    assert err_warped < 0.02 and err_warped < err_plain / 5


def test_resize_scales_the_calibration():
    left, right, disp, valid = _smooth_pair()
    out = RandomScale.resize(_item(left, right, disp, valid), 0.5)
    assert out["calib"] == {"cx": 20.0, "cy": 15.0, "focal": 50.0, "doffs": 1.0}
    with pytest.raises(ValueError, match="scale"):
        RandomScale((0.6, 0.3))


class _Base(Dataset):
    """A stand-in synthetic stream: item ``i`` is all ``i``; ``epoch`` like ``Augmented``'s."""

    def __init__(self, n=40, size=(16, 24)):
        self.n, self.size, self.epoch = n, size, 0

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        h, w = self.size
        return {"left": torch.full((3, h, w), i / 100), "right": torch.full((3, h, w), i / 100),
                "disp": torch.zeros(1, h, w), "valid": torch.ones(1, h, w, dtype=torch.bool), "name": f"base/{i}"}


class _Real(Dataset):
    def __init__(self, k=2):
        self.items = [_item(*_smooth_pair(seed=j, shift=8.0 + 4 * j), name=f"r{j}") for j in range(k)]

    def __len__(self):
        return len(self.items)

    def __getitem__(self, j):
        return self.items[j]


def test_mix_replaces_a_seeded_fraction_and_is_a_function_of_seed_epoch_index():
    base, real = _Base(n=400), _Real()
    mix = RealMix(base, real, prob=0.25, size=(16, 24), seed=3)
    flags = [mix.is_real(i) for i in range(400)]
    assert 0.17 < np.mean(flags) < 0.33
    for i in range(12):
        a, b = mix[i], mix[i]
        assert a["name"] == b["name"] and torch.equal(a["left"], b["left"]) and torch.equal(a["disp"], b["disp"])
        if not flags[i]:
            assert a["name"] == f"base/{i}"
        else:
            assert a["name"].startswith("real/r") and a["left"].shape == (3, 16, 24)
    mix.epoch = 1
    assert base.epoch == 1  # the base follows the epoch
    assert [mix.is_real(i) for i in range(400)] != flags
    other = RealMix(base, real, prob=0.25, size=(16, 24), seed=4)
    assert [other.is_real(i) for i in range(400)] != flags
    assert all(not RealMix(base, real, 0.0, (16, 24)).is_real(i) for i in range(50))
    assert all(RealMix(base, real, 1.0, (16, 24)).is_real(i) for i in range(50))


def test_mix_windows_are_scaled_cropped_and_capped():
    real = _Real()
    mix = RealMix(_Base(n=60), real, prob=1.0, size=(16, 24), scale=(0.4, 0.8), max_disp=5.0, seed=0, jitter=False)
    names = set()
    for i in range(60):
        it = mix[i]
        assert it["left"].shape == it["right"].shape == (3, 16, 24) and it["valid"].shape == (1, 16, 24)
        assert it["valid"].float().mean() >= 0.3
        d = it["disp"][it["valid"]]
        assert float(d.max()) <= 5.0 + 1e-4  # the cap: shift 12 px * s <= 5 px
        assert (it["disp"][~it["valid"]] == 0).all()
        s = float(it["name"].rsplit("@", 1)[1])
        assert 0.4 - 1e-3 <= s <= 0.8 + 1e-3
        names.add(it["name"].split("@")[0])
    assert names == {"real/r0", "real/r1"}  # both pairs drawn
    with pytest.raises(ValueError, match="prob"):
        RealMix(_Base(), real, prob=1.5, size=(16, 24))


def test_mix_top_gives_pairs_of_any_size_one_disparity_range_and_windows_are_never_padded():
    real = _Real()  # two 60x90 planes at 8 and 12 px
    mix = RealMix(_Base(n=40), real, prob=1.0, size=(16, 24), top=(4.0, 6.0), seed=1, jitter=False)
    for i in range(40):
        it = mix[i]
        d = it["disp"][it["valid"]]
        assert 4.0 - 0.1 <= float(d.max()) <= 6.0 + 0.1  # rounding of the width: within 1/90 relative
    # a factor too small to cover the window is raised until the resized pair covers it
    mix = RealMix(_Base(n=10), real, prob=1.0, size=(50, 80), scale=(0.3, 0.3), seed=1, jitter=False)
    for i in range(10):
        it = mix[i]
        assert float(it["name"].rsplit("@", 1)[1]) >= max(50 / 60, 80 / 90) - 1e-3
        assert it["left"].shape == (3, 50, 80)
    with pytest.raises(ValueError, match="top"):
        RealMix(_Base(), real, prob=0.5, size=(16, 24), top=(6.0, 4.0))


def test_build_data_mixes_real_folders_and_refuses_bad_sections(tmp_path, monkeypatch):
    root = _write_middlebury(tmp_path / "stereo", "a")
    _write_middlebury(root, "b", seed=1, shift=10.0)
    d = {"name": "synthetic", "size": [32, 48], "mode": "layers", "length": 30, "seed": 1, "max_disp": [4, 12],
         "real": {"sources": [str(root)], "prob": 0.5, "scale": [0.3, 0.9]}}
    ds = build_data(d)
    assert isinstance(ds, RealMix) and len(ds) == 30 and len(ds.real) == 2 and ds.max_disp == 12
    items = [ds[i] for i in range(30)]
    reals = [it for it in items if it["name"].startswith("real/")]
    assert reals and len(reals) < 30
    assert all(it["left"].shape == (3, 32, 48) for it in items)
    assert build_data({**d, "real": None}).__class__.__name__ == "SyntheticStereoDataset"
    assert not isinstance(build_data(d, train=False), RealMix)  # never in validation
    with pytest.raises(ValueError, match="unknown keys"):
        build_data({**d, "real": {"prob": 0.2, "probability": 0.3}})
    with pytest.raises(ValueError, match="not both"):
        build_data({**d, "real": {"prob": 0.2, "scale": [0.5, 1], "top": [4, 12]}})
    assert build_data({**d, "real": {"sources": [str(root)], "prob": 0.2, "top": [4, 12]}}).top == (4.0, 12.0)
    monkeypatch.setenv("FRSNET_STEREO_DIR", str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="fetch_stereo"):
        real_pairs(["auto"])
    monkeypatch.setenv("FRSNET_STEREO_DIR", str(root))
    assert len(real_pairs("auto")) == 2
    monkeypatch.setenv("FRSNET_PSEUDO_DIR", str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="pseudo_stereo"):
        real_pairs(["pseudo"])
    monkeypatch.setenv("FRSNET_PSEUDO_DIR", str(root))
    assert len(real_pairs(["auto", "pseudo"])) == 4
    monkeypatch.setenv("FRSNET_TEACHER_DIR", str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="teacher_stereo"):
        real_pairs(["teacher"])
    monkeypatch.setenv("FRSNET_TEACHER_DIR", str(root))
    assert len(real_pairs(["auto", "teacher"])) == 4


def test_trainer_trains_on_the_mix_and_a_resume_sees_the_same_batches(tmp_path, monkeypatch):
    root = _write_middlebury(tmp_path / "stereo", "a", shift=6.0)
    seen, original = [], T.collate

    def recording(items):
        batch = original(items)
        seen.append((tuple(batch["name"]), float(batch["left"].sum())))
        return batch

    monkeypatch.setattr(T, "collate", recording)
    args = [f"data.real={{sources: [{root}], prob: 0.5, scale: [0.5, 0.9]}}", "train.num_workers=0",
            "train.checkpoint_every=2", "val.name=null", "resume=auto"]
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'one'}", "train.steps=4", *args]))
    straight = list(seen)
    assert len(straight) == 4 and any(n.startswith("real/") for names, _ in straight for n in names)
    seen.clear()
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'two'}", "train.steps=2", *args]))
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'two'}", "train.steps=4", *args]))
    assert seen == straight


def test_fetch_stereo_photo_error_finds_the_right_units():
    mod = load_script("fetch_stereo")
    left, right, disp, valid = _smooth_pair(h=40, w=80, shift=6.0)
    l8, r8 = (left * 255).astype(np.uint8), (right * 255).astype(np.uint8)
    d = np.where(valid, disp, np.inf).astype(np.float32)
    right_units = mod.photo_error(l8, r8, d)
    unwarped = np.where(valid, 0, np.inf).astype(np.float32)
    assert right_units < 0.2 * mod.photo_error(l8, r8, d * 2) and right_units < 0.2 * mod.photo_error(l8, r8, unwarped)


def test_pseudo_stereo_keeps_confident_pixels_matched_inside_the_content():
    """scripts/pseudo_stereo.py's masks against explicit loops on random maps."""
    mod = load_script("pseudo_stereo")
    g = np.random.default_rng(3)
    h, w = 17, 29
    rect = [0.0, 0.1, 0.8, 1.0]
    content = mod.content_mask((h, w), rect)
    for y in range(h):
        for x in range(w):
            assert content[y, x] == (np.ceil(0.1 * h) <= y < np.floor(1.0 * h) and x < np.floor(0.8 * w))
    disp = g.uniform(-2, 12, (h, w)).astype(np.float32)
    disp[0, 0] = np.inf
    conf = g.uniform(0, 1, (h, w)).astype(np.float32)
    keep = mod.keep_mask(disp, conf, content, 0.4)
    for y in range(h):
        for x in range(w):
            d = disp[y, x]
            ok = np.isfinite(d) and d > 0 and conf[y, x] >= 0.4 and content[y, x]
            ok = ok and x - d >= 0 and content[y, min(int(np.round(x - d)), w - 1)]
            assert keep[y, x] == ok, (y, x)
    assert 0 < keep.mean() < 1


def test_teacher_stereo_keeps_labelled_pixels_that_match_inside_the_view():
    """scripts/teacher_stereo.py's mask against an explicit loop on random views and labels."""
    mod = load_script("teacher_stereo")
    g = np.random.default_rng(5)
    h, w = 13, 31
    left, right = (g.integers(0, 256, (h, w, 3)).astype(np.uint8) for _ in range(2))
    disp = g.uniform(-3, 20, (h, w)).astype(np.float32)
    disp[1, 2], disp[3, 4] = np.nan, np.inf
    keep = mod.keep_mask(left, right, disp, 40.0)
    for y in range(h):
        for x in range(w):
            d = float(disp[y, x])
            ok = np.isfinite(d) and d > 0 and x - d >= 0
            if ok:
                xr = min(int(np.round(x - d)), w - 1)
                ok = abs(left[y, x].astype(float).mean() - right[y, xr].astype(float).mean()) <= 40.0
            assert keep[y, x] == ok, (y, x)
    assert 0 < keep.mean() < 1


def test_saved_pairs_read_back_and_the_bundle_names_the_teacher(tmp_path, monkeypatch):
    """fetch_stereo's writers give a folder real_pairs reads (inf = unknown) and a manifest that
    bundle_weights records, the teacher column included."""
    fetch, bundle = load_script("fetch_stereo"), load_script("bundle_weights")
    left, right, disp, valid = _smooth_pair(h=30, w=50, shift=5.0)
    l8, r8 = ((v * 255).round().astype(np.uint8) for v in (left, right))
    gt = np.where(valid, disp, np.inf).astype(np.float32)
    fetch.save_pair(tmp_path / "p" / "oakd_x", l8, r8, gt)
    fetch.write_manifest(tmp_path / "p", ["scene", "package", "version", "teacher"],
                         [("oakd_x", "stereodemo", "0.7", "w.safetensors sha256:abc")])
    item = real_pairs([str(tmp_path / "p")])[0]
    assert torch.equal(item["valid"][0], torch.from_numpy(valid))
    assert torch.allclose(item["disp"][0][item["valid"][0]], torch.tensor(5.0))
    assert np.array_equal((item["left"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8), l8)
    monkeypatch.setenv("FRSNET_PSEUDO_DIR", str(tmp_path / "p"))
    rec = bundle._real_sources({"data": {"real": {"sources": ["pseudo"], "prob": 0.3}}})
    assert rec["real_pairs"] == [{"scene": "oakd_x", "package": "stereodemo", "version": "0.7",
                                  "teacher": "w.safetensors sha256:abc"}]
    assert rec["real_pairs_mix"] == {"prob": 0.3}
