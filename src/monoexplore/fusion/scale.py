"""Metric scale of the monocular map: the closed-form maximum-likelihood estimator of
Engel, Sturm, Cremers (IROS 2012), as tum_ardrone uses it.

Model. Each pair is a displacement over a 2-3 s interval measured twice: ``x_i`` by the SLAM
(its own units) and ``y_i`` metrically (navdata velocities / altimeter), both ``~ mu_i``, the
true metric displacement::

    x_i = lam * mu_i + N(0, sigma_x^2 I),      y_i = mu_i + N(0, sigma_y^2 I)

so ``lam`` is SLAM units per metre and the published scale (metres per SLAM unit) is ``1/lam``.

Derivation (ours; it reproduces the paper's closed form). The negative log-likelihood is
``sum |x_i - lam mu_i|^2 / sigma_x^2 + |y_i - mu_i|^2 / sigma_y^2``. Minimising over each
``mu_i`` first (a 1-D least squares) leaves the profile

    L(lam) = (Sxx - 2 lam Sxy + lam^2 Syy) / (sigma_x^2 + lam^2 sigma_y^2),

``Sxx = sum|x|^2, Syy = sum|y|^2, Sxy = sum x.y``. ``dL/dlam = 0`` is the quadratic (the cubic
terms cancel) ``sigma_y^2 Sxy lam^2 + (sigma_x^2 Syy - sigma_y^2 Sxx) lam - sigma_x^2 Sxy = 0``;
with ``s_xx = sigma_y^2 Sxx``, ``s_yy = sigma_x^2 Syy``, ``s_xy = sigma_x sigma_y Sxy``:

    lam* = (s_xx - s_yy + sign(s_xy) sqrt((s_xx - s_yy)^2 + 4 s_xy^2)) / (2 sigma_x^-1 sigma_y s_xy)

-- the paper's formula, with ``sigma_x`` the SLAM and ``sigma_y`` the metric noise. The two
roots have opposite signs (product ``-sigma_x^2/sigma_y^2``); the minimum of ``L`` is the root
with the sign of ``Sxy``, so a non-positive ``Sxy`` has no physical (positive) scale and is
refused. Limits: ``sigma_y -> 0`` gives ``Sxy/Syy`` (regress x on y), ``sigma_x -> 0`` gives
``Sxx/Sxy``. tum_ardrone's ``computeEstimator`` returns ``1/lam*`` rearranged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monoexplore.fusion.config import ScaleConfig


def ml_lambda(sxx: float, syy: float, sxy: float, sigma_x: float, sigma_y: float) -> float | None:
    """The ML ``lam*`` (SLAM units per metre) from the sums; None when ``Sxy <= 0``.

    Evaluated without cancellation: for ``a = s_xx - s_yy < 0`` the root is rewritten as
    ``2 sigma_x^2 Sxy / (sqrt(D) - a)``.
    """
    if not sxy > 0.0:
        return None
    a = sigma_y**2 * sxx - sigma_x**2 * syy
    root = math.sqrt(a * a + 4.0 * (sigma_x * sigma_y * sxy) ** 2)
    if a >= 0.0:
        return (a + root) / (2.0 * sigma_y**2 * sxy)
    return 2.0 * sigma_x**2 * sxy / (root - a)


def profile_nll(lam: float, sxx: float, syy: float, sxy: float, sigma_x: float,
                sigma_y: float) -> float:
    """``L(lam)`` above (twice the negative log-likelihood, up to a constant)."""
    return (sxx - 2.0 * lam * sxy + lam * lam * syy) / (sigma_x**2 + lam * lam * sigma_y**2)


def lambda_std(lam: float, sxx: float, syy: float, sxy: float, sigma_x: float,
               sigma_y: float) -> float:
    """1-sigma of ``lam*`` from the curvature of ``L`` (Fisher information: var = 2 / L'').

    Only as good as the configured sigmas (tum_ardrone's are weights, not noise levels), so
    :class:`ScaleEstimator` prefers :func:`jackknife_std` once it has three pairs."""
    h = 1e-4 * lam
    f = [profile_nll(lam + k * h, sxx, syy, sxy, sigma_x, sigma_y) for k in (-1, 0, 1)]
    curv = (f[0] - 2.0 * f[1] + f[2]) / (h * h)
    return math.sqrt(2.0 / curv) if curv > 0 else math.inf


def jackknife_std(X: np.ndarray, Y: np.ndarray, sigma_x: float, sigma_y: float) -> float:
    """Leave-one-pair-out jackknife 1-sigma of ``lam*`` -- calibrated by the data themselves.

    ``sqrt((n-1)/n * sum (lam_(i) - mean)^2)``; the sums make each re-estimate O(1)."""
    xx, yy, xy = np.sum(X * X, axis=1), np.sum(Y * Y, axis=1), np.sum(X * Y, axis=1)
    tx, ty, txy = xx.sum(), yy.sum(), xy.sum()
    loo = [ml_lambda(tx - a, ty - b, txy - c, sigma_x, sigma_y)
           for a, b, c in zip(xx, yy, xy, strict=True)]
    if any(v is None for v in loo):
        return math.inf
    v = np.asarray(loo, dtype=float)
    n = len(v)
    return float(math.sqrt((n - 1) / n * np.sum((v - v.mean()) ** 2)))


@dataclass(frozen=True)
class ScalePair:
    """One displacement measured by SLAM (``slam``, SLAM units, map axes) and metrically."""

    slam: np.ndarray
    metric: np.ndarray


@dataclass(frozen=True)
class ScaleEstimate:
    scale: float  # metres per SLAM unit (= 1 / lam)
    accuracy: float  # tum_ardrone's 0.5 (no information) ... 1
    relative_std: float  # 1-sigma of the scale / scale (jackknife; Fisher below 3 pairs)
    inliers: int
    outliers: int


def weighted(v: np.ndarray, cfg: ScaleConfig) -> np.ndarray:
    """tum_ardrone's weighting: z x 3, x/y x 0.05 (the altimeter dominates)."""
    return np.asarray(v, dtype=float) * np.array([cfg.xy_weight, cfg.xy_weight, cfg.z_weight])


class ScaleEstimator:
    """Collects pairs, rejects outliers around the median single-pair estimate, and solves
    the ML estimator on the inliers."""

    def __init__(self, cfg: ScaleConfig, initial_scale: float | None = None) -> None:
        self.cfg = cfg
        self.initial_scale = initial_scale
        self._x: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._lam: list[float] = []

    def __len__(self) -> int:
        return len(self._x)

    def add(self, pair: ScalePair, z_valid: bool = True) -> bool:
        """Add a pair (weighted; z zeroed if the altimeter jumped inside the interval).

        Returns False (pair dropped) if either weighted displacement is shorter than
        ``min_pair_norm`` or the single-pair estimate is not positive."""
        x, y = weighted(pair.slam, self.cfg), weighted(pair.metric, self.cfg)
        if not z_valid:
            x[2] = y[2] = 0.0
        if min(np.linalg.norm(x), np.linalg.norm(y)) < self.cfg.min_pair_norm:
            return False
        lam = ml_lambda(x @ x, y @ y, x @ y, self.cfg.sigma_slam, self.cfg.sigma_metric)
        if lam is None:
            return False
        self._x.append(x)
        self._y.append(y)
        self._lam.append(lam)
        return True

    def inlier_mask(self) -> np.ndarray:
        lam = np.asarray(self._lam)
        if len(lam) >= self.cfg.min_pairs_for_median:
            ref = float(np.median(lam))
        elif self.initial_scale is not None:
            ref = 1.0 / self.initial_scale
        else:
            return np.ones(len(lam), dtype=bool)
        f = self.cfg.outlier_factor
        return (lam > ref * f) & (lam < ref / f)

    def estimate(self) -> ScaleEstimate | None:
        """The ML scale over the inliers, or None with no usable pair."""
        if not self._x:
            return None
        keep = self.inlier_mask()
        if not keep.any():
            return None
        X, Y = np.asarray(self._x)[keep], np.asarray(self._y)[keep]
        sxx, syy, sxy = float(np.sum(X * X)), float(np.sum(Y * Y)), float(np.sum(X * Y))
        sx, sy = self.cfg.sigma_slam, self.cfg.sigma_metric
        lam = ml_lambda(sxx, syy, sxy, sx, sy)
        if lam is None:
            return None
        scale = 1.0 / lam
        accuracy = 0.5 + 0.5 * min(1.0, max(0.0, sxy * scale / 4.0))
        if len(X) >= 3:
            rel = jackknife_std(X, Y, sx, sy) / lam
        else:
            rel = lambda_std(lam, sxx, syy, sxy, sx, sy) / lam
        return ScaleEstimate(scale, accuracy, rel, int(keep.sum()), int((~keep).sum()))
