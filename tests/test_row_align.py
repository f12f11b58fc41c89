"""Aligning the right view's rows without a calibration (frsnet/row_align.py, ``--rectify auto``)."""
import math

import numpy as np
import pytest
import torch

cv2 = pytest.importorskip("cv2")

from frsnet.row_align import MIN_INLIERS, RowAligner, RowAlignment, align_rows, fit_rows  # noqa: E402
from predict_helpers import fake_model  # noqa: E402,F401  (a fixture)


def _motorcycle():
    from skimage.data import stereo_motorcycle

    left, right, _ = stereo_motorcycle()
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def test_the_matrix_is_the_similarity_written_out():
    fit = RowAlignment(shift=1.7, angle=0.6, scale=1.003, matches=0, inliers=0, before=0, after=0, applied=True)
    w, h = 101, 60
    m = fit.matrix(w, h)
    cx, cy, b, s = 50.0, 29.5, math.radians(0.6), 1.003
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(0, 100, (10, 2)):
        ref = (cx + s * (x - cx) - b * (y - cy), cy + b * (x - cx) + s * (y - cy) + 1.7)
        np.testing.assert_allclose(m @ np.array([x, y, 1.0]), ref, atol=1e-12)


def test_the_fit_recovers_exact_rows_among_outliers():
    """Matches that a known (a, b, c) puts on their rows, a quarter replaced by random ones: RANSAC + least
    squares gives (a, b, c) back and marks exactly the exact matches as inliers."""
    rng = np.random.default_rng(1)
    w, h, n = 640, 480, 400
    a, b, c = -2.2, 0.011, -0.004
    pr = rng.uniform([0, 0], [w, h], (n, 2))
    yl = pr[:, 1] + a + b * (pr[:, 0] - (w - 1) / 2) + c * (pr[:, 1] - (h - 1) / 2)
    pl = np.stack([pr[:, 0] + rng.uniform(0, 50, n), yl], 1)
    bad = rng.random(n) < 0.25
    pl[bad, 1] = rng.uniform(0, h, bad.sum())
    p, inl = fit_rows(pl, pr, w, h, tol=0.5)
    np.testing.assert_allclose(p, [a, b, c], atol=1e-9)
    far = np.abs(pl[:, 1] - yl) > 0.5
    assert not inl[far].any() and inl[~bad].all()
    yl2 = pr[:, 1] + a + b * (pr[:, 0] - (w - 1) / 2)  # no zoom: the default two-parameter fit
    pl2 = np.stack([pl[:, 0], np.where(bad, pl[:, 1], yl2)], 1)
    p2, inl2 = fit_rows(pl2, pr, w, h, tol=0.5, scale=False)
    np.testing.assert_allclose(p2, [a, b, 0.0], atol=1e-9)
    assert inl2[~bad].all()
    p0, inl0 = fit_rows(pl[:2], pr[:2], w, h)
    assert not p0.any() and not inl0.any()


def test_a_turned_shifted_zoomed_right_view_is_put_back_on_its_rows():
    from frsnet.pair_check import check_pair

    left, right = _motorcycle()
    h, w = left.shape[:2]
    same, fit = align_rows(left, right)  # a rectified pair: left alone
    assert same is right and not fit.applied and fit.inliers >= MIN_INLIERS and fit.before < 0.5
    assert "left as given" in fit.message()
    spoil = RowAlignment(shift=2.5, angle=0.8, scale=1.0, matches=0, inliers=0, before=0, after=0, applied=True)
    bent = cv2.warpAffine(right, spoil.matrix(w, h), (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert check_pair(left, bent).unrectified
    fixed, fit = align_rows(left, bent)
    assert fit.applied and fit.after < 0.5 < fit.before
    # the correction composed with the spoiling is close to the identity: every pixel within 0.5 px
    full = lambda m: np.vstack([m, [0, 0, 1]])  # noqa: E731
    both = full(fit.matrix(w, h)) @ full(spoil.matrix(w, h))
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float)
    assert np.abs(corners @ both.T - corners)[:, :2].max() < 0.3
    inner = (slice(30, -30), slice(30, -30))
    err = np.abs(fixed[inner].astype(float) - right[inner]).mean()
    assert err < 0.3 * np.abs(bent[inner].astype(float) - right[inner]).mean()
    assert check_pair(left, fixed).ok
    out_l, out_r = RowAligner()(left, bent)
    assert out_l is left and np.array_equal(out_r, fixed)
    import frsnet

    assert np.array_equal(frsnet.align_rows(left, bent)[0], fixed)


def test_lucas_kanade_puts_the_matches_on_the_true_sub_pixel_shift():
    """A view moved by a known sub-pixel (dx, dy): ORB's matches are off by its grid, the refined ones
    within 0.05 px of the true shift."""
    from frsnet.pair_check import match_points
    from frsnet.row_align import refine_matches

    left, _ = _motorcycle()
    h, w = left.shape[:2]
    moved = cv2.warpAffine(left, np.float32([[1, 0, -7.3], [0, 1, 0.6]]), (w, h), flags=cv2.INTER_CUBIC,
                           borderMode=cv2.BORDER_REPLICATE)
    pl, pr, s = match_points(left, moved)
    ql, qr = refine_matches(left, moved, pl, pr)
    assert s == 1.0 and len(ql) > 0.5 * len(pl)
    d = qr - ql
    assert np.abs(np.median(d, 0) - [-7.3, 0.6]).max() < 0.05 and np.quantile(np.abs(d[:, 1] - 0.6), 0.9) < 0.1
    assert np.quantile(np.abs((pr - pl)[:, 1] - 0.6), 0.9) > 0.2  # ORB's own are coarser


def test_a_reusing_aligner_fits_once_and_warps_every_pair_alike(monkeypatch):
    import frsnet.row_align as ra

    left, right = _motorcycle()
    h, w = left.shape[:2]
    spoil = RowAlignment(shift=2.0, angle=0.5, scale=1.0, matches=0, inliers=0, before=0, after=0, applied=True)
    bent = cv2.warpAffine(right, spoil.matrix(w, h), (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    calls = []
    real = ra.align_rows
    monkeypatch.setattr(ra, "align_rows", lambda *a: calls.append(1) or real(*a))
    aligner = RowAligner(reuse=True)
    _, first = aligner(left, bent)
    second_in = np.ascontiguousarray(bent[:, ::-1])  # another frame: warped by the same fit, not refitted
    _, second = aligner(left, second_in)
    assert len(calls) == 1 and aligner.last.applied
    np.testing.assert_array_equal(second, ra.warp_right(second_in, aligner.last))
    _, third = aligner(left[:100], bent[:100])  # another size: fitted anew
    assert len(calls) == 2


def test_rows_a_shift_and_turn_cannot_explain_are_left_to_the_calibration():
    """Lens distortion on the right view only: the pair check flags it, the fitted shift and turn do not make
    its rule pass, so nothing is warped and the message points to --rectify FILE."""
    left, right = _motorcycle()
    h, w = left.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    cx, cy = (w - 1) / 2, (h - 1) / 2
    k = 1e-6 * ((xs - cx) ** 2 + (ys - cy) ** 2)  # radial: ~90 px at the corners
    bent = cv2.remap(right, cx + (xs - cx) * (1 + k), cy + (ys - cy) * (1 + k), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    out, fit = align_rows(left, bent)
    assert fit.needed and not fit.applied and out is bent
    assert "--rectify FILE" in fit.message() and "left as given" in fit.message()


def test_blank_views_are_left_alone():
    blank = np.full((80, 120, 3), 128, np.uint8)
    out, fit = align_rows(blank, blank.copy())
    assert not fit.applied and fit.inliers == 0 and "too few" in fit.message()


def test_predict_cli_rectify_auto(tmp_path, fake_model, capsys):
    from PIL import Image

    from predict_helpers import run_cli

    left, right = _motorcycle()
    h, w = left.shape[:2]
    spoil = RowAlignment(shift=-2.5, angle=-0.6, scale=1.0, matches=0, inliers=0, before=0, after=0, applied=True)
    bent = cv2.warpAffine(right, spoil.matrix(w, h), (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lp, rp = tmp_path / "m_l.png", tmp_path / "m_r.png"
    Image.fromarray(left).save(lp)
    Image.fromarray(bent).save(rp)
    rc, out, err = run_cli([lp, rp, "-o", tmp_path / "out", "--rectify", "auto", "--focal", "700", "--baseline", "0.2"],
                         capsys)
    assert rc == 0 and "aligned the right view's rows" in err and "does not look rectified" not in err, err
    assert "rows aligned in 1 pair(s)" in out
    assert (tmp_path / "out" / "m_l_depth.pfm").exists() and not (tmp_path / "out" / "m_l_left_rect.png").exists()


def test_api_predict_rectify_auto_aligns_the_right_view(monkeypatch):
    import frsnet
    import frsnet.api

    seen = []

    class Spy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.ones(()))

        def forward(self, left, right):
            seen.append(right.clone())
            return self.w * torch.full((left.shape[0], 1, *left.shape[-2:]), 4.0)

    monkeypatch.setattr(frsnet.api, "load_model", lambda model, weights, device: Spy().eval())
    left, right = _motorcycle()
    h, w = left.shape[:2]
    spoil = RowAlignment(shift=2.5, angle=0.6, scale=1.0, matches=0, inliers=0, before=0, after=0, applied=True)
    bent = cv2.warpAffine(right, spoil.matrix(w, h), (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    frsnet.predict(left, bent, rectify="auto", check_layout=False, hybrid=None)
    fixed = align_rows(left, bent)[0]
    ref = torch.from_numpy(fixed.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    assert torch.allclose(seen[0], ref, atol=1e-6)
