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
    seq = SequencePredictor(oracle)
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
    assert "of 4 frames seeded by the previous one" in so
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
