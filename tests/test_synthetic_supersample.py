"""Supersampled photo pairs (``supersample=k``): the block reduction against an explicit loop, and
what it is for: both views equally band-limited, so the ground truth explains the pair better."""
import numpy as np
import pytest

from frsnet.data.synthetic import SyntheticStereoDataset
from frsnet.data.synthetic.sample import RenderedPair, downsample_pair, warp_residual
from frsnet.data.synthetic.single_photo import generate_photo


def _loop_reference(pair: RenderedPair, f: int):
    """Block by block, the rule of :func:`downsample_pair` written out."""
    hh, ww = pair.disp.shape
    h, w = hh // f, ww // f
    left = np.zeros((h, w, 3)); right = np.zeros((h, w, 3))
    disp = np.zeros((h, w)); noc = np.zeros((h, w), bool); ids = np.zeros((h, w), int)
    for y in range(h):
        for x in range(w):
            ys, xs = slice(y * f, y * f + f), slice(x * f, x * f + f)
            left[y, x] = pair.left[ys, xs].reshape(-1, 3).mean(0)
            right[y, x] = pair.right[ys, xs].reshape(-1, 3).mean(0)
            lab = pair.ids_left[ys, xs].reshape(-1)
            d = pair.disp[ys, xs].reshape(-1)
            counts = [int((lab == v).sum()) for v in lab]
            best = counts.index(max(counts))  # first sample of the most common surface
            disp[y, x] = (d.mean() if max(counts) == f * f else d[best]) / f
            ids[y, x] = lab[best]
            noc[y, x] = pair.noc[ys, xs].all()
    return left, right, disp, noc, ids


@pytest.mark.parametrize("f", [2, 3])
def test_downsample_pair_matches_loop_reference(f):
    rng = np.random.default_rng(f)
    hh, ww = 6 * f, 8 * f
    pair = RenderedPair(rng.random((hh, ww, 3), dtype=np.float32), rng.random((hh, ww, 3), dtype=np.float32),
                        rng.uniform(0, 20, (hh, ww)).astype(np.float32), rng.random((hh, ww)) < 0.8,
                        rng.integers(0, 3, (hh, ww)), rng.integers(-1, 3, (hh, ww)))
    pair.ids_left[:f, :f] = 1  # a block on one surface: its disparity is the mean
    out = downsample_pair(pair, f)
    left, right, disp, noc, ids = _loop_reference(pair, f)
    np.testing.assert_allclose(out.left, left, atol=1e-6)
    np.testing.assert_allclose(out.right, right, atol=1e-6)
    np.testing.assert_allclose(out.disp, disp, atol=1e-5)
    np.testing.assert_array_equal(out.noc, noc)
    np.testing.assert_array_equal(out.ids_left, ids)
    assert out.ids_right.shape == (6, 8) and out.disp.dtype == np.float32
    assert downsample_pair(pair, 1) is pair
    with pytest.raises(ValueError, match="blocks"):
        downsample_pair(pair, 5)


def test_a_plane_reduces_to_its_value_at_the_block_centre():
    """A plane ``d = a x + b y + c`` at twice the size is ``d(2x + 0.5, 2y + 0.5) / 2`` after the reduction."""
    f, h, w = 2, 5, 7
    ys, xs = np.mgrid[0:h * f, 0:w * f].astype(np.float32)
    plane = 0.3 * xs + 0.1 * ys + 4.0
    ones = np.ones((h * f, w * f), int)
    out = downsample_pair(RenderedPair(np.zeros((h * f, w * f, 3), np.float32), np.zeros((h * f, w * f, 3), np.float32),
                                       plane, ones > 0, ones, ones), f)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    np.testing.assert_allclose(out.disp, (0.3 * (f * x + 0.5) + 0.1 * (f * y + 0.5) + 4.0) / f, atol=1e-5)


def test_supersampled_pairs_fit_their_ground_truth_better():
    """The right view of a forward warp is interpolated and the left one is not; rendered at twice the
    size and block-reduced, the two views agree better under the ground truth (same photos, seeds)."""
    def residual(k):
        ds = SyntheticStereoDataset((48, 96), length=6, seed=11, mode="photo", max_disp=[8, 32],
                                    photometric=False, supersample=k)
        return np.mean([warp_residual(ds.sample(i)) for i in range(6)])
    r1, r2 = residual(1), residual(2)
    assert r2 < 0.85 * r1, (r1, r2)


def test_supersampled_pair_shapes_range_and_determinism():
    rng = lambda: np.random.default_rng(4)  # noqa: E731
    a = generate_photo(rng(), 40, 64, max_disp=20, supersample=2)
    b = generate_photo(rng(), 40, 64, max_disp=20, supersample=2)
    assert a.left.shape == a.right.shape == (40, 64, 3) and a.disp.shape == a.noc.shape == (40, 64)
    assert 0 <= a.disp.min() and a.disp.max() <= 20 + 1e-5 and 0.1 < a.noc.mean() <= 1
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.disp, b.disp)


@pytest.mark.parametrize("k", [0, -1, 1.5, True])
def test_bad_supersample_factors(k):
    with pytest.raises(ValueError, match="supersample"):
        SyntheticStereoDataset((32, 64), mode="photo", supersample=k)


def test_synth_cli_supersample(tmp_path, capsys):
    import json

    from frsnet.cli.main import main

    out = tmp_path / "s"
    assert main(["synth", str(out), "--count", "1", "--height", "32", "--width", "64", "--mode", "photo",
                 "--supersample", "2"]) == 0
    assert json.loads((out / "meta.json").read_text())["supersample"] == 2
    assert (out / "disp" / "000000.pfm").is_file()
    capsys.readouterr()
    assert main(["synth", str(tmp_path / "bad"), "--count", "1", "--supersample", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--supersample" in err and not (tmp_path / "bad").exists()
