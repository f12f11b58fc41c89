"""Calibration parsing (Middlebury, KITTI, ROS camera_info, OpenCV FileStorage) and depth = focal * baseline / (disp + doffs)."""
import numpy as np
import pytest

from frsnet.io.calib import CalibError, disparity_to_depth, parse_calib, read_calib
from predict_helpers import fake_model  # noqa: F401  (a fixture)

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


# ------------------------------------------------------------------ OpenCV FileStorage and ROS camera_info
def _opencv_rig(tmp_path, ext, zero_disparity=True, write=("P1", "P2", "Q")):
    """A horizontal rig (baseline 120 units, slight rotation) rectified by cv2.stereoRectify, saved as
    OpenCV's stereo_calib sample saves its extrinsics; returns (path, P1, P2, Q)."""
    import cv2

    k1 = np.array([[700.0, 0, 320], [0, 700, 240], [0, 0, 1]])
    k2 = np.array([[710.0, 0, 330], [0, 710, 236], [0, 0, 1]])
    d = np.zeros(5)
    r, _ = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))
    t = np.array([-120.0, 1.5, 0.8])
    flags = cv2.CALIB_ZERO_DISPARITY if zero_disparity else 0
    r1, r2, p1, p2, q, *_ = cv2.stereoRectify(k1, d, k2, d, (640, 480), r, t.reshape(3, 1), flags=flags, alpha=0)
    path = tmp_path / f"extrinsics.{ext}"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, m in (("R", r), ("T", t.reshape(3, 1)), ("R1", r1), ("R2", r2), ("P1", p1), ("P2", p2), ("Q", q)):
        if name in write or name in ("R", "T", "R1", "R2"):
            fs.write(name, m)
    fs.release()
    return path, p1, p2, q


def _depth_reference(q, disp):
    """OpenCV's own reprojection of a constant disparity map: Z at the centre pixel."""
    import cv2

    pts = cv2.reprojectImageTo3D(np.full((5, 5), disp, np.float32), q)
    return float(pts[2, 2, 2])


@pytest.mark.parametrize("ext", ["yml", "xml"])
@pytest.mark.parametrize("zero_disparity", [True, False])
def test_opencv_stereo_rectify_output_gives_opencvs_own_depth(tmp_path, ext, zero_disparity):
    path, p1, p2, q = _opencv_rig(tmp_path, ext, zero_disparity)
    c = read_calib(path, unit="mm")
    assert c["format"] == "opencv"
    assert c["focal"] == pytest.approx(p1[0, 0]) and c["cx"] == pytest.approx(p1[0, 2])
    assert c["baseline"] == pytest.approx(np.linalg.norm([120.0, 1.5, 0.8]) / 1000, rel=1e-6)  # the rectified baseline, m
    assert c["doffs"] == pytest.approx(p2[0, 2] - p1[0, 2], abs=1e-9)
    for disp in (10.0, 37.5, 90.0):  # depth in mm, as OpenCV reprojects it
        z = disparity_to_depth(np.array([[disp]]), c["focal"], c["baseline"] * 1000, c["doffs"])[0, 0]
        assert z == pytest.approx(_depth_reference(q, disp), rel=1e-5)
    # Q alone gives the same numbers
    (tmp_path / "q").mkdir()
    qpath, *_ = _opencv_rig(tmp_path / "q", ext, zero_disparity, write=("Q",))
    cq = read_calib(qpath, unit="mm")
    for key in ("focal", "baseline", "cx", "cy", "doffs"):
        assert cq[key] == pytest.approx(c[key], rel=1e-6, abs=1e-9), key
    assert read_calib(path, unit="m")["baseline"] == pytest.approx(1000 * c["baseline"])


def test_opencv_needs_its_unit_and_its_matrices(tmp_path):
    path, *_ = _opencv_rig(tmp_path, "yml")
    with pytest.raises(CalibError, match="unit of its calibration target"):
        read_calib(path)
    with pytest.raises(CalibError, match="unknown unit"):
        read_calib(path, unit="inch")
    with pytest.raises(CalibError, match="OpenCV calibration files only"):
        parse_calib(MIDDLEBURY, unit="mm")
    (tmp_path / "k").mkdir()
    bare, *_ = _opencv_rig(tmp_path / "k", "yml", write=())
    with pytest.raises(CalibError, match="without P1/P2 or Q"):
        read_calib(bare, unit="mm")
    (tmp_path / "bad.yml").write_text("%YAML:1.0\nP1: [unclosed\n")
    with pytest.raises(CalibError, match="bad.yml"):
        read_calib(tmp_path / "bad.yml", unit="mm")


ROS_RIGHT = """image_width: 1280
image_height: 720
camera_name: stereo/right
camera_matrix:
  rows: 3
  cols: 3
  data: [701.2, 0, 640.5, 0, 701.2, 360.1, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [698.5, 0, 641.0, -83.82, 0, 698.5, 359.0, 0, 0, 0, 1, 0]
"""


def test_ros_camera_info_of_the_right_camera(tmp_path):
    (tmp_path / "right.yaml").write_text(ROS_RIGHT)
    c = read_calib(tmp_path / "right.yaml")
    assert c["format"] == "ros_camera_info"
    assert c["focal"] == pytest.approx(698.5) and c["baseline"] == pytest.approx(83.82 / 698.5)  # 0.12 m
    assert (c["cx"], c["cy"], c["doffs"]) == pytest.approx((641.0, 359.0, 0.0))
    # a ROS 1 message dump, and a ros2 topic echo
    ros1 = "header:\n  frame_id: right\nK: [701.2, 0, 640.5, 0, 701.2, 360.1, 0, 0, 1]\n" \
           "P: [698.5, 0.0, 641.0, -83.82, 0.0, 698.5, 359.0, 0.0, 0.0, 0.0, 1.0, 0.0]\n"
    assert parse_calib(ros1)["baseline"] == pytest.approx(0.12)
    ros2 = "k:\n- 701.2\n" + "p:\n" + "".join(f"- {v}\n" for v in
                                                (698.5, 0.0, 641.0, -83.82, 0.0, 698.5, 359.0, 0.0, 0.0, 0.0, 1.0, 0.0))
    assert parse_calib(ros2)["baseline"] == pytest.approx(0.12)
    left = ROS_RIGHT.replace("-83.82", "0")
    with pytest.raises(CalibError, match="left camera's"):
        parse_calib(left)
    with pytest.raises(CalibError, match="non-positive baseline"):
        parse_calib(ROS_RIGHT.replace("-83.82", "83.82"))
    with pytest.raises(CalibError, match="12 numbers"):
        parse_calib(ROS_RIGHT.replace("0, 0, 1, 0]", "0, 0, 1]"))


def test_predict_cli_reads_opencv_and_ros_calibrations(tmp_path, fake_model, capsys):
    from frsnet.io.pfm import read_pfm
    from predict_helpers import make_pair, run_cli

    lp, rp = make_pair(tmp_path / "in", "scene")  # the stand-in network answers 4 px everywhere
    path, p1, p2, _ = _opencv_rig(tmp_path, "yml")
    rc, _, err = run_cli([lp, rp, "-o", tmp_path / "cv", "--calib", path, "--calib-unit", "mm"], capsys)
    assert rc == 0, err
    c = read_calib(path, unit="mm")
    np.testing.assert_allclose(read_pfm(tmp_path / "cv" / "scene_l_depth.pfm"),
                               c["focal"] * c["baseline"] / (4.0 + c["doffs"]), rtol=1e-5)
    (tmp_path / "right.yaml").write_text(ROS_RIGHT)
    rc, _, err = run_cli([lp, rp, "-o", tmp_path / "ros", "--calib", tmp_path / "right.yaml"], capsys)
    assert rc == 0, err
    np.testing.assert_allclose(read_pfm(tmp_path / "ros" / "scene_l_depth.pfm"), 698.5 * 0.12 / 4.0, rtol=1e-5)
    for args, msg in (([lp, rp, "-o", tmp_path / "x", "--calib", path], "--calib-unit"),
                      ([lp, rp, "-o", tmp_path / "y", "--calib-unit", "mm"], "goes with an OpenCV --calib")):
        rc, _, err = run_cli(args, capsys)
        assert rc == 2 and msg in err and err.count("\n") == 1, err
        assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
