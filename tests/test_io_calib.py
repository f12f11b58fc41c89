"""Calibration parsing (Middlebury, KITTI) and depth = focal * baseline / (disp + doffs)."""
import numpy as np
import pytest

from frsnet.io.calib import CalibError, disparity_to_depth, parse_calib, read_calib

MIDDLEBURY = """cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]
cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]
doffs=124.343
baseline=193.001
width=2964
height=1988
ndisp=270
"""

# KITTI raw calib_cam_to_cam.txt (shortened to the lines that matter, plus noise lines)
KITTI_CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_rect_02: 1.242000e+03 3.750000e+02
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""

KITTI_STEREO = """P0: 7.070912e+02 0.000000e+00 6.018873e+02 0.000000e+00 0.000000e+00 7.070912e+02 1.831104e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P1: 7.070912e+02 0.000000e+00 6.018873e+02 -3.798145e+02 0.000000e+00 7.070912e+02 1.831104e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P2: 7.070912e+02 0.000000e+00 6.018873e+02 4.688783e+01 0.000000e+00 7.070912e+02 1.831104e+02 1.178601e-01 0.000000e+00 0.000000e+00 1.000000e+00 6.203223e-03
P3: 7.070912e+02 0.000000e+00 6.018873e+02 -3.334597e+02 0.000000e+00 7.070912e+02 1.831104e+02 1.930130e+00 0.000000e+00 0.000000e+00 1.000000e+00 3.318498e-03
"""


def test_middlebury(tmp_path):
    (tmp_path / "calib.txt").write_text(MIDDLEBURY)
    c = read_calib(tmp_path / "calib.txt")
    assert c["format"] == "middlebury"
    assert c["focal"] == pytest.approx(3979.911)
    assert c["baseline"] == pytest.approx(0.193001)  # mm -> m
    assert (c["cx"], c["cy"], c["doffs"]) == pytest.approx((1244.772, 1019.507, 124.343))
    # without doffs= it follows from the principal points
    c2 = parse_calib(MIDDLEBURY.replace("doffs=124.343\n", ""))
    assert c2["doffs"] == pytest.approx(1369.115 - 1244.772)


def test_kitti_cam_to_cam():
    c = parse_calib(KITTI_CAM_TO_CAM)
    assert c["format"] == "kitti_cam_to_cam"
    assert c["focal"] == pytest.approx(721.5377)
    assert c["baseline"] == pytest.approx((44.85728 + 339.5242) / 721.5377)  # ~0.533 m
    assert 0.5 < c["baseline"] < 0.56
    assert (c["cx"], c["cy"], c["doffs"]) == pytest.approx((609.5593, 172.854, 0.0))


def test_kitti_stereo_prefers_colour_pair():
    c = parse_calib(KITTI_STEREO)
    assert c["format"] == "kitti_stereo"
    assert c["baseline"] == pytest.approx((46.88783 + 333.4597) / 707.0912)
    only_grey = "\n".join(KITTI_STEREO.splitlines()[:2])
    assert parse_calib(only_grey)["baseline"] == pytest.approx(379.8145 / 707.0912)


def test_bad_calib(tmp_path):
    with pytest.raises(CalibError, match="no such file"):
        read_calib(tmp_path / "missing.txt")
    (tmp_path / "x.txt").write_text("hello: world\n")
    with pytest.raises(CalibError, match="x.txt.*unknown calibration format"):
        read_calib(tmp_path / "x.txt")
    with pytest.raises(CalibError, match="3x3"):
        parse_calib("cam0=[1 2 3]\nbaseline=10\n")
    with pytest.raises(CalibError, match="baseline"):
        parse_calib(KITTI_STEREO.replace("-3.334597e+02", "3.334597e+03"))


def test_depth_against_explicit_loop():
    rng = np.random.default_rng()
    disp = (rng.random((12, 17)) * 60 - 5).astype(np.float32)  # includes negative = no depth
    disp[0, 0], disp[1, 1], disp[2, 2] = 0.0, np.nan, np.inf
    f, b, doffs = 721.5, 0.54, 2.5
    z = disparity_to_depth(disp, f, b, doffs)
    assert z.dtype == np.float32 and z.shape == disp.shape
    for i in range(disp.shape[0]):
        for j in range(disp.shape[1]):
            d = float(disp[i, j])
            want = f * b / (d + doffs) if np.isfinite(d) and d > 0 else 0.0
            assert z[i, j] == pytest.approx(want, rel=1e-6)


def test_depth_synthetic_plane():
    # a fronto-parallel plane at 4 m seen with f = 500 px, B = 0.2 m has disparity 25 px everywhere
    disp = np.full((5, 6), 25.0, np.float32)
    np.testing.assert_allclose(disparity_to_depth(disp, 500.0, 0.2), 4.0, rtol=1e-6)
    with pytest.raises(ValueError):
        disparity_to_depth(disp, 0.0, 0.2)
