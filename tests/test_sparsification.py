"""Sparsification curves and AUC against brute-force references."""
import math

import numpy as np
import pytest

from frsnet.eval.sparsification import (DENSITIES, auc, curve, curve_at, error_at_density, oracle_curve, random_curve,
                                        sparsify)


def _reference_curve(err, conf, densities):
    """Explicit loops: for each density, pick the most confident pixels one by one."""
    n = len(err)
    idx = list(range(n))
    # stable sort by descending confidence: equal confidences keep their index order
    for i in range(n):
        for j in range(n - 1 - i):
            if conf[idx[j]] < conf[idx[j + 1]]:
                idx[j], idx[j + 1] = idx[j + 1], idx[j]
    out = []
    for p in densities:
        k = max(1, math.ceil(p * n - 1e-9))
        total = 0.0
        for t in range(k):
            total += err[idx[t]]
        out.append(total / k)
    return out


def _reference_auc(values, densities):
    pts = sorted(zip(densities, values))
    pts = [(0.0, pts[0][1])] + pts
    area = 0.0
    for (d0, v0), (d1, v1) in zip(pts[:-1], pts[1:]):
        area += (d1 - d0) * (v0 + v1) / 2
    return area


@pytest.mark.parametrize("n", [1, 7, 60, 203])
def test_curve_matches_reference(n):
    rng = np.random.default_rng(n)
    err = rng.exponential(2.0, n)
    conf = rng.integers(0, 5, n).astype(float)  # many ties
    assert np.allclose(curve(err, conf), _reference_curve(err, conf, DENSITIES))
    dens = (0.33, 1.0, 0.01)
    assert np.allclose(curve(err, conf, dens), _reference_curve(err, conf, dens))
    assert error_at_density(err, conf, 0.33) == pytest.approx(_reference_curve(err, conf, (0.33,))[0])


def test_auc_matches_reference_and_bounds():
    rng = np.random.default_rng(3)
    err = (rng.random(500) < 0.3).astype(float) * 100.0
    conf = -err + rng.normal(0, 60, 500)  # informative but noisy
    c, o, r = curve(err, conf), oracle_curve(err), random_curve(err)
    assert auc(c) == pytest.approx(_reference_auc(c, DENSITIES))
    assert auc(o) <= auc(c) <= auc(r) + 1e-9
    assert auc(r) == pytest.approx(err.mean())
    # the oracle of a 30 % bad-3 map keeps only good pixels down to 70 % density
    assert np.all(o[np.asarray(DENSITIES) <= 0.7] == 0.0)
    s = sparsify(err, conf)
    assert s["auc"] == pytest.approx(auc(c)) and s["auc_oracle"] == pytest.approx(auc(o))
    assert len(s["curve"]) == len(DENSITIES)


def test_perfect_and_adversarial_confidence():
    err = np.array([0, 0, 100, 0, 100, 0, 0, 0, 100, 0], float)
    assert np.allclose(curve(err, -err), oracle_curve(err))
    worst = curve(err, err)  # the wrong pixels first
    assert worst[-1] == 100.0 and worst[0] == pytest.approx(30.0)


def test_curve_at_interpolates_between_the_two_neighbouring_densities():
    rng = np.random.default_rng(5)
    values = rng.random(len(DENSITIES)) * 10
    for density in rng.uniform(0.02, 1.0, 20):
        pts = sorted(zip(DENSITIES, values))  # (density, value), increasing density
        if density <= pts[0][0]:
            want = pts[0][1]
        else:
            for (d0, v0), (d1, v1) in zip(pts, pts[1:]):
                if d0 <= density <= d1:
                    want = v0 + (v1 - v0) * (density - d0) / (d1 - d0)
                    break
        assert curve_at(values, density) == pytest.approx(want)
    assert curve_at(values, 0.5) == pytest.approx(values[DENSITIES.index(0.5)])
    with pytest.raises(ValueError, match="differ in length"):
        curve_at(values[:-1], 0.5)


def test_bad_inputs():
    with pytest.raises(ValueError, match="differ"):
        curve(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="no pixels"):
        curve(np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="NaN"):
        curve(np.array([1.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="densities"):
        curve(np.zeros(3), np.zeros(3), (0.0,))
