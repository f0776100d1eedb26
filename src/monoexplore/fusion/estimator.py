"""The state estimator facade (tum_ardrone's state-estimation node, without the bus).

Feed it what arrives -- ``on_navdata``, ``on_altimeter``, ``on_slam``, ``on_cmd`` -- in arrival
order; ask ``predicted_state(now_ns)`` for where the drone will be when a command sent now
acts. Internally (see :mod:`monoexplore.fusion.delay`):

* the *committed* :class:`~monoexplore.fusion.core.FilterCore` advances, in capture-time order,
  only up to the safe horizon (the video stamp, normally), fusing every SLAM pose at its
  capture time; SLAM handling (alignment, scale, rescale) runs there only;
* a *look-ahead* copy adds the queued, newer navdata; a prediction copies it and rolls forward
  through the commands to ``now + control delay``.

Packets with NaNs, that go back in time, or that are older than what was committed are dropped
with a logged warning and counted in :attr:`StateEstimator.rejected`; they never touch the state.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from typing import Any

import numpy as np

from monoexplore.errors import SensorError
from monoexplore.fusion.alignment import Similarity, is_rigid_transform
from monoexplore.fusion.config import AltitudeSource, FusionConfig
from monoexplore.fusion.core import FilterCore, NavSample, wrap
from monoexplore.fusion.delay import (
    CommandHistory,
    MeasurementQueue,
    Pending,
    Stream,
    StreamClock,
    safe_horizon,
)
from monoexplore.fusion.motion_model import clip_command
from monoexplore.fusion.slam_link import EventList, SlamLink, VisionState
from monoexplore.fusion.types import (
    EstimatorMode,
    FilterState,
    FusionEvent,
    S,
    SlamObservation,
    TrackingQuality,
)
from monoexplore.messages import Altimeter, CmdVel, Event, FlightState, Header, Navdata

log = logging.getLogger("monoexplore.fusion")

_COMMANDS_ACT = (FlightState.HOVERING, FlightState.FLYING)  # the AR.Drone ignores them otherwise
_NAV_FIELDS = ("roll_rad", "pitch_rad", "yaw_rad", "vx_mps", "vy_mps", "vz_mps")


def _ms(ms: float) -> int:
    return round(ms * 1e6)


class StateEstimator:
    """EKF + delay compensation + metric scale + SLAM->map alignment (issue 4, items 1-4)."""

    def __init__(self, config: FusionConfig | None = None) -> None:
        self.cfg = config or FusionConfig()
        d = self.cfg.delay
        self._offsets = {Stream.NAVDATA: _ms(d.navdata_stamp_offset_ms),
                         Stream.ALTIMETER: _ms(d.altimeter_stamp_offset_ms),
                         Stream.SLAM: _ms(d.video_stamp_offset_ms)}
        self._timeout_ns = _ms(d.stream_timeout_ms)
        self._max_lag_ns = _ms(d.max_commit_lag_ms)
        self.commands = CommandHistory(_ms(d.control_delay_ms))
        self.queue = MeasurementQueue()
        self.streams = StreamClock()
        self.link = SlamLink(self.cfg)
        self.committed: FilterCore | None = None
        self._ahead: FilterCore | None = None
        self._ahead_valid = False
        self._seq = 0
        self._slam_was_live = False
        self.rejected: Counter[str] = Counter()

    # --- inputs -------------------------------------------------------------------------------

    def on_navdata(self, msg: Navdata) -> list[Event]:
        if not isinstance(msg, Navdata):
            raise SensorError(f"on_navdata expects a Navdata message, got {type(msg).__name__}")
        bad = [f for f in _NAV_FIELDS if not math.isfinite(getattr(msg, f))]
        if bad:
            return self._reject("navdata", msg.header.stamp_ns, f"non-finite {', '.join(bad)}")
        t = msg.header.stamp_ns - self._offsets[Stream.NAVDATA]
        nav = NavSample(t, msg.roll_rad, msg.pitch_rad, msg.yaw_rad, msg.vx_mps, msg.vy_mps,
                        msg.vz_mps, msg.state in _COMMANDS_ACT)
        events = self._accept(Stream.NAVDATA, t, nav)
        if self.cfg.altitude_source is AltitudeSource.NAVDATA and events is not None:
            self.queue.push(t, Stream.ALTIMETER, float(msg.altitude_m))
            self._ahead_valid = False
        return self._advance(events)

    def on_altimeter(self, msg: Altimeter) -> list[Event]:
        if not isinstance(msg, Altimeter):
            raise SensorError(f"on_altimeter expects an Altimeter message, got "
                              f"{type(msg).__name__}")
        if self.cfg.altitude_source is not AltitudeSource.ALTIMETER:
            return []
        t = msg.header.stamp_ns - self._offsets[Stream.ALTIMETER]
        # NaN = no echo (documented), not a corrupt packet: it ends the current baseline.
        return self._advance(self._accept(Stream.ALTIMETER, t, float(msg.range_m)))

    def on_slam(self, obs: SlamObservation) -> list[Event]:
        if not isinstance(obs, SlamObservation):
            raise SensorError(f"on_slam expects a SlamObservation, got {type(obs).__name__}")
        if obs.quality is TrackingQuality.GOOD and not is_rigid_transform(obs.T_slam_cam):
            return self._reject("slam", obs.stamp_ns, "T_slam_cam is not a finite rigid motion")
        t = int(obs.stamp_ns) - self._offsets[Stream.SLAM]
        return self._advance(self._accept(Stream.SLAM, t, obs))

    def on_cmd(self, cmd: CmdVel, stamp_ns: int) -> None:
        """Record a command at the time it was sent to the drone."""
        if not isinstance(cmd, CmdVel):
            raise SensorError(f"on_cmd expects a CmdVel, got {type(cmd).__name__}")
        u = np.array([cmd.linear_x, cmd.linear_y, cmd.linear_z, cmd.angular_z], dtype=float)
        if not np.all(np.isfinite(u)):
            self._reject("cmd", stamp_ns, "non-finite command")
            return
        last = self.commands.last_sent_ns
        if last is not None and stamp_ns < last:
            self._reject("cmd", stamp_ns, f"sent before the previous command ({last} ns)")
            return
        t_act = self.commands.add(stamp_ns, clip_command(u, self.cfg.motion))
        if self._ahead is not None and t_act < self._ahead.t_ns:
            self._ahead_valid = False

    def recalibrate_height(self, height_m: float, stamp_ns: int) -> list[Event]:
        """Thesis §5.3: make the height estimate *and* the SLAM's height agree with
        ``height_m`` (the altimeter's height above the take-off floor): the filter's z moves by
        ``delta_m``, the SLAM->map alignment by ``slam_delta_m``."""
        ahead = self._look_ahead()
        if ahead is None or self.committed is None or not math.isfinite(height_m):
            return []
        dz = float(height_m) - float(ahead.x[2])
        slam = self.link.last_pose
        dz_slam = float(height_m) - float(slam[2]) if slam is not None else dz
        self.committed.shift_height(dz)
        self.link.shift_height(dz_slam)
        self._ahead_valid = False
        return [self._event(FusionEvent.HEIGHT_RECALIBRATED, stamp_ns,
                            {"delta_m": dz, "slam_delta_m": dz_slam})]

    def relocate(self, x: float, y: float, stamp_ns: int, why: str = "",
                 yaw: float | None = None) -> list[Event]:
        """(ours, issue 11) Put the horizontal position at (x, y), and the yaw at ``yaw`` if
        given -- where the metric navdata odometry and the gyro say the drone is, when the
        SLAM's pose is known to be wrong (a rejected alignment, a pose that parted from the
        odometry). The current map's SLAM->map alignment moves with it, so that its poses
        agree with the new estimate; a kept map's alignment does not."""
        ahead = self._look_ahead()
        if ahead is None or self.committed is None or not (
                math.isfinite(x) and math.isfinite(y)
                and (yaw is None or math.isfinite(yaw))):
            return []
        ox, oy = float(ahead.x[0]), float(ahead.x[1])
        dyaw = 0.0 if yaw is None else wrap(yaw - float(ahead.x[S.YAW]))
        # the committed core (a little older) gets the same rigid move about (ox, oy)
        c, s_ = math.cos(dyaw), math.sin(dyaw)
        core = self.committed
        rx, ry = float(core.x[0]) - ox, float(core.x[1]) - oy
        core.shift_xy(x + c * rx - s_ * ry - core.x[0], y + s_ * rx + c * ry - core.x[1])
        vx, vy = float(core.x[3]), float(core.x[4])
        core.x[3], core.x[4] = c * vx - s_ * vy, s_ * vx + c * vy
        if dyaw:
            core.turn_yaw(dyaw)
        # the alignment: the SLAM's last good pose is moved (and turned) onto the new
        # estimate, so that its next poses agree with it (the EKF may have lagged the SLAM)
        lp = self.link.last_pose
        if lp is None:
            self.link.relocate((ox, oy), (float(x), float(y)), dyaw)
        else:
            link_dyaw = 0.0 if yaw is None else wrap(yaw - float(lp[5]))
            self.link.relocate((float(lp[0]), float(lp[1])), (float(x), float(y)), link_dyaw)
        self._ahead_valid = False
        return [self._event(FusionEvent.RELOCATED, stamp_ns, {
            "dx_m": float(x) - ox, "dy_m": float(y) - oy, "dyaw_rad": dyaw, "why": why})]

    def flush(self) -> list[Event]:
        """Commit everything still queued (end of a log replay, or before a shutdown)."""
        if self.committed is None:
            return []
        out: list[Event] = []
        for item in self.queue.pop_until(self.queue.latest_ns or self.committed.t_ns):
            out += self._apply(self.committed, item, commit=True)
        self._ahead_valid = False
        return out

    # --- outputs ------------------------------------------------------------------------------

    def predicted_state(self, now_ns: int) -> FilterState:
        """The state at ``now_ns + control delay`` -- what a command sent now will act on."""
        return self._state_at(now_ns + self.commands.delay_ns, now_ns)

    def state_now(self, now_ns: int) -> FilterState:
        """The state at ``now_ns`` itself: what the drone is doing as a command goes out
        (equal to :meth:`predicted_state` when the control delay is 0)."""
        return self._state_at(now_ns, now_ns)

    def current_state(self, now_ns: int | None = None) -> FilterState:
        """The state at the newest measurement (no look-ahead beyond it)."""
        ahead = self._look_ahead()
        return self._state_at(ahead.t_ns if ahead else 0, now_ns)

    @property
    def slam_to_map(self) -> Similarity | None:
        """The current SLAM->map similarity (convert SLAM map points with ``.apply``)."""
        return self.link.sim

    @property
    def vision_state(self) -> VisionState:
        return self.link.state

    # --- internals ----------------------------------------------------------------------------

    def _reject(self, stream: str, stamp_ns: int, why: str) -> list[Event]:
        self.rejected[stream] += 1
        log.warning("rejected %s packet stamped %d ns: %s", stream, stamp_ns, why)
        return []

    def _accept(self, stream: Stream, t_ns: int, payload: Any) -> list[Event] | None:
        """Queue a packet if it is in order; None if rejected."""
        name = stream.value
        if not self.streams.in_order(stream, t_ns):
            self._reject(name, t_ns, f"out of order (last {self.streams.last_ns[stream]} ns)")
            return None
        if self.committed is not None and t_ns < self.committed.t_ns:
            self.streams.mark(stream, t_ns)  # the stream is alive: hold the horizon for it
            self._reject(name, t_ns, f"older than the committed filter ({self.committed.t_ns} ns)")
            return None
        if self.committed is None and stream is not Stream.NAVDATA:
            self.streams.mark(stream, t_ns)
            return []  # nothing is fused before the first navdata defines the attitude
        if self.committed is None:
            self.committed = FilterCore(self.cfg, t_ns)
            expected = [Stream.SLAM]  # hold the horizon for streams that will come
            if self.cfg.altitude_source is AltitudeSource.ALTIMETER:
                expected.append(Stream.ALTIMETER)
            for s in expected:
                if s not in self.streams.last_ns:
                    self.streams.mark(s, t_ns - 1)
        self.streams.mark(stream, t_ns)
        item = self.queue.push(t_ns, stream, payload)
        ahead = self._ahead
        if stream is Stream.SLAM:
            return []
        if self._ahead_valid and ahead is not None and (item.t_ns, item.rank) > ahead.last_key:
            self._apply(ahead, item, commit=False)  # newest packet: extend the look-ahead
        else:
            self._ahead_valid = False
        return []

    def _advance(self, events: list[Event] | None) -> list[Event]:
        """Commit every queued packet up to the safe horizon, in time order."""
        out = list(events or [])
        if self.committed is None:
            return out
        live = self.streams.live(self._timeout_ns)
        slam_live = Stream.SLAM in live
        if self._slam_was_live and not slam_live and self.link.state is VisionState.FUSING:
            out += self._emit(self.link.lose_frame(), self.streams.newest_ns or 0)
            self.committed.slam_active = False
            self._ahead_valid = False
        self._slam_was_live = slam_live
        horizon = safe_horizon(self.streams, self._timeout_ns, self._max_lag_ns)
        if horizon is None:
            return out
        for item in self.queue.pop_until(horizon):
            out += self._apply(self.committed, item, commit=True)
        self.commands.prune_before(self.committed.t_ns)
        return out

    def _apply(self, core: FilterCore, item: Pending, commit: bool) -> list[Event]:
        core.last_key = (item.t_ns, item.rank)
        if item.stream is Stream.NAVDATA:
            core.apply_navdata(item.payload, self.commands)
        elif item.stream is Stream.ALTIMETER:
            if core.apply_altimeter(item.t_ns, item.payload, self.commands) and commit:
                return [self._event(FusionEvent.ALTIMETER_JUMP, item.t_ns,
                                    {"ground_elevation_m": core.ground_elevation_m})]
        elif commit:
            was = (self.link.state, self.link.sim)
            events = self.link.process(item.t_ns, item.payload, core, self.commands)
            core.slam_active = self.link.state is VisionState.FUSING
            if core.slam_active or (self.link.state, self.link.sim) != was:
                self._ahead_valid = False
            return self._emit(events, item.t_ns)
        return []

    def _emit(self, events: EventList, stamp_ns: int) -> list[Event]:
        return [self._event(name, stamp_ns, detail) for name, detail in events]

    def _event(self, name: FusionEvent, stamp_ns: int, detail: dict[str, Any]) -> Event:
        self._seq += 1
        return Event(Header(self._seq, int(stamp_ns), "map"), str(name), detail)

    def _look_ahead(self) -> FilterCore | None:
        if self.committed is None:
            return None
        if not self._ahead_valid or self._ahead is None:
            ahead = self.committed.copy()
            for item in self.queue:
                if item.stream is not Stream.SLAM:
                    self._apply(ahead, item, commit=False)
            self._ahead, self._ahead_valid = ahead, True
        return self._ahead

    def _state_at(self, t_ns: int, now_ns: int | None) -> FilterState:
        ahead = self._look_ahead()
        if ahead is None:
            cfg0 = FilterCore(self.cfg, t_ns)
            return self._wrap_state(cfg0, EstimatorMode.UNINITIALISED, stale=True)
        core = ahead.copy()
        core.predict_to(max(t_ns, core.t_ns), self.commands)
        last_nav = self.streams.last_ns.get(Stream.NAVDATA)
        stale = (now_ns is not None and last_nav is not None
                 and now_ns - last_nav > _ms(self.cfg.delay.navdata_timeout_ms))
        mode = (EstimatorMode.VISUAL if self.link.state is VisionState.FUSING
                else EstimatorMode.DEAD_RECKONING)
        return self._wrap_state(core, mode, stale)

    def _wrap_state(self, core: FilterCore, mode: EstimatorMode, stale: bool) -> FilterState:
        est = self.link.estimate if self.link.sim is not None else None
        return FilterState(
            stamp_ns=core.t_ns, x=core.x, P=core.P, mode=mode, tracking=self.link.tracking,
            scale=self.link.sim.scale if self.link.sim is not None else None,
            scale_accuracy=est.accuracy if est is not None else 0.5,
            scale_std=est.relative_std if est is not None else None,
            ground_elevation_m=core.ground_elevation_m, altimeter_range_m=core.last_range,
            slam_height_m=None if self.link.last_pose is None else float(self.link.last_pose[2]),
            stale=stale,
        )
