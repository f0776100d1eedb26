"""The estimator facade end to end on a synthetic flight: SLAM->map alignment, metric scale and
rescale events, dead reckoning through a vision loss, the desk-edge altimeter jump, a new SLAM
map, and the altitude recalibration."""

from __future__ import annotations

import numpy as np
import pytest

from _synth_drone import MS, SynthConfig, SynthDrone, feed
from monoexplore.fusion import EstimatorMode, FusionConfig, FusionEvent, StateEstimator
from monoexplore.fusion.config import ProcessNoise, VelocityFrame
from monoexplore.fusion.core import wrap
from monoexplore.fusion.types import S, TrackingQuality
from monoexplore.messages import CmdVel

CFG = FusionConfig(velocity_frame=VelocityFrame.BODY)  # the synthetic flow is body-frame
#: a hovering AR.Drone is calmer than the NEES tests' noise; SLAM ~2 cm (PTAM at 1-3 m depth)
CALM = ProcessNoise(accel_xy_mps2=0.1, accel_z_mps2=0.1, attitude_rate_radps=0.05,
                    yaw_accel_radps2=0.2)


def _sc(seed: int, **kw) -> SynthConfig:
    return SynthConfig(seed=seed, sigma_slam_pos_m=0.02, process=CALM, **kw)


def _bob(k: int) -> CmdVel:
    """3 s up, 3 s down at ~0.25 m/s (tum_ardrone: vertical motion settles the scale)."""
    return CmdVel(linear_z=0.25 if (k // 150) % 2 == 0 else -0.125)


def _fly(sc: SynthConfig, seconds: float, plan=_bob, est: StateEstimator | None = None,
         probe=None, drone: SynthDrone | None = None):
    """Fly ``plan`` for ``seconds`` (a new drone of ``sc``, or go on with ``drone``)."""
    d = drone or SynthDrone(sc)
    est = est or StateEstimator(CFG)
    events = []
    for k in range(int(seconds / 0.02)):
        cmd = plan(k)
        d.send(cmd)
        est.on_cmd(cmd, d.t_ns)
        events += feed(est, d.spin(20 * MS))
        if probe is not None:
            probe(d, est, k)
    return d, est, events


def _names(events) -> list[str]:
    return [e.name for e in events]


def test_aligns_and_recovers_the_metric_scale() -> None:
    d, est, events = _fly(_sc(11), 24.0)
    names = _names(events)
    assert names[0] == FusionEvent.ALIGNED
    assert names.count(FusionEvent.RESCALE) >= 3
    st = est.current_state(d.t_ns)
    assert st.mode is EstimatorMode.VISUAL and st.tracking_good
    assert abs(st.scale / d.cfg.slam_scale - 1.0) < 0.03
    assert abs(st.scale / d.cfg.slam_scale - 1.0) < 3 * st.scale_std < 0.1
    assert st.scale_accuracy > 0.65
    assert np.linalg.norm(st.position - d.truth_at(st.stamp_ns)[:3]) < 0.1
    for e in events:
        if e.name == FusionEvent.RESCALE:
            assert e.detail["new_scale"] == pytest.approx(e.detail["old_scale"] * e.detail["ratio"])
            truth = d.truth_at(e.header.stamp_ns)[:3]  # fixed point = where the drone was
            assert np.linalg.norm(np.array(e.detail["fixed_point"]) - truth) < 0.3


def test_map_points_follow_the_rescale_about_the_fixed_point() -> None:
    d, est, _ = _fly(_sc(12), 12.0)
    G = est.slam_to_map
    p_true = np.array([[2.0, 1.0, 0.5], [-1.0, 3.0, 1.5]])
    s, R, t = d.G
    p_slam = (p_true - t) @ R / s
    assert np.allclose(G.apply(p_slam), p_true, atol=0.1)


def test_vision_loss_dead_reckons_and_recovers() -> None:
    lost = (10.0, 13.0)
    sc = _sc(13, vision=lambda t: (TrackingQuality.LOST if lost[0] <= t < lost[1]
                                                else TrackingQuality.GOOD))
    err: dict[str, float] = {}
    modes = set()

    def probe(d, est, k) -> None:
        st = est.current_state(d.t_ns)
        e = float(np.linalg.norm(st.position - d.truth_at(st.stamp_ns)[:3]))
        t = d.t_ns * 1e-9
        if abs(t - lost[0]) < 0.011:
            err["start"] = e
        if abs(t - (lost[1] - 0.02)) < 0.011:
            err["end"] = e
        if lost[0] + 0.2 < t < lost[1]:
            modes.add(st.mode)

    d, est, events = _fly(sc, 16.0, probe=probe)
    names = _names(events)
    i = names.index(FusionEvent.VISION_LOST)
    assert names[i + 1] == FusionEvent.DEAD_RECKONING
    assert FusionEvent.VISION_REGAINED in names[i:]
    lost_at = events[i].header.stamp_ns * 1e-9
    assert lost[0] <= lost_at < lost[0] + 0.05  # stamped with the first LOST frame's capture
    assert modes == {EstimatorMode.DEAD_RECKONING}
    assert err["end"] - err["start"] < 0.3  # 3 s on navdata alone
    assert est.current_state(d.t_ns).mode is EstimatorMode.VISUAL


def test_a_silent_camera_also_means_dead_reckoning() -> None:
    sc = _sc(14)
    d, est, _ = _fly(sc, 8.0)
    assert est.current_state(d.t_ns).mode is EstimatorMode.VISUAL
    d.cfg.video_rate_hz = 1e-3  # the camera stops delivering frames
    d._next["video"] = d.t_ns + 10**15
    events = []
    for _ in range(50):
        events += feed(est, d.spin(20 * MS))
    assert FusionEvent.VISION_LOST in _names(events)
    assert est.current_state(d.t_ns).mode is EstimatorMode.DEAD_RECKONING


def test_desk_edge_jump_is_rejected() -> None:
    """Flying forward over a 0.75 m desk: the range drops by 0.75 m in one step; the height
    estimate must not follow it, and the ground under the drone is now the desk top."""
    desk = lambda x, y: 0.75 if x > 0.6 else 0.0  # noqa: E731
    sc = _sc(15, floor=desk, start_height_m=1.5,
                     vision=lambda t: TrackingQuality.LOST)  # the altimeter alone
    worst = [0.0]

    def probe(d, est, k) -> None:
        st = est.current_state(d.t_ns)
        worst[0] = max(worst[0], abs(st.position[2] - d.truth_at(st.stamp_ns)[2]))

    plan = lambda k: CmdVel(linear_x=0.15 if 100 <= k < 175 else 0.0)  # noqa: E731
    d, est, events = _fly(sc, 10.0, plan=plan, probe=probe)
    assert d.truth_at(d.t_ns)[0] > 0.8, "the flight must cross the desk edge"
    jumps = [e for e in events if e.name == FusionEvent.ALTIMETER_JUMP]
    assert len(jumps) == 1
    assert jumps[0].detail["ground_elevation_m"] == pytest.approx(0.75, abs=0.05)
    assert worst[0] < 0.06
    st = est.current_state(d.t_ns)
    assert st.ground_elevation_m == pytest.approx(0.75, abs=0.05)
    assert st.altimeter_range_m + st.ground_elevation_m == pytest.approx(st.position[2], abs=0.05)


def test_a_new_slam_map_is_aligned_again() -> None:
    d, est, events = _fly(_sc(16, remap_at_s=9.0), 20.0)
    names = _names(events)
    i = names.index(FusionEvent.MAP_RESET)
    assert FusionEvent.ALIGNED in names[i:]
    assert events[i].header.stamp_ns >= 9.0e9
    st = est.current_state(d.t_ns)
    assert st.mode is EstimatorMode.VISUAL
    assert abs(st.scale / (0.6 * d.cfg.slam_scale) - 1.0) < 0.05
    assert np.linalg.norm(st.position - d.truth_at(st.stamp_ns)[:3]) < 0.15


def test_relocalising_back_into_a_known_map_takes_its_alignment_back() -> None:
    """Issue 11: the atlas relocalises into the first map again (map id 1 -> 0): that map's
    frame and scale never changed, so its alignment returns at once, with no new climb."""
    d, est, events = _fly(_sc(16, remap_at_s=9.0, return_at_s=16.0), 20.0,
                          plan=lambda k: _bob(k) if k < 16 / 0.02 else CmdVel())
    resets = [e for e in events if e.name == FusionEvent.MAP_RESET]
    assert [e.detail["known_map"] for e in resets] == [False, True]
    back = events.index(resets[1])
    aligned = next(e for e in events[back:] if e.name == FusionEvent.ALIGNED)
    assert aligned.detail["restored"] and aligned.header.stamp_ns == resets[1].header.stamp_ns
    st = est.current_state(d.t_ns)
    assert st.mode is EstimatorMode.VISUAL  # fusing again on the old map, hovering
    assert abs(st.scale / d.cfg.slam_scale - 1.0) < 0.05
    assert np.linalg.norm(st.position - d.truth_at(st.stamp_ns)[:3]) < 0.15


def test_recalibrate_height_pulls_a_wrong_slam_height_back() -> None:
    """A SLAM alignment that is 0.6 m too low drags the estimate down against the altimeter
    (thesis §5.3); recalibrating to the altimeter moves the estimate and the alignment back."""
    d = SynthDrone(_sc(17))
    est = StateEstimator(CFG)

    def fly(seconds: float) -> list:
        return _fly(d.cfg, seconds, est=est, drone=d)[2]

    fly(8.0)
    t_good = est.slam_to_map.t.copy()
    est.link.shift_height(-0.6)  # corrupt the alignment
    fly(2.0)
    st = est.current_state(d.t_ns)
    altimeter_height = st.altimeter_range_m + st.ground_elevation_m
    assert abs(st.slam_height_m - altimeter_height) > 0.3  # what thesis §5.3 checks
    assert abs(st.position[2] - altimeter_height) < 0.1  # the altimeter out-votes SLAM here
    (ev,) = est.recalibrate_height(altimeter_height, d.t_ns)
    assert ev.name == FusionEvent.HEIGHT_RECALIBRATED and ev.detail["slam_delta_m"] > 0.3
    fly(2.0)
    st = est.current_state(d.t_ns)
    assert abs(st.slam_height_m - st.altimeter_range_m - st.ground_elevation_m) < 0.1
    assert abs(st.position[2] - d.truth_at(st.stamp_ns)[2]) < 0.05
    assert abs(est.slam_to_map.t[2] - t_good[2]) < 0.1


@pytest.mark.parametrize("dyaw", [0.0, 0.6])
def test_relocate_moves_the_estimate_and_the_current_alignment_together(dyaw: float) -> None:
    """(issue 11) A SLAM alignment that is 1.3 m (and 0.6 rad) off drags the estimate with it;
    relocating to where the drone is (the odometry's and the gyro's answer) moves the
    estimate and the alignment, so that the SLAM's next poses agree with it instead of
    pulling it back."""
    d = SynthDrone(_sc(18))
    est = StateEstimator(CFG)

    def fly(seconds: float) -> list:
        return _fly(d.cfg, seconds, est=est, drone=d)[2]

    fly(8.0)
    st = est.current_state(d.t_ns)
    here = (float(st.position[0]), float(st.position[1]))
    est.link.relocate(here, (here[0] + 1.2, here[1] - 0.5), dyaw)  # corrupt the alignment
    fly(3.0)
    st = est.current_state(d.t_ns)
    truth = d.truth_at(st.stamp_ns)
    assert np.linalg.norm(st.position[:2] - truth[:2] - (1.2, -0.5)) < 0.15  # followed it
    yaw_err = wrap(st.yaw - truth[S.YAW])
    assert abs(yaw_err - dyaw) < 0.2  # most of the way (the gyro holds it back a little)
    (ev,) = est.relocate(float(truth[0]), float(truth[1]), d.t_ns, "test",
                         float(truth[S.YAW]))
    assert ev.name == FusionEvent.RELOCATED and ev.detail["why"] == "test"
    assert np.hypot(ev.detail["dx_m"] + 1.2, ev.detail["dy_m"] - 0.5) < 0.15
    assert abs(ev.detail["dyaw_rad"] + yaw_err) < 0.02
    fly(3.0)  # the SLAM goes on tracking: its poses now land where the drone is
    st = est.current_state(d.t_ns)
    truth = d.truth_at(st.stamp_ns)
    assert np.linalg.norm(st.position[:2] - truth[:2]) < 0.1
    assert abs(wrap(st.yaw - truth[S.YAW])) < 0.03
    assert st.mode is EstimatorMode.VISUAL
    assert est.relocate(float("nan"), 0.0, d.t_ns) == []  # nothing moves on a bad target
