"""Video: synthetic panning sequences with exact ground truth, and frames seeded by the previous one."""
import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

from frsnet.data.synthetic.dataset import generate
from frsnet.data.synthetic.sequence import aligned_previous, pan_sequence, temporal_inconsistency
from frsnet.models.sequence import SequencePredictor


def _big(seed=0, h=72, w=140):
    return generate(np.random.default_rng(seed), h, w, "layers", 20.0)


def test_pan_frames_are_exact_pairs_moved_by_the_step():
    big = _big()
    frames = pan_sequence(big, 4, (64, 100), (2, 9))
    assert len(frames) == 4 and frames[0].left.shape == (64, 100, 3)
    for t in range(1, 4):
        prev, cur = frames[t - 1], frames[t]
        moved, seen = aligned_previous(prev.disp, (2, 9))
        assert seen.sum() == (64 - 2) * (100 - 9)
        np.testing.assert_array_equal(moved[seen], cur.disp[seen])  # static scene, known motion
        img, _ = aligned_previous(prev.left[..., 0], (2, 9))
        np.testing.assert_array_equal(img[seen], cur.left[..., 0][seen])
        assert temporal_inconsistency(prev.disp, cur.disp, (2, 9)) == 0.0
    # a frame's own stereo geometry is the rendered pair's: the right view at x - d shows the left pixel
    f = frames[2]
    y, x = 30, 60
    d = f.disp[y, x]
    if f.noc[y, x] and float(d).is_integer():
        np.testing.assert_allclose(f.right[y, x - int(d)], f.left[y, x], atol=1e-6)
    with pytest.raises(ValueError, match="leaves the"):
        pan_sequence(big, 10, (64, 100), (2, 9))


def test_temporal_inconsistency_against_loops():
    rng = np.random.default_rng(1)
    a, b = rng.random((6, 9)), rng.random((6, 9))
    dy, dx = 1, -2
    total, n = 0.0, 0
    for v in range(6):
        for u in range(9):
            if 0 <= v + dy < 6 and 0 <= u + dx < 9:
                total += abs(b[v, u] - a[v + dy, u + dx])
                n += 1
    assert temporal_inconsistency(a, b, (dy, dx)) == pytest.approx(total / n)


class Oracle(nn.Module):
    """An FRSNet stand-in that knows each frame's ground truth (by its left image); records seeding."""

    scales = (24, 12, 6, 3)

    def __init__(self, frames):
        super().__init__()
        self.table = {self.key(torch.from_numpy(f.left[0, :16, 0])): torch.from_numpy(f.disp)[None, None]
                      for f in frames}
        self.seeded = []

    @staticmethod
    def key(row):
        return tuple(round(float(v), 4) for v in row)

    def reach(self, init_scale=None):
        return (-100.0, 100.0)

    def forward(self, left, right, init_disp=None, init_scale=None):
        self.seeded.append(init_disp is not None)
        return self.table[self.key(left[0, 0, 0, :16])].clone()


def _t(img):
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]


def test_frames_are_seeded_until_a_scene_change():
    a = pan_sequence(_big(0), 3, (64, 100), (0, 4))
    b = pan_sequence(_big(5), 2, (64, 100), (0, 4))
    frames = a + b  # a cut between frame 2 and frame 3
    oracle = Oracle(frames)
    seq = SequencePredictor(oracle, seed=True)
    flags = []
    for f in frames:
        d = seq(_t(f.left), _t(f.right))
        assert d.shape == (1, 1, 64, 100)
        flags.append(seq.last_seeded)
    assert flags == [False, True, True, False, True]
    assert oracle.seeded == flags
    seq.reset()
    seq(_t(frames[1].left), _t(frames[1].right))
    assert not seq.last_seeded
    with pytest.raises(ValueError, match="min_similarity"):
        SequencePredictor(oracle, min_similarity=-1)
    with pytest.raises(ValueError, match="FRSNet"):
        SequencePredictor(nn.Identity())


def test_cli_sequence_writes_one_output_per_frame_in_order(tmp_path, capsys):
    from frsnet.cli.main import main

    frames = pan_sequence(_big(2, h=48, w=120), 4, (48, 96), (0, 6))
    (tmp_path / "L").mkdir(), (tmp_path / "R").mkdir()
    for i, f in enumerate(frames):
        Image.fromarray((f.left * 255).round().astype(np.uint8)).save(tmp_path / "L" / f"{i:04d}.png")
        Image.fromarray((f.right * 255).round().astype(np.uint8)).save(tmp_path / "R" / f"{i:04d}.png")
    out = tmp_path / "out"
    rc = main(["predict", str(tmp_path / "L"), str(tmp_path / "R"), "-o", str(out), "--sequence",
               "--model", "frsnet_aa_tiny", "--weights", "none", "--device", "cpu"])
    so = capsys.readouterr().out
    assert rc == 0
    assert sorted(p.name for p in out.glob("*_disp.pfm")) == [f"{i:04d}_disp.pfm" for i in range(4)]
    assert "3 of 4 frames filtered with the previous one" in so
    rc = main(["predict", str(tmp_path / "L"), str(tmp_path / "R"), "-o", str(tmp_path / "s"), "--sequence",
               "--sequence-seed", "--model", "frsnet_aa_tiny", "--weights", "none", "--device", "cpu"])
    assert rc == 0 and "3 of 4 frames seeded by the previous one" in capsys.readouterr().out
    assert len(list((tmp_path / "s").glob("*_disp.pfm"))) == 4
    rc = main(["predict", str(tmp_path / "L"), str(tmp_path / "R"), "-o", str(tmp_path / "y"), "--no-temporal-filter"])
    assert rc == 2 and "need --sequence" in capsys.readouterr().err
    rc = main(["predict", str(tmp_path / "L"), str(tmp_path / "R"), "-o", str(tmp_path / "x"), "--sequence",
               "--seed", "sgbm"])
    assert rc == 2 and "--sequence seeds every frame" in capsys.readouterr().err


def test_frame_similarity_against_loops():
    from frsnet.models.sequence import frame_similarity

    a, b = torch.rand(1, 3, 32, 48), torch.rand(1, 3, 32, 48)
    ga = a.mean(1)[0].reshape(4, 8, 6, 8).mean(dim=(1, 3)).flatten().tolist()  # grey, 8x8 area means
    gb = b.mean(1)[0].reshape(4, 8, 6, 8).mean(dim=(1, 3)).flatten().tolist()
    ma, mb = sum(ga) / len(ga), sum(gb) / len(gb)
    num = sum((x - ma) * (y - mb) for x, y in zip(ga, gb))
    den = (sum((x - ma) ** 2 for x in ga) * sum((y - mb) ** 2 for y in gb)) ** 0.5
    assert frame_similarity(a, b) == pytest.approx(num / den, abs=1e-5)
    assert frame_similarity(a, a) == pytest.approx(1.0, abs=1e-6)
    assert frame_similarity(a, 1 - a) == pytest.approx(-1.0, abs=1e-6)
    assert frame_similarity(torch.zeros(1, 3, 16, 16), a[..., :16, :16]) == 0.0


def test_shifted_layer_renders_the_layer_moved():
    from frsnet.data.synthetic.scenes import _SCENES, render_layers
    from frsnet.data.synthetic.sequence import shifted_layer

    layers = _SCENES["random"](np.random.default_rng(2), 60, 90, 20.0, [])
    moved = [shifted_layer(layer, 3.0, 2.0, 0.0) for layer in layers]
    for view in ("left", "right"):
        a, da, _ = render_layers(layers, 60, 90, view)
        b, db, _ = render_layers(moved, 60, 90, view)
        np.testing.assert_allclose(b[2:, 3:], a[:-2, :-3], atol=1e-4)  # b[v, u] = a[v - 2, u - 3]
        np.testing.assert_allclose(db[2:, 3:], da[:-2, :-3], atol=1e-4)
    up = [shifted_layer(layer, 0.0, 0.0, 1.5) for layer in layers]  # moved in depth: every disparity + 1.5
    _, du, _ = render_layers(up, 60, 90, "left")
    _, d0, _ = render_layers(layers, 60, 90, "left")
    np.testing.assert_allclose(du, d0 + 1.5, atol=1e-4)


def test_layer_sequence_static_layers_follow_the_pan_and_movers_move():
    from frsnet.data.synthetic.sequence import layer_sequence

    step = (1, 5)
    frames = layer_sequence(np.random.default_rng(3), 4, (64, 100), step, 30.0, moving=2, speed=3.0,
                            photometric_noise=False)
    assert len(frames) == 4 and frames[0].sample.left.shape == (64, 100, 3)
    moved_any = False
    for t in range(1, 4):
        prev, cur = frames[t - 1], frames[t]
        d_prev, seen = aligned_previous(prev.sample.disp, step)
        s_prev, _ = aligned_previous(prev.static.astype(np.float32), step)
        static = seen & cur.static & (s_prev > 0.5)
        assert 0.5 < static.mean() < 1.0
        np.testing.assert_allclose(d_prev[static], cur.sample.disp[static], atol=1e-4)  # the pan alone
        img, _ = aligned_previous(prev.sample.left[..., 0], step)
        np.testing.assert_allclose(img[static], cur.sample.left[..., 0][static], atol=1e-4)
        moved_any |= bool((np.abs(d_prev - cur.sample.disp)[seen & ~static] > 0.01).any())
        f = cur.sample  # every frame an exact stereo pair: the right view at x - d shows the left pixel
        vs, us = np.nonzero(f.noc & (np.abs(f.disp - np.round(f.disp)) < 1e-4))
        for v, u in list(zip(vs, us))[::97][:20]:
            d = int(round(float(f.disp[v, u])))
            if u - d >= 0:
                np.testing.assert_allclose(f.right[v, u - d], f.left[v, u], atol=1e-3)
    assert moved_any
    with pytest.raises(ValueError, match="scene"):
        layer_sequence(np.random.default_rng(0), 2, (32, 32), (0, 1), 10.0, scene="nope")
    noisy = layer_sequence(np.random.default_rng(3), 2, (64, 100), step, 30.0, moving=2, speed=3.0)
    # one camera: the same gains in every frame, so the static pixels differ only by the sensor noise
    a, seen = aligned_previous(noisy[0].sample.left[..., 0], step)
    s_prev, _ = aligned_previous(noisy[0].static.astype(np.float32), step)
    m = seen & noisy[1].static & (s_prev > 0.5)
    assert abs(float((a - noisy[1].sample.left[..., 0])[m].mean())) < 0.01


def test_sequence_filter_and_unseeded_frames():
    frames = pan_sequence(_big(0), 4, (64, 100), (1, 4))
    oracle = Oracle(frames)
    seq = SequencePredictor(oracle, seed=True)  # the filter is on by default: the ground truth stays what it is
    for f in frames:
        d = seq(_t(f.left), _t(f.right))
        np.testing.assert_allclose(d[0, 0].numpy(), f.disp, atol=1e-4)
    assert seq.last_shift == pytest.approx((1.0, 4.0), abs=0.05) and seq.last_filtered > 0.5
    oracle.seeded.clear()
    plain = SequencePredictor(oracle, seed=False, temporal=False)
    for f in frames:
        plain(_t(f.left), _t(f.right))
    assert oracle.seeded == [False] * 4 and plain.last_linked and not plain.last_seeded
    assert plain.last_filtered == 0.0
