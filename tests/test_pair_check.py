"""The pair-layout check (frsnet/pair_check.py): its verdict from matched points against an explicit reading
of the rule, on Motorcycle laid out right and wrong, and its warnings in ``frsnet.predict`` and ``frsnet predict``."""
import warnings

import cv2
import numpy as np
import pytest

import frsnet
from frsnet import pair_check
from frsnet.pair_check import PairLayoutWarning, check_pair, layout
from predict_helpers import run_cli


@pytest.fixture(scope="module")
def moto():
    from skimage import data

    left, right, _ = data.stereo_motorcycle()
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def _median(values):
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _reference(pl, pr, s):
    """The module doc's rule, one match at a time."""
    n = len(pl)
    dy = [float(pr[i][1]) - float(pl[i][1]) for i in range(n)]
    dx = [float(pl[i][0]) - float(pr[i][0]) for i in range(n)]
    dy_med = _median(dy)
    on_row = [i for i in range(n) if abs(dy[i] - dy_med) <= pair_check.ROW_TOL_PX]
    dx_rows = [dx[i] / s for i in on_row]
    neg = sum(1 for v in dx_rows if v < -1.0) / len(dx_rows)

    def third_diff(axis):
        coord = [float(pl[i][axis]) for i in range(n)]
        lo, hi = np.quantile(coord, [1 / 3, 2 / 3])
        a = [dy[i] for i in range(n) if coord[i] <= lo]
        b = [dy[i] for i in range(n) if coord[i] >= hi]
        return 0.0 if len(a) < 10 or len(b) < 10 else abs(_median(b) - _median(a))

    tilt = max(third_diff(0), third_diff(1)) / s
    unrect = n >= pair_check.MIN_MATCHES and (abs(dy_med / s) > pair_check.MAX_DY_PX or tilt > pair_check.MAX_DY_PX
                                              or len(on_row) / n < pair_check.MIN_ROWS)
    swapped = n >= pair_check.MIN_MATCHES and not unrect and neg > pair_check.SWAP_SHARE and _median(dx_rows) < -1
    return len(on_row), dy_med / s, tilt, _median(dx_rows), neg, swapped, unrect


@pytest.mark.parametrize("case", ["rectified", "swapped", "offset", "rotated", "outliers"])
def test_layout_follows_the_rule_match_by_match(case):
    rng = np.random.default_rng(["rectified", "swapped", "offset", "rotated", "outliers"].index(case))
    n, s = int(rng.integers(40, 300)), float(rng.uniform(0.3, 1.0))
    pl = rng.uniform(0, 600, (n, 2)).astype(np.float32)
    d = rng.uniform(0, 60, n)
    dy = rng.normal(0, 0.3, n)
    if case == "swapped":
        d = -d
    if case == "offset":
        dy += 2.5
    if case == "rotated":
        dy += 0.02 * (pl[:, 0] - 300)
    if case == "outliers":
        bad = rng.random(n) < 0.3
        dy[bad] = rng.uniform(-50, 50, bad.sum())
    pr = np.stack([pl[:, 0] - d, pl[:, 1] + dy], 1).astype(np.float32)
    got = layout(pl, pr, s)
    rows, dy_med, tilt, dx_med, neg, swapped, unrect = _reference(pl, pr, s)
    assert got.matches == n and got.rows == rows
    assert got.dy_median == pytest.approx(dy_med, abs=1e-4) and got.dy_tilt == pytest.approx(tilt, abs=1e-4)
    assert got.dx_median == pytest.approx(dx_med, abs=1e-3) and got.negative_share == pytest.approx(neg)
    assert (got.swapped, got.unrectified) == (swapped, unrect)
    expected = {"rectified": (False, False), "swapped": (True, False), "offset": (False, True),
                "rotated": (False, True), "outliers": (False, False)}[case]
    assert (got.swapped, got.unrectified) == expected


def test_no_matches_and_too_few_say_nothing():
    c = layout(np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32))
    assert c.inconclusive and c.ok and c.message() is None
    pl = np.array([[10.0 + i, 5.0] for i in range(pair_check.MIN_MATCHES - 1)], np.float32)
    c = layout(pl, pl + np.float32([[20.0, 0.0]]))  # all swapped, but too few to say so
    assert c.inconclusive and not c.swapped and c.message() is None


def test_motorcycle_in_order_passes_and_every_wrong_layout_is_named(moto):
    left, right = moto
    c = check_pair(left, right)
    assert c.ok and not c.inconclusive and c.message() is None
    assert c.dx_median > 20 and abs(c.dy_median) < 0.5 and c.negative_share < 0.05
    c = check_pair(right, left)
    assert c.swapped and not c.unrectified and "swapped" in c.message()
    h, w = right.shape[:2]
    lower = cv2.warpAffine(right, np.float32([[1, 0, 0], [0, 1, 3]]), (w, h), borderMode=cv2.BORDER_REPLICATE)
    c = check_pair(left, lower)
    assert c.unrectified and c.dy_median == pytest.approx(3.0, abs=0.5) and "rectified" in c.message()
    rotated = cv2.warpAffine(right, cv2.getRotationMatrix2D((w / 2, h / 2), 1.0, 1.0), (w, h),
                             borderMode=cv2.BORDER_REPLICATE)
    assert check_pair(left, rotated).unrectified


def test_inputs_float_grey_and_large_give_the_same_verdict(moto):
    left, right = moto
    ref = check_pair(left, right)
    c = check_pair(left.astype(np.float32) / 255, right.astype(np.float32) / 255)
    assert c.ok and c.dx_median == pytest.approx(ref.dx_median, abs=1.0)
    grey = check_pair(cv2.cvtColor(right, cv2.COLOR_RGB2GRAY), cv2.cvtColor(left, cv2.COLOR_RGB2GRAY))
    assert grey.swapped
    big = [cv2.resize(x, None, fx=2.5, fy=2.5, interpolation=cv2.INTER_CUBIC) for x in (left, right)]
    c = check_pair(*big)  # brought down to WORK_SIDE, displacements reported in the input's px
    assert max(big[0].shape) > pair_check.WORK_SIDE
    assert c.ok and c.dx_median == pytest.approx(2.5 * ref.dx_median, rel=0.1)
    with pytest.raises(ValueError, match="differ in size"):
        check_pair(left, right[:-1])
    flat = np.full_like(left, 128)
    assert check_pair(flat, flat + 1).inconclusive
    same = check_pair(left, left.copy())
    assert same.identical and not same.ok and "same image" in same.message()


def _tiny_net(monkeypatch):
    net = frsnet.create_model("frsnet_aa_fast_tiny").eval()
    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: net)


def test_predict_warns_on_swapped_views_and_not_otherwise(moto, monkeypatch):
    _tiny_net(monkeypatch)
    left, right = (x[:192, :288] for x in moto)
    monkeypatch.setattr(frsnet.api, "_LAYOUT_CHECKED", False)  # a fresh process
    with pytest.warns(PairLayoutWarning, match="swapped"):
        disp = frsnet.predict(right, left, passes=1, hybrid=None)
    assert disp.shape == (192, 288)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PairLayoutWarning)
        frsnet.predict(left, right, passes=1, hybrid=None, check_layout=True)
        frsnet.predict(right, left, passes=1, hybrid=None, check_layout=False)
        frsnet.predict(right, left, passes=1, hybrid=None)  # "first": this process has checked already
    with pytest.warns(PairLayoutWarning, match="swapped"):
        frsnet.predict(right, left, passes=1, hybrid=None, check_layout=True)
    with pytest.raises(ValueError, match="check_layout"):
        frsnet.predict(left, right, passes=1, hybrid=None, check_layout="always")


def test_cli_warns_for_the_first_pair_every_pair_or_none(moto, tmp_path, monkeypatch, capsys):
    from PIL import Image

    _tiny_net(monkeypatch)
    left, right = (x[:192, :288] for x in moto)
    d = tmp_path / "in"
    (d / "l").mkdir(parents=True)
    (d / "r").mkdir()
    for i in range(2):  # both pairs swapped
        Image.fromarray(right).save(d / "l" / f"p{i}.png")
        Image.fromarray(left).save(d / "r" / f"p{i}.png")
    for mode, count in (("first", 1), ("all", 2), ("none", 0)):
        rc, _, err = run_cli([d / "l", d / "r", "-o", tmp_path / mode, "--passes", 1, "--hybrid", "none",
                              "--pair-check", mode], capsys)
        assert rc == 0, err
        assert err.count("the views look swapped") == count, err
    rc, _, err = run_cli([d / "r" / "p0.png", d / "l" / "p0.png", "-o", tmp_path / "ok", "--passes", 1,
                          "--hybrid", "none"], capsys)
    assert rc == 0 and "warning" not in err, err


@pytest.mark.parametrize("shape", [(40, 1, 3), (1, 1, 3), (63, 500, 3), (70, 70)])
def test_tiny_images_are_inconclusive_not_an_error(shape):
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(2))
    c = check_pair(a, b)
    assert c.inconclusive and c.ok


def test_matches_off_the_epipolar_geometry_are_dropped():
    """A repeated pattern matches corners to the copy a row of squares away: on a rectified pair such
    matches sit 32 px off their epipolar line (their row) and go; the true ones all stay."""
    from frsnet.pair_check import epipolar_inliers, layout

    rng = np.random.default_rng(0)
    n = 400
    pl = rng.uniform([0, 0], [600, 400], (n, 2)).astype(np.float32)
    pr = (pl - np.stack([rng.uniform(5, 60, n), np.zeros(n)], 1)).astype(np.float32)
    wrong = rng.random(n) < 0.55
    pr[wrong, 1] += rng.choice([-32.0, 32.0], wrong.sum())
    assert layout(pl, pr).unrectified  # the wrong copies alone make the rows look offset
    kl, kr = epipolar_inliers(pl, pr)
    assert len(kl) == (~wrong).sum() and np.array_equal(kl, pl[~wrong]) and np.array_equal(kr, pr[~wrong])
    assert layout(kl, kr).ok
    few_l, few_r = epipolar_inliers(pl[:10], pr[:10])  # too few to fit a geometry: all kept
    assert len(few_l) == 10
