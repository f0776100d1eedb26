"""The closed-form ML scale estimator (Engel et al. 2012): it is the minimum of the likelihood,
recovers a known scale from noisy pairs, rejects outliers, and reports a calibrated spread."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from monoexplore.fusion.config import ScaleConfig
from monoexplore.fusion.scale import (
    ScaleEstimator,
    ScalePair,
    ml_lambda,
    profile_nll,
)

UNWEIGHTED = ScaleConfig(xy_weight=1.0, z_weight=1.0, sigma_slam=0.02, sigma_metric=0.02)


def _paper_formula(sxx: float, syy: float, sxy: float, sx: float, sy: float) -> float:
    """REFERENCES.md's arrangement: s_xx = sy^2 Sxx, s_yy = sx^2 Syy, s_xy = sx sy Sxy."""
    a, b, c = sy**2 * sxx, sx**2 * syy, sx * sy * sxy
    return (a - b + math.copysign(1.0, c) * math.sqrt((a - b) ** 2 + 4 * c * c)) / (
        2 * sy / sx * c)


def _full_nll(lam: float, X: np.ndarray, Y: np.ndarray, sx: float, sy: float) -> float:
    """The likelihood before profiling: minimise over each mu_i numerically-free (closed form
    of the 1-D least squares), as a check on the profile."""
    mu = (lam * sy**2 * X + sx**2 * Y) / (lam**2 * sy**2 + sx**2)
    return float(np.sum((X - lam * mu) ** 2) / sx**2 + np.sum((Y - mu) ** 2) / sy**2)


@given(st.floats(0.05, 20.0), st.floats(0.01, 1.0), st.floats(0.01, 1.0), st.integers(0, 10**6))
@example(0.05, 0.2473202753807748, 0.0546875, 96632)  # sxy near 0: the paper's form cancels
def test_closed_form_is_the_likelihood_minimum(lam_true: float, sx: float, sy: float,
                                               seed: int) -> None:
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(6, 3))
    X, Y = lam_true * mu + sx * rng.normal(size=mu.shape), mu + sy * rng.normal(size=mu.shape)
    sxx, syy, sxy = float(np.sum(X * X)), float(np.sum(Y * Y)), float(np.sum(X * Y))
    lam = ml_lambda(sxx, syy, sxy, sx, sy)
    if sxy <= 0:
        assert lam is None
        return
    best = minimize_scalar(lambda v: _full_nll(v, X, Y, sx, sy), bounds=(1e-6, 1e3),
                           method="bounded", options={"xatol": 1e-10})
    assert lam == pytest.approx(best.x, rel=1e-4)
    assert profile_nll(lam, sxx, syy, sxy, sx, sy) == pytest.approx(
        _full_nll(lam, X, Y, sx, sy), rel=1e-9)
    # the paper's form subtracts nearly equal terms when sxy is small (lam near 0): its
    # rounding is relative to lam's natural size sqrt(sxx / syy), not to lam (hypothesis
    # found lam_true 0.05, sx 0.247, sy 0.055, seed 96632: lam 1.39e-4, off by 6.3e-12)
    assert lam == pytest.approx(_paper_formula(sxx, syy, sxy, sx, sy), rel=1e-9,
                                abs=1e-9 * math.sqrt(sxx / syy))


def test_noise_free_limits_are_the_two_regressions() -> None:
    sxx, syy, sxy = 4.0, 1.2, 2.0
    assert ml_lambda(sxx, syy, sxy, 1.0, 1e-9) == pytest.approx(sxy / syy, rel=1e-6)
    assert ml_lambda(sxx, syy, sxy, 1e-9, 1.0) == pytest.approx(sxx / sxy, rel=1e-6)


def test_no_positive_scale_without_positive_correlation() -> None:
    assert ml_lambda(1.0, 1.0, 0.0, 0.2, 0.01) is None
    assert ml_lambda(1.0, 1.0, -0.5, 0.2, 0.01) is None


def _pairs(rng: np.random.Generator, n: int, scale: float, sx: float, sy: float,
           size: float = 0.5):
    mu = rng.normal(size=(n, 3)) * size
    return [ScalePair(m / scale + rng.normal(0, sx, 3), m + rng.normal(0, sy, 3)) for m in mu]


def test_recovers_a_known_scale_from_noisy_pairs() -> None:
    est = ScaleEstimator(UNWEIGHTED)
    for p in _pairs(np.random.default_rng(0), 40, 2.5, 0.02, 0.02):
        est.add(p)
    e = est.estimate()
    assert e is not None and e.outliers == 0
    assert e.scale == pytest.approx(2.5, rel=3 * e.relative_std)
    assert e.scale == pytest.approx(2.5, rel=0.03)
    assert 0.5 <= e.accuracy <= 1.0


def test_rejects_outlier_pairs() -> None:
    rng = np.random.default_rng(1)
    good = _pairs(rng, 30, 2.5, 0.01, 0.01)
    bad = _pairs(rng, 8, 2.5 * 10.0, 0.001, 0.01, size=1.0)  # e.g. a relocalisation jump
    est = ScaleEstimator(UNWEIGHTED)
    assert all(est.add(p) for p in good)
    n_bad = sum(est.add(p) for p in bad)  # a few are too short to be kept at all
    e = est.estimate()
    assert n_bad >= 4
    assert e is not None and e.outliers == n_bad and e.inliers == len(good)
    assert e.scale == pytest.approx(2.5, rel=0.02)


def test_short_or_anticorrelated_pairs_are_dropped() -> None:
    est = ScaleEstimator(ScaleConfig())
    assert not est.add(ScalePair(np.array([0.0, 0.0, 0.001]), np.array([0.0, 0.0, 0.002])))
    assert not est.add(ScalePair(np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, -0.5])))
    assert len(est) == 0 and est.estimate() is None


def test_altimeter_jump_removes_the_vertical_component() -> None:
    est = ScaleEstimator(UNWEIGHTED)
    pair = ScalePair(np.array([0.4, 0.0, 5.0]), np.array([1.0, 0.0, 0.1]))  # z corrupted
    assert est.add(pair, z_valid=False)
    assert est.estimate().scale == pytest.approx(2.5, rel=1e-3)


def test_reported_spread_matches_the_monte_carlo_spread() -> None:
    rng = np.random.default_rng(2)
    scales, stds = [], []
    for _ in range(300):
        est = ScaleEstimator(UNWEIGHTED)
        for p in _pairs(rng, 8, 2.0, 0.02, 0.02):
            est.add(p)
        e = est.estimate()
        scales.append(e.scale)
        stds.append(e.relative_std)
    empirical = np.std(scales) / np.mean(scales)
    assert abs(np.mean(scales) / 2.0 - 1.0) < 0.01
    assert empirical == pytest.approx(np.median(stds), rel=0.25)


def test_accuracy_grows_with_motion() -> None:
    est = ScaleEstimator(ScaleConfig())
    accuracies = []
    for p in _pairs(np.random.default_rng(4), 30, 1.0, 0.002, 0.002, size=0.1):
        est.add(p)
        accuracies.append(est.estimate().accuracy)
    assert accuracies[0] < accuracies[-1] <= 1.0
    assert all(a >= 0.5 for a in accuracies)
