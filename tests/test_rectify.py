"""Rectifying raw pairs of a calibrated rig (frsnet/rectify.py) and ``frsnet predict --rectify``.

The raw pairs here are made from Middlebury's rectified Motorcycle (skimage) by the inverse of a
known rig's rectification: lens distortion and a tilted right camera put back in. Rectifying them
must give Motorcycle again; the maps must be the projection written out by hand; a scene point must
land on one row of both rectified views at the disparity ``f * B / Z``.
"""
import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from frsnet.rectify import Rectifier, RectifyError, StereoRig, read_rig  # noqa: E402
from predict_helpers import fake_model  # noqa: E402,F401  (a fixture)

K1 = np.array([[690.0, 0.0, 372.0], [0.0, 688.0, 247.0], [0.0, 0.0, 1.0]])
K2 = np.array([[702.0, 0.0, 366.0], [0.0, 700.0, 255.0], [0.0, 0.0, 1.0]])
D1 = np.array([-0.09, 0.03, 0.0012, -0.0007, 0.0])
D2 = np.array([-0.07, 0.02, -0.0009, 0.0005, 0.0])
R = cv2.Rodrigues(np.array([0.006, -0.015, 0.012]))[0]  # the right camera tilted ~1 degree
T = np.array([-120.0, 2.0, 1.5])  # mm: the right camera 12 cm to the right


def _motorcycle(scale=1.0):
    from skimage.data import stereo_motorcycle

    left, right, _ = stereo_motorcycle()
    if scale != 1.0:
        size = (round(left.shape[1] * scale), round(left.shape[0] * scale))
        left, right = (cv2.resize(x, size, interpolation=cv2.INTER_AREA) for x in (left, right))
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def _scaled(k, scale):
    """The camera matrix of the images resized by ``scale`` (pixel centres: ``c' = (c + 0.5) s - 0.5``)."""
    k = k.copy()
    k[:2, :2] *= scale
    k[:2, 2] = (k[:2, 2] + 0.5) * scale - 0.5
    return k


def _rig(size=None, scale=1.0):
    return StereoRig(_scaled(K1, scale), D1.copy(), _scaled(K2, scale), D2.copy(), r=R.copy(), t=T.copy(), size=size,
                     metres=0.001)


def _raw_pair(rect_pair, rectifier):
    """The raw views whose rectification is ``rect_pair`` (Rectifier.to_raw, tested below)."""
    return rectifier.to_raw(rect_pair[0], 0), rectifier.to_raw(rect_pair[1], 1)


def _distort(x, y, d):
    """Brown–Conrady written out: k1 k2 p1 p2 k3."""
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


def _raw_of_rectified(u, v, k, d, r, p):
    """The raw pixel a rectified pixel ``(u, v)`` sees (the module doc's formula, one pixel at a time)."""
    ray = np.linalg.solve(p[:, :3], np.array([u, v, 1.0]))
    x = r.T @ ray
    xd, yd = _distort(x[0] / x[2], x[1] / x[2], d)
    return k[0, 0] * xd + k[0, 1] * yd + k[0, 2], k[1, 1] * yd + k[1, 2]


def test_the_maps_are_the_projection_written_out():
    rect = Rectifier(_rig())
    w, h = 741, 500
    r1, r2, p1, p2 = rect.rectification(w, h)
    maps = rect.maps(w, h)
    rng = np.random.default_rng(0)
    for view, (k, d, r, p) in enumerate(((K1, D1, r1, p1), (K2, D2, r2, p2))):
        mx, my = maps[view]
        assert mx.shape == my.shape == (h, w) and mx.dtype == np.float32
        for _ in range(25):
            u, v = int(rng.integers(0, w)), int(rng.integers(0, h))
            ru, rv = _raw_of_rectified(u, v, k, d, r, p)
            assert abs(mx[v, u] - ru) < 2e-3 and abs(my[v, u] - rv) < 2e-3, (view, u, v)


def test_the_raw_maps_invert_the_projection():
    """A raw pixel's rectified position (raw_maps) is where the written-out projection sends it back."""
    rect = Rectifier(_rig())
    w, h = 741, 500
    r1, r2, p1, p2 = rect.rectification(w, h)
    rng = np.random.default_rng(4)
    for view, (k, d, r, p) in enumerate(((K1, D1, r1, p1), (K2, D2, r2, p2))):
        mx, my = rect.raw_maps(w, h, view)
        for _ in range(25):
            x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
            ru, rv = _raw_of_rectified(float(mx[y, x]), float(my[y, x]), k, d, r, p)
            assert abs(ru - x) < 2e-3 and abs(rv - y) < 2e-3, (view, x, y)


def test_a_rectified_pixel_is_the_bilinear_sample_of_the_raw_view():
    rng = np.random.default_rng(1)
    raw_l = rng.random((120, 160, 3), dtype=np.float32)
    raw_r = rng.random((120, 160, 3), dtype=np.float32)
    rect = Rectifier(_rig())
    out_l, out_r = rect(raw_l, raw_r)
    assert out_l.shape == raw_l.shape and out_l.dtype == np.float32
    (mx, my), _ = rect.maps(160, 120)
    for _ in range(40):
        u, v = int(rng.integers(0, 160)), int(rng.integers(0, 120))
        x, y = float(mx[v, u]), float(my[v, u])
        x0, y0 = math.floor(x), math.floor(y)
        if not (0 <= x0 < 159 and 0 <= y0 < 119):
            continue
        fx, fy = x - x0, y - y0
        ref = ((1 - fx) * (1 - fy) * raw_l[y0, x0] + fx * (1 - fy) * raw_l[y0, x0 + 1]
               + (1 - fx) * fy * raw_l[y0 + 1, x0] + fx * fy * raw_l[y0 + 1, x0 + 1])
        np.testing.assert_allclose(out_l[v, u], ref, atol=2e-3)  # remap's bilinear weights are 5-bit fixed point


def test_a_scene_point_lands_on_one_row_at_the_disparity_of_its_depth():
    """Project 3-D points into the raw cameras by hand; after rectification (the inverse maps) both
    views see each on one row, at disparity f * B / Z with the depth calibration's f and B."""
    rect = Rectifier(_rig())
    w, h = 741, 500
    r1, r2, p1, p2 = rect.rectification(w, h)
    calib = rect.depth_calibration(w, h)
    assert calib["baseline"] == pytest.approx(np.linalg.norm(T) * 0.001, rel=1e-9) and calib["doffs"] == 0.0
    rng = np.random.default_rng(2)
    pts = np.stack([rng.uniform(-1.0, 1.0, 30), rng.uniform(-0.6, 0.6, 30), rng.uniform(2.0, 8.0, 30)], 1) * 1000.0
    cams = []
    for k, d, rot, t in ((K1, D1, np.eye(3), np.zeros(3)), (K2, D2, R, T)):
        xc = pts @ rot.T + t
        xd, yd = _distort(xc[:, 0] / xc[:, 2], xc[:, 1] / xc[:, 2], d)
        cams.append(np.stack([k[0, 0] * xd + k[0, 2], k[1, 1] * yd + k[1, 2]], 1))
    left = cv2.undistortPoints(cams[0].reshape(-1, 1, 2), K1, D1, R=r1, P=p1).reshape(-1, 2)
    right = cv2.undistortPoints(cams[1].reshape(-1, 1, 2), K2, D2, R=r2, P=p2).reshape(-1, 2)
    np.testing.assert_allclose(left[:, 1], right[:, 1], atol=1e-3)
    z_rect = (pts @ r1.T)[:, 2] / 1000.0  # metres along the rectified optical axis
    np.testing.assert_allclose(left[:, 0] - right[:, 0], calib["focal"] * calib["baseline"] / z_rect, rtol=1e-5)


def test_rectifying_the_raw_views_gives_the_rectified_pair_back():
    from frsnet.pair_check import check_pair

    mot = _motorcycle()
    rect = Rectifier(_rig())
    raw = _raw_pair(mot, rect)
    back = rect(*raw)
    assert back[0].dtype == np.uint8 and back[0].shape == mot[0].shape
    inner = (slice(20, -20), slice(20, -20))
    err = [np.abs(b[inner].astype(float) - m[inner].astype(float)).mean() for b, m in zip(back, mot)]
    before = [np.abs(r[inner].astype(float) - m[inner].astype(float)).mean() for r, m in zip(raw, mot)]
    assert max(err) < 5.0 and min(before) > 5 * max(err), (err, before)
    assert check_pair(*raw).unrectified and check_pair(*back).ok
    disp = np.where(np.arange(741)[None, :] < 370, 10.0, 40.0).astype(np.float32).repeat(500, 0)
    on_raw = rect.to_raw(disp, 0, nearest=True)  # a map moved to the raw grid keeps its values
    assert set(np.unique(on_raw)) <= {0.0, 10.0, 40.0} and (on_raw > 0).mean() > 0.85  # alpha 0 crops ~10 %


def _write_opencv(path, **mats):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for key, value in mats.items():
        if isinstance(value, (int, float)):
            fs.write(key, value)
        else:
            fs.write(key, np.asarray(value, np.float64))
    fs.release()


@pytest.mark.parametrize("ext", ["yml", "xml"])
def test_opencv_files_stereo_calib_writes(tmp_path, ext):
    intr, extr = tmp_path / f"intrinsics.{ext}", tmp_path / f"extrinsics.{ext}"
    _write_opencv(intr, M1=K1, D1=D1, M2=K2, D2=D2)
    _write_opencv(extr, R=R, T=T.reshape(3, 1))
    rig = read_rig([intr, extr], unit="mm")
    import frsnet

    assert frsnet.rectifier([intr, extr], unit="mm").rig.source == rig.source
    np.testing.assert_allclose(rig.k2, K2) and np.testing.assert_allclose(rig.t, T)
    ref = Rectifier(_rig())
    got = Rectifier(rig)
    for a, b in zip(got.rectification(741, 500), ref.rectification(741, 500)):
        np.testing.assert_allclose(a, b, atol=1e-9)
    # the rectification written out by cv2.stereoRectify is used as given, with the size the file names
    r1, r2, p1, p2 = ref.rectification(741, 500)
    one = tmp_path / f"rectified.{ext}"
    _write_opencv(one, K1=K1, D1=D1, K2=K2, D2=D2, R1=r1, R2=r2, P1=p1, P2=p2, image_width=741, image_height=500)
    rig1 = read_rig(one)
    assert rig1.metres is None and rig1.size == (741, 500)
    assert Rectifier(rig1).depth_calibration(741, 500) is None  # no unit: no depth
    with pytest.raises(RectifyError, match="calibration .* is for 741x500"):
        Rectifier(rig1).rectification(740, 500)
    with pytest.raises(RectifyError, match="extrinsics"):
        read_rig(intr)
    with pytest.raises(RectifyError, match="intrinsics"):
        read_rig(extr)


ROS = """image_width: 741
image_height: 500
camera_name: {name}
camera_matrix:
  rows: 3
  cols: 3
  data: [{k}]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: {nd}
  data: [{d}]
rectification_matrix:
  rows: 3
  cols: 3
  data: [{r}]
projection_matrix:
  rows: 3
  cols: 4
  data: [{p}]
"""


def _ros(name, k, d, r, p, model="plumb_bob"):
    j = lambda a: ", ".join(f"{x:.12g}" for x in np.ravel(a))  # noqa: E731
    return ROS.format(name=name, k=j(k), d=j(d), nd=len(d), r=j(r), p=j(p), model=model)


def test_ros_camera_info_pair(tmp_path):
    ref = Rectifier(_rig())
    r1, r2, p1, p2 = ref.rectification(741, 500)
    p1m, p2m = p1.copy(), p2.copy()
    p2m[0, 3] *= 0.001  # ROS: Tx = -fx * B in metres
    (tmp_path / "left.yaml").write_text(_ros("left", K1, D1, r1, p1m))
    (tmp_path / "right.yaml").write_text(_ros("right", K2, D2, r2, p2m))
    rect = Rectifier([tmp_path / "left.yaml", tmp_path / "right.yaml"])
    for a, b in zip(rect.maps(741, 500), ref.maps(741, 500)):
        np.testing.assert_allclose(a[0], b[0], atol=1e-3) and np.testing.assert_allclose(a[1], b[1], atol=1e-3)
    assert rect.depth_calibration(741, 500)["baseline"] == pytest.approx(ref.depth_calibration(741, 500)["baseline"])
    # a message dump (ROS 1 "K: [...]", ROS 2 "k:" lists) reads the same
    dump = (f"height: 500\nwidth: 741\ndistortion_model: plumb_bob\nd: {D2.tolist()}\nk: {K2.ravel().tolist()}\n"
            f"r: {r2.ravel().tolist()}\np: {p2m.ravel().tolist()}\n")
    (tmp_path / "right_dump.yaml").write_text(dump)
    rig = read_rig([tmp_path / "left.yaml", tmp_path / "right_dump.yaml"])
    np.testing.assert_allclose(rig.p2, p2m) and np.testing.assert_allclose(rig.d2, D2)
    with pytest.raises(RectifyError, match="left camera's file first"):
        read_rig([tmp_path / "right.yaml", tmp_path / "left.yaml"])
    with pytest.raises(RectifyError, match="one camera"):
        read_rig(tmp_path / "left.yaml")
    with pytest.raises(RectifyError, match="metres"):
        read_rig([tmp_path / "left.yaml", tmp_path / "right.yaml"], unit="mm")


def test_fisheye_maps_are_the_equidistant_projection_written_out(tmp_path):
    d = np.array([0.05, -0.01, 0.002, -0.0003])
    p = np.array([[500.0, 0, 370, 0], [0, 500.0, 250, 0], [0, 0, 1, 0]])
    p2 = p.copy()
    p2[0, 3] = -500.0 * 0.1
    (tmp_path / "l.yaml").write_text(_ros("l", K1, d, np.eye(3), p, "equidistant"))
    (tmp_path / "r.yaml").write_text(_ros("r", K2, d, R, p2, "equidistant"))
    rect = Rectifier([tmp_path / "l.yaml", tmp_path / "r.yaml"])
    assert rect.rig.model == "fisheye"
    (mx, my), (nx, ny) = rect.maps(741, 500)
    rng = np.random.default_rng(3)
    for (k, r, pm, ax, ay) in ((K1, np.eye(3), p, mx, my), (K2, R, p2, nx, ny)):
        for _ in range(20):
            u, v = int(rng.integers(0, 741)), int(rng.integers(0, 500))
            x = r.T @ np.linalg.solve(pm[:, :3], np.array([u, v, 1.0]))
            a, b = x[0] / x[2], x[1] / x[2]
            rr = math.hypot(a, b)
            th = math.atan(rr)
            thd = th * (1 + d[0] * th ** 2 + d[1] * th ** 4 + d[2] * th ** 6 + d[3] * th ** 8)
            s = thd / rr if rr > 0 else 1.0
            assert abs(ax[v, u] - (k[0, 0] * a * s + k[0, 2])) < 2e-3
            assert abs(ay[v, u] - (k[1, 1] * b * s + k[1, 2])) < 2e-3


def test_bad_rigs_are_refused(tmp_path):
    rect = Rectifier(StereoRig(K1, D1, K2, D2, r=np.eye(3), t=np.array([0.0, -100.0, 0.0])))
    with pytest.raises(RectifyError, match="vertical rig"):
        rect.rectification(741, 500)
    rect = Rectifier(StereoRig(K1, D1, K2, D2, r=np.eye(3), t=np.array([100.0, 0.0, 0.0])))
    with pytest.raises(RectifyError, match="to the left of the first"):
        rect.rectification(741, 500)
    (tmp_path / "x.yaml").write_text("foo: 1\n")
    with pytest.raises(RectifyError, match="not a rig calibration"):
        read_rig(tmp_path / "x.yaml")
    with pytest.raises(RectifyError, match="no such file"):
        read_rig(tmp_path / "missing.yml")
    with pytest.raises(RectifyError, match="differ in size"):
        Rectifier(_rig())(np.zeros((10, 12, 3), np.uint8), np.zeros((10, 13, 3), np.uint8))


def test_predict_cli_rectifies_raw_pairs(tmp_path, fake_model, capsys):
    from PIL import Image

    from frsnet.io.pfm import read_pfm
    from predict_helpers import run_cli

    mot = _motorcycle(0.5)
    h, w = mot[0].shape[:2]
    rect = Rectifier(_rig(scale=w / 741))
    raw = _raw_pair(mot, rect)
    lp, rp = tmp_path / "scene_l.png", tmp_path / "scene_r.png"
    Image.fromarray(raw[0]).save(lp)
    Image.fromarray(raw[1]).save(rp)
    intr, extr = tmp_path / "intrinsics.yml", tmp_path / "extrinsics.yml"
    _write_opencv(intr, M1=rect.rig.k1, D1=D1, M2=rect.rig.k2, D2=D2)
    _write_opencv(extr, R=R, T=T)
    rc, _, err = run_cli([lp, rp, "-o", tmp_path / "raw"], capsys)
    assert rc == 0 and "does not look rectified" in err and "--rectify" in err, err
    rc, out, err = run_cli([lp, rp, "-o", tmp_path / "out", "--rectify", intr, extr, "--calib-unit", "mm"], capsys)
    assert rc == 0 and "warning" not in err and "rectified (" in out, err
    left_rect = np.asarray(Image.open(tmp_path / "out" / "scene_l_left_rect.png"))
    ref = rect(*(x.astype(np.float32) / 255.0 for x in raw))[0]  # the CLI rectifies the decoded floats
    np.testing.assert_allclose(left_rect, np.round(ref * 255.0), atol=1)
    c = rect.depth_calibration(w, h)  # the stand-in network answers 4 px everywhere
    np.testing.assert_allclose(read_pfm(tmp_path / "out" / "scene_l_depth.pfm"), c["focal"] * c["baseline"] / 4.0,
                               rtol=1e-5)
    rc, _, err = run_cli([lp, rp, "-o", tmp_path / "nodepth", "--rectify", intr, extr], capsys)
    assert rc == 0 and not (tmp_path / "nodepth" / "scene_l_depth.pfm").exists()
    for args, msg in ((["--rectify", intr, extr, "--ply"], "--calib-unit"),
                      (["--rectify", intr, extr, "--focal", "700", "--baseline", "0.1"], "leave out --calib"),
                      (["--rectify", intr], "extrinsics"),
                      (["--rectify", intr, extr, intr], "one or two")):
        rc, _, err = run_cli([lp, rp, "-o", tmp_path / "bad", *args], capsys)
        assert rc == 2 and msg in err and not (tmp_path / "bad").exists(), err


def test_api_predict_rectifies_raw_views(fake_model):
    import frsnet

    mot = _motorcycle(0.5)
    h, w = mot[0].shape[:2]
    rect = Rectifier(_rig(scale=w / 741))
    raw = _raw_pair(mot, rect)
    disp = frsnet.predict(raw[0], raw[1], rectify=rect, check_layout=False, hybrid=None)
    assert disp.shape == (h, w) and fake_model.seen == [(h, w)]
