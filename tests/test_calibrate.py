"""Stereo calibration from chessboard pairs (frsnet/calibrate.py, ``frsnet calibrate``).

The pairs are rendered here through a known rig (distortion included): every pixel's ray (cv2's
undistortion of the pixel, then the camera pose) is intersected with the board's plane and takes the
colour of the square it hits, 2x2 supersampled. Calibrating them must give the rig back, and its file
must rectify the corners onto common rows.
"""
import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from frsnet.calibrate import CalibrationError, board_points, calibrate_stereo, find_corners  # noqa: E402

W, H = 480, 360
K1 = np.array([[400.0, 0, 242.0], [0, 401.0, 178.0], [0, 0, 1]])
K2 = np.array([[405.0, 0, 236.0], [0, 404.0, 183.0], [0, 0, 1]])
D1 = np.array([-0.12, 0.05, 0.001, -0.0005, 0.0])
D2 = np.array([-0.10, 0.04, -0.0008, 0.0006, 0.0])
R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
T = np.array([-60.0, 0.5, 1.0])  # mm
COLS, ROWS, SQUARE = 9, 6, 30.0


def _rays(k, d, rot, t, ss=2):
    """Per (supersampled) pixel: ray origin and direction in the left camera's frame."""
    ys, xs = np.mgrid[0:H * ss, 0:W * ss].astype(np.float64)
    pts = np.stack([(xs + 0.5) / ss - 0.5, (ys + 0.5) / ss - 0.5], -1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-12)
    if hasattr(cv2, "undistortPointsIter"):
        n = cv2.undistortPointsIter(pts, k, d, None, None, crit).reshape(-1, 2)
    else:
        n = cv2.undistortPoints(pts, k, d, criteria=crit).reshape(-1, 2)
    dirs = np.hstack([n, np.ones((len(n), 1))]) @ rot  # rot.T @ (x, y, 1) for each row
    return -rot.T @ t, dirs


def _render(rays, board_r, board_t, ss=2):
    origin, dirs = rays
    normal = board_r[:, 2]
    s = ((board_t - origin) @ normal) / (dirs @ normal)
    hit = origin + s[:, None] * dirs
    b = (hit - board_t) @ board_r  # board coordinates (x, y, ~0)
    i, j = np.floor(b[:, 0] / SQUARE).astype(int), np.floor(b[:, 1] / SQUARE).astype(int)
    on_board = (i >= -1) & (i <= COLS - 1) & (j >= -1) & (j <= ROWS - 1)
    margin = (i >= -2) & (i <= COLS) & (j >= -2) & (j <= ROWS)
    img = np.where(on_board, np.where((i + j) % 2 == 0, 20.0, 235.0), np.where(margin, 235.0, 120.0))
    img[s <= 0] = 120.0
    img = img.reshape(H, ss, W, ss).mean((1, 3))
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def _poses():
    rng = np.random.default_rng(0)
    centre = np.array([COLS - 1, ROWS - 1, 0]) * SQUARE / 2
    out = []
    for k in range(10):
        rvec = rng.uniform(-0.45, 0.45, 3) * np.array([1, 1, 0.3])
        br = cv2.Rodrigues(rvec)[0]
        pos = np.array([rng.uniform(-110, 80), rng.uniform(-80, 80), rng.uniform(450, 700)])
        out.append((br, pos - br @ centre))  # the board's centre at pos
    return out


@pytest.fixture(scope="module")
def pairs():
    rl, rr = _rays(K1, D1, np.eye(3), np.zeros(3)), _rays(K2, D2, R, T)
    return [(_render(rl, br, bt), _render(rr, br, bt)) for br, bt in _poses()]


def test_board_points_are_opencvs_order():
    p = board_points(3, 2, 10.0)
    np.testing.assert_array_equal(p, [[0, 0, 0], [10, 0, 0], [20, 0, 0], [0, 10, 0], [10, 10, 0], [20, 10, 0]])
    with pytest.raises(CalibrationError, match="2x2"):
        board_points(1, 5, 10.0)


def test_calibration_gives_the_rig_back(pairs, tmp_path):
    from frsnet.rectify import Rectifier, read_rig

    assert all(find_corners(a, COLS, ROWS) is not None for a, _ in pairs)
    cal = calibrate_stereo(pairs, COLS, ROWS, SQUARE, "mm")
    assert cal.used == list(range(len(pairs))) and cal.size == (W, H)
    assert cal.rms < 0.3 and max(cal.pair_rms) < 0.5
    np.testing.assert_allclose(cal.k1[[0, 1, 0, 1], [0, 1, 2, 2]], K1[[0, 1, 0, 1], [0, 1, 2, 2]], rtol=0.01, atol=1.5)
    np.testing.assert_allclose(cal.k2[[0, 1, 0, 1], [0, 1, 2, 2]], K2[[0, 1, 0, 1], [0, 1, 2, 2]], rtol=0.01, atol=1.5)
    np.testing.assert_allclose(cal.t, T, atol=1.5)  # mm, of a 60 mm baseline
    angle = np.rad2deg(np.linalg.norm(cv2.Rodrigues(cal.r @ R.T)[0]))
    assert angle < 0.2 and cal.baseline == pytest.approx(np.linalg.norm(T), rel=0.01)
    # the file frsnet predict --rectify reads: its unit comes along, and it rectifies the corners onto rows
    path = tmp_path / "stereo.yml"
    cal.write(path)
    rig = read_rig(path)
    assert rig.metres == 0.001 and rig.size == (W, H)
    rect = Rectifier(rig)
    r1, r2, p1, p2 = rect.rectification(W, H)
    assert rect.depth_calibration(W, H)["baseline"] == pytest.approx(np.linalg.norm(T) / 1000, rel=0.01)
    for a, b in pairs[:4]:
        cl, cr = find_corners(a, COLS, ROWS), find_corners(b, COLS, ROWS)
        ul = cv2.undistortPoints(cl, rig.k1, rig.d1, R=r1, P=p1).reshape(-1, 2)
        ur = cv2.undistortPoints(cr, rig.k2, rig.d2, R=r2, P=p2).reshape(-1, 2)
        assert np.abs(ul[:, 1] - ur[:, 1]).max() < 0.5 and (ul[:, 0] > ur[:, 0]).all()


def test_too_few_boards_is_a_clear_error(pairs):
    blank = np.full((H, W), 128, np.uint8)
    with pytest.raises(CalibrationError, match="found in both views of 2 pair"):
        calibrate_stereo([pairs[0], pairs[1], (blank, blank)], COLS, ROWS, SQUARE)
    with pytest.raises(CalibrationError, match="differ in size"):
        calibrate_stereo([(pairs[0][0], pairs[0][1][:-1])], COLS, ROWS, SQUARE)
    with pytest.raises(CalibrationError, match="b.png: 479x360 px, but a.png is 480x360"):
        calibrate_stereo([pairs[0], (pairs[1][0][:, 1:], pairs[1][1][:, 1:])], COLS, ROWS, SQUARE, names=["a.png", "b.png"])
    with pytest.raises(CalibrationError, match="unknown unit"):
        calibrate_stereo(pairs, COLS, ROWS, SQUARE, unit="inch")


def test_calibrate_cli(pairs, tmp_path, capsys):
    from PIL import Image

    from frsnet.cli.main import main
    from frsnet.rectify import read_rig

    for name in ("l", "r"):
        (tmp_path / name).mkdir()
    for i, (a, b) in enumerate(pairs):
        Image.fromarray(a).save(tmp_path / "l" / f"{i:02d}.png")
        Image.fromarray(b).save(tmp_path / "r" / f"{i:02d}.png")
    out = tmp_path / "rig.yml"
    rc = main(["calibrate", str(tmp_path / "l"), str(tmp_path / "r"), "--board", "9x6", "--square", "3",
               "--unit", "cm", "-o", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "10/10 pairs" in cap.out and "baseline 6" in cap.out
    assert read_rig(out).metres == 0.01
    check = np.asarray(Image.open(tmp_path / "rig_check.png"))
    assert check.shape == (H, 2 * W, 3) and (check[16] == (0, 255, 0)).all() and not (check[17] == (0, 255, 0)).all()
    for args, msg in ((["--board", "9"], "COLSxROWS"), (["--board", "10x7"], "found in both views of 0"),
                      (["--board", "9x6", "-o", str(tmp_path / "x.txt")], ".yml")):
        argv = ["calibrate", str(tmp_path / "l"), str(tmp_path / "r"), "--square", "3", "-o", str(tmp_path / "y.yml")]
        rc = main(argv + args)
        err = capsys.readouterr().err
        assert rc == 2 and msg in err, err
    assert not (tmp_path / "y.yml").exists()
