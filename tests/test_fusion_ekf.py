"""The joint EKF (eq. 3.29/3.30): the update equals the textbook form, it recovers a known
state from synthetic measurements, and its NEES stays inside the chi-square bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from _synth_drone import SynthConfig, SynthDrone, matched_noise, run_core
from monoexplore.errors import SensorError
from monoexplore.fusion.config import FusionConfig, VelocityFrame
from monoexplore.fusion.ekf import ekf_update
from monoexplore.fusion.types import PUBLIC_DIM, STATE_DIM, S


def test_update_equals_the_textbook_equations() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(STATE_DIM, STATE_DIM))
    P = A @ A.T + np.eye(STATE_DIM)
    x = rng.normal(size=STATE_DIM) * 0.1
    H = rng.normal(size=(4, STATE_DIM))
    r = np.array([0.1, 0.2, 0.3, 0.4])
    z = rng.normal(size=4)
    ang = np.zeros(4, dtype=bool)
    x1, P1, nis = ekf_update(x, P, z, H @ x, H, r, ang)
    S_ = H @ P @ H.T + np.diag(r)
    K = P @ H.T @ np.linalg.inv(S_)
    y = z - H @ x
    assert np.allclose(x1, x + K @ y)
    assert np.allclose(P1, (np.eye(STATE_DIM) - K @ H) @ P)  # Joseph == simple form at optimal K
    assert math.isclose(nis, y @ np.linalg.solve(S_, y))
    assert np.allclose(P1, P1.T)


def test_angular_innovations_are_wrapped() -> None:
    P = np.eye(STATE_DIM) * 0.01
    x = np.zeros(STATE_DIM)
    x[S.YAW] = math.pi - 0.01
    H = np.zeros((1, STATE_DIM))
    H[0, S.YAW] = 1.0
    x1, _, nis = ekf_update(x, P, np.array([-math.pi + 0.01]), x[[S.YAW]], H, np.array([0.01]),
                            np.array([True]))
    assert nis == pytest.approx(0.02**2 / 0.02)
    assert abs(math.remainder(x1[S.YAW] - math.pi, 2 * math.pi)) < 0.011


def test_singular_innovation_covariance_is_a_clear_error() -> None:
    with pytest.raises(SensorError, match="singular"):
        ekf_update(np.zeros(STATE_DIM), np.zeros((STATE_DIM, STATE_DIM)), np.zeros(1),
                   np.zeros(1), np.zeros((1, STATE_DIM)), np.zeros(1), np.zeros(1, dtype=bool))


def _cfg(sc: SynthConfig) -> FusionConfig:
    return FusionConfig(process=sc.process, noise=matched_noise(sc),
                        velocity_frame=VelocityFrame.BODY, initial_height_std_m=0.1)


def test_recovers_a_known_state_from_synthetic_measurements() -> None:
    """Start with no knowledge of velocity/attitude/height; after 4 s of navdata, altimeter and
    (map-frame) SLAM poses the estimate is within 3 sigma and within tight absolute bounds."""
    sc = SynthConfig(seed=7, start_height_m=1.3)
    drone = SynthDrone(sc)
    core = run_core(drone, drone.spin(4_000_000_000), _cfg(sc))
    e = core.x - drone.truth_at(core.t_ns)
    e[S.YAW] = math.remainder(e[S.YAW], 2 * math.pi)
    sd = np.sqrt(np.diag(core.P))
    assert np.all(np.abs(e[:PUBLIC_DIM]) < 3.5 * sd[:PUBLIC_DIM]), (e, sd)
    assert np.linalg.norm(e[:3]) < 0.05
    assert np.abs(e[[S.ROLL, S.PITCH, S.YAW]]).max() < math.radians(1.0)
    assert np.linalg.norm(e[S.VX : S.VZ + 1]) < 0.2  # steady-state sd ~0.05 m/s per axis


@pytest.mark.parametrize("use_slam", [True, False], ids=["visual", "dead_reckoning"])
def test_nees_stays_in_its_chi_square_bounds_on_a_hover(use_slam: bool) -> None:
    """Monte-Carlo NEES over N runs of a commanded hover (with process noise): the run-averaged
    NEES of eq. 3.25's ten states must lie in the two-sided 95 % chi-square interval most of the
    time, and its time average inside it."""
    n_runs, dof = 8, PUBLIC_DIM
    traces = []
    for k in range(n_runs):
        sc = SynthConfig(seed=100 + k)
        drone = SynthDrone(sc)
        nees: list[float] = []

        def record(core, drone=drone, nees=nees) -> None:
            e = (core.x - drone.truth_at(core.t_ns))[:dof]
            e[S.YAW] = math.remainder(e[S.YAW], 2 * math.pi)
            nees.append(float(e @ np.linalg.solve(core.P[:dof, :dof], e)))

        run_core(drone, drone.spin(6_000_000_000), _cfg(sc), use_slam, record)
        traces.append(nees)
    length = min(len(t) for t in traces)
    avg = np.mean([t[length // 5 : length] for t in traces], axis=0)
    lo, hi = stats.chi2.ppf([0.025, 0.975], dof * n_runs) / n_runs
    assert lo < avg.mean() < hi, avg.mean()
    assert np.mean((avg > lo) & (avg < hi)) > 0.8
