"""``monoexplore bench station-load`` (issue 14 item 5): the ground station under load beside
a REAL simulated mission, against the bound of ``docs/station.md``.

Two missions of the same room, seed and flight length, each in a fresh process of its own
(spawned: its own GL context, its own peak RSS, no warm-up carried from one to the other),
each the live station of ``monoexplore station`` (:class:`~monoexplore.station.live.LiveSession`
served by :class:`~monoexplore.station.app.StationApp`, default station config on a free
port), flown as the operator's browser flies it: ``takeoff`` over a WebSocket with the
session token at a fixed simulated time on the ground, ``start`` as soon as the mission is
ready (autoInit done), measured for ``seconds`` of flight, then landed by the station's own
shutdown path (the Ctrl-C landing).

- ``no_viewers``: the mission and the station, no viewer.
- ``viewers``: the same, plus ``viewers`` clients in a process of their own (as browsers are)
  that connect with no token or a wrong one, read the hello and three payloads, send a
  ``takeoff`` with a wrong token and drop, in a loop (:func:`~monoexplore.bench.
  station_clients.churning_viewers`), and one client that completes the handshake and never
  reads; all started on the ground, before the take-off, and churning through the flight.

Measured in each: the wall time of every mission tick during the flight (``Mission.tick``,
the same span as the live session's own ``tick_ms``), the process's peak RSS, every request
and result on ``/ground/command`` (what the mission itself received and answered, sorted by
client: the operator's connections are known, every other station client is a viewer) and
the station's connections once the viewers stopped. The bound is then evaluated
(:func:`evaluate_bound`): median tick within 2 ms of the no-viewer run, the 99th percentile
against one control period, peak RSS growth < 100 MB, no viewer command authorised or
accepted, the server back to the stalled connection alone (whose buffered bytes stay within
``write_limit_bytes`` + one payload + 4 KiB).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import resource
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from monoexplore.eval.report import atomic_write

MEDIAN_MARGIN_MS = 2.0  # docs/station.md "Bound": median within 2 ms of the run without clients
RSS_GROWTH_MB = 100.0  # docs/station.md "Under load": peak RSS grows by < 100 MB
BUFFER_SLACK_BYTES = 4096  # write_limit + one payload + 4 KiB for the stalled client
GROUND_VIEWERS_S = 1.0  # simulated time on the ground when the viewers (if any) start
GROUND_TAKEOFF_S = 3.0  # simulated time on the ground when the operator takes off
SETTLE_S = 1.0  # wall time after the viewers stopped before the connections are counted
PAYLOAD_KINDS = ("telemetry", "log", "camera", "map", "cloud")


# --- pure: statistics, the command tally, the bound, the table ----------------------------
@dataclass(frozen=True)
class TickStats:
    """Wall milliseconds per mission tick."""

    ticks: int
    median_ms: float | None
    p95_ms: float | None
    p99_ms: float | None
    max_ms: float | None

    @classmethod
    def of(cls, ms: Sequence[float] | np.ndarray) -> TickStats:
        a = np.asarray(ms, dtype=float)
        if a.size == 0:
            return cls(0, None, None, None, None)
        p50, p95, p99 = (round(float(v), 3) for v in np.percentile(a, [50, 95, 99]))
        return cls(int(a.size), p50, p95, p99, round(float(a.max()), 3))


def window_ticks(ticks: Iterable[tuple[int, float]], start_ns: int | None,
                 seconds: float) -> list[float]:
    """The tick costs (ms) whose simulated stamp is in ``[start_ns, start_ns + seconds)``."""
    if start_ns is None:
        return []
    end = start_ns + round(seconds * 1e9)
    return [ms for t, ms in ticks if start_ns <= t < end]


@dataclass(frozen=True)
class CommandTally:
    """What the mission received on ``/ground/command``, by client kind."""

    operator_received: int
    operator_accepted: int
    viewer_received: int
    viewer_authorised: int  # requests from a viewer marked authorised (must be 0)
    viewer_accepted: int  # results that accepted a viewer's request (must be 0)
    other_received: int  # e.g. the CLI's landing at shutdown


def tally_commands(requests: Iterable[tuple[int, dict]], results: Iterable[dict],
                   operator_clients: set[str]) -> CommandTally:
    """``requests``: (seq, detail) of every ``operator_command`` event; ``results``: the
    details of every ``command_result``. A station request from a client the operator did not
    open is a viewer's, whatever its token (the operator connects from an address of its own,
    :data:`~monoexplore.bench.station_clients.OPERATOR_SOURCE`, so that a viewer reusing one
    of its closed ports is still a viewer)."""
    accepted = {int(r["request_seq"]) for r in results if r.get("accepted")}
    n: Counter[str] = Counter()
    for seq, d in requests:
        if d.get("source") != "station":
            n["other"] += 1
            continue
        who = "operator" if d.get("client") in operator_clients else "viewer"
        n[who] += 1
        n[f"{who}_accepted"] += seq in accepted
        if who == "viewer":
            n["viewer_authorised"] += bool(d.get("authorised"))
    return CommandTally(n["operator"], n["operator_accepted"], n["viewer"],
                        n["viewer_authorised"], n["viewer_accepted"], n["other"])


@dataclass(frozen=True)
class LoadRun:
    """One mission with the station (and, in the loaded run, its viewers)."""

    name: str
    viewers: int
    stalled_client: bool
    tick: TickStats
    flight_s: float
    wall_s: float  # wall time of the measured flight
    realtime_factor: float | None  # simulated / wall seconds over the measured flight
    peak_rss_mb: float
    peak_rss_before_takeoff_mb: float
    viewer_sessions: int  # viewer connections that got their hello
    viewer_errors: dict[str, int]  # failed viewer sessions by exception
    viewer_pause_s: float  # each viewer's pause between two sessions (0: none)
    process_cpu_s: float  # the mission + station process's CPU during the measured flight
    viewer_process_cpu_s: float | None  # the viewers' own process (a browser's share)
    load_average: tuple[float, float]  # the machine's 1-min load at take-off, at the end
    commands: CommandTally
    server_connections_end: int  # after the viewers stopped (the stalled one stays)
    stalled_buffered_bytes: int | None
    stalled_buffer_bound_bytes: int | None
    takeoff_sim_s: float | None  # simulated time of the take-off (comm.executive.takeoff_ns)
    start_flight_s: float | None  # flight time at which START was accepted (None: never)
    final_phase: str
    keyframes: int
    tracking_losses: int
    failure: str | None = None
    operator_replies: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoadRun:
        d = dict(d)
        d["tick"], d["commands"] = TickStats(**d["tick"]), CommandTally(**d["commands"])
        d["load_average"] = tuple(d["load_average"])
        return cls(**d)


@dataclass(frozen=True)
class LoadBound:
    """The bound of ``docs/station.md`` on the two runs (loaded vs without viewers)."""

    period_ms: float
    median_delta_ms: float | None
    median_within_2ms: bool
    p99_ms_without_viewers: float | None
    p99_ms_with_viewers: float | None
    p99_delta_ms: float | None
    p99_under_period: bool  # the doc's literal bound, on the loaded run
    p99_under_period_without_viewers: bool  # the same on the run without viewers
    rss_growth_mb: float
    rss_growth_under_100mb: bool
    no_viewer_command_authorised: bool
    no_viewer_command_accepted: bool
    viewer_commands_reached_the_mission: bool  # else "never authorised" proves nothing
    connections_back_to_stalled: bool
    stalled_buffer_within_bound: bool | None
    station_bound_kept: bool  # all of the above but the two p99 ones (see the module doc)


def evaluate_bound(base: LoadRun, loaded: LoadRun, period_ms: float) -> LoadBound:
    """The bound on ``loaded`` against ``base`` (pure). The p99 comparison with one period is
    reported for both runs: the real mission's own p99 (SLAM, rendering, planning in the
    same loop) may exceed a period without any viewer, which is not the station's doing."""
    m0, m1 = base.tick.median_ms, loaded.tick.median_ms
    dm = None if m0 is None or m1 is None else round(m1 - m0, 3)
    p0, p1 = base.tick.p99_ms, loaded.tick.p99_ms
    dp = None if p0 is None or p1 is None else round(p1 - p0, 3)
    growth = round(loaded.peak_rss_mb - base.peak_rss_mb, 1)
    expected_conns = 1 if loaded.stalled_client else 0
    buf_ok = (None if loaded.stalled_buffered_bytes is None
              or loaded.stalled_buffer_bound_bytes is None
              else loaded.stalled_buffered_bytes <= loaded.stalled_buffer_bound_bytes)
    c = loaded.commands
    checks = {
        "median_within_2ms": dm is not None and dm <= MEDIAN_MARGIN_MS,
        "rss_growth_under_100mb": growth < RSS_GROWTH_MB,
        "no_viewer_command_authorised": c.viewer_authorised == 0
        and base.commands.viewer_authorised == 0,
        "no_viewer_command_accepted": c.viewer_accepted == 0
        and base.commands.viewer_accepted == 0,
        "viewer_commands_reached_the_mission": loaded.viewers == 0 or c.viewer_received > 0,
        "connections_back_to_stalled": loaded.server_connections_end == expected_conns,
    }
    kept = all(checks.values()) and buf_ok is not False and base.failure is None and (
        loaded.failure is None)
    return LoadBound(
        period_ms=period_ms, median_delta_ms=dm, p99_ms_without_viewers=p0,
        p99_ms_with_viewers=p1, p99_delta_ms=dp,
        p99_under_period=p1 is not None and p1 < period_ms,
        p99_under_period_without_viewers=p0 is not None and p0 < period_ms,
        rss_growth_mb=growth, stalled_buffer_within_bound=buf_ok, station_bound_kept=kept,
        **checks)


def _cell(v: object, fmt: str = "{:.2f}") -> str:
    return "–" if v is None else fmt.format(v)


def load_table(runs: Sequence[LoadRun], bound: LoadBound) -> str:
    """The two runs side by side, then the bound's verdicts."""
    lines = ["| run | ticks | flight s | rt factor | tick p50 ms | p95 | p99 | max | peak RSS MB "
             "| viewer sessions | viewer cmds (authorised / accepted) | conns at end "
             "| CPU s (mission / viewers) | load avg |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        c = r.commands
        name = r.name + (f" ({r.viewers} + 1 stalled)" if r.viewers else "")
        lines.append(
            f"| {name} | {r.tick.ticks} | {r.flight_s:.1f} | {_cell(r.realtime_factor)} | "
            f"{_cell(r.tick.median_ms)} | {_cell(r.tick.p95_ms)} | {_cell(r.tick.p99_ms)} | "
            f"{_cell(r.tick.max_ms, '{:.0f}')} | {r.peak_rss_mb:.0f} | {r.viewer_sessions} | "
            f"{c.viewer_received} ({c.viewer_authorised} / {c.viewer_accepted}) | "
            f"{r.server_connections_end} | {r.process_cpu_s:.0f} / "
            f"{_cell(r.viewer_process_cpu_s, '{:.0f}')} | "
            f"{r.load_average[0]:.1f}–{r.load_average[1]:.1f} |")
    b = bound
    yes = {True: "yes", False: "NO", None: "–"}
    lines += [
        "",
        f"- median tick within {MEDIAN_MARGIN_MS:g} ms of the run without viewers: "
        f"{yes[b.median_within_2ms]} (delta {_cell(b.median_delta_ms)} ms)",
        f"- p99 tick under one {b.period_ms:g} ms period: with viewers {yes[b.p99_under_period]}"
        f" ({_cell(b.p99_ms_with_viewers)} ms), without {yes[b.p99_under_period_without_viewers]}"
        f" ({_cell(b.p99_ms_without_viewers)} ms); delta {_cell(b.p99_delta_ms)} ms",
        f"- peak RSS growth < {RSS_GROWTH_MB:g} MB: {yes[b.rss_growth_under_100mb]} "
        f"({b.rss_growth_mb:+.1f} MB)",
        f"- no viewer command authorised / accepted: {yes[b.no_viewer_command_authorised]} / "
        f"{yes[b.no_viewer_command_accepted]} (they reached the mission: "
        f"{yes[b.viewer_commands_reached_the_mission]})",
        f"- server back to the stalled connection alone: {yes[b.connections_back_to_stalled]}; "
        f"its buffer within write limit + one payload + 4 KiB: "
        f"{yes[b.stalled_buffer_within_bound]}",
        f"- station bound kept (all but p99): {yes[b.station_bound_kept]}",
    ]
    return "\n".join(lines)


# --- one measured mission (in a process of its own) ---------------------------------------
@dataclass(frozen=True)
class RunSpec:
    name: str
    room: str
    seed: int
    seconds: float
    viewers: int
    config_path: str | None
    progress: bool
    viewer_pause_s: float = 0.0


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _measured_session_class() -> type:
    """:class:`LiveSession` plus what the bench reads in the mission thread: each tick's
    simulated stamp and wall cost, and every request and result on ``/ground/command``."""
    from monoexplore.mission.commands import GROUND_COMMAND, REQUEST, RESULT
    from monoexplore.station.live import LiveSession

    class MeasuredSession(LiveSession):
        def _build(self) -> None:
            super()._build()
            self.ticks: list[tuple[int, float]] = []
            self.requests: list[tuple[int, dict]] = []
            self.results: list[dict] = []
            mission, tick, out = self.mission, self.mission.tick, self.ticks
            clock = time.perf_counter

            def timed_tick() -> Any:
                t0 = clock()
                state = tick()
                out.append((mission.now_ns, (clock() - t0) * 1e3))
                return state

            mission.tick = timed_tick  # type: ignore[method-assign]
            self.bus.subscribe(GROUND_COMMAND, self._on_command_event)

        def _on_command_event(self, e: Any) -> None:
            if e.name == REQUEST:
                self.requests.append((int(e.header.seq), dict(e.detail)))
            elif e.name == RESULT:
                self.results.append(dict(e.detail))

    return MeasuredSession


def _wait(cond: Any, timeout_s: float, what: str, failure: Any) -> None:
    t_end = time.perf_counter() + timeout_s
    while not cond():
        if failure() is not None:
            raise RuntimeError(f"the mission failed {what}: {failure()}")
        if time.perf_counter() > t_end:
            raise TimeoutError(f"timed out {what}")
        time.sleep(0.05)


def measure_run(spec: RunSpec) -> dict[str, Any]:
    """One mission with the live station; the :class:`LoadRun` as a dict."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from monoexplore.mission.config import load_mission_config
    from monoexplore.station.app import StationApp
    from monoexplore.station.config import StationConfig

    mcfg = load_mission_config(spec.config_path)
    scfg = StationConfig(port=0)
    with tempfile.TemporaryDirectory(prefix="bench-station-load-") as tmp:
        session = _measured_session_class()(spec.room, spec.seed, Path(tmp) / "run", scfg,
                                            mcfg)
        app = StationApp(session, scfg).start()
        try:
            run = _fly(app, session, spec)
        finally:
            app.stop(land=True)
    return run.to_dict()


class _Viewers:
    """The loaded run's clients: the stalled one (in this process: a socket nobody reads)
    and the churning viewers (a process of their own). Always stopped on exit."""

    def __init__(self, port: int, n: int, pause_s: float) -> None:
        from monoexplore.bench.station_clients import stalled_client, viewers_process

        ctx = multiprocessing.get_context("spawn")
        self.stalled = stalled_client(port)
        self.stop, self.results = ctx.Event(), ctx.Queue()
        self.proc = ctx.Process(target=viewers_process, name="station-load-viewers",
                                args=(port, n, self.stop, self.results, pause_s))
        self.proc.start()

    def finish(self) -> tuple[dict[str, int], float | None]:
        """Stop the viewers; their sessions by role (or error) and their process's CPU."""
        self.stop.set()
        got: dict[str, Any] = {"tries": {}, "cpu_s": None}
        with contextlib.suppress(Exception):
            got = self.results.get(timeout=60)
        self._end_process()
        return got["tries"], got["cpu_s"]

    def _end_process(self) -> None:
        self.stop.set()
        self.proc.join(30)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5)

    def close(self) -> None:
        self._end_process()
        self.stalled.close()


def _fly(app: Any, session: Any, spec: RunSpec) -> LoadRun:
    from monoexplore.bench.station_clients import operator_command
    from monoexplore.mission.commands import OperatorPhase

    mission, comm, port = session.mission, session.mission.comm, app.port

    def fail() -> str | None:
        return session.failure

    def sim_s() -> float:
        return mission.now_ns * 1e-9

    _wait(lambda: sim_s() >= GROUND_VIEWERS_S, 120, "on the ground", fail)
    with contextlib.ExitStack() as stack:
        clients: _Viewers | None = None
        if spec.viewers:
            clients = _Viewers(port, spec.viewers, spec.viewer_pause_s)
            stack.callback(clients.close)
        _wait(lambda: sim_s() >= GROUND_TAKEOFF_S, 120, "on the ground", fail)
        rss_before = _peak_rss_mb()
        operator: set[str] = set()
        replies: list[str] = []

        def command(name: str) -> None:
            reply, addr = operator_command(port, app.token, name)
            operator.add(addr)
            replies.append(f"{name}: {reply.get('text')}")

        command("takeoff")
        _wait(lambda: comm.executive.takeoff_ns is not None, 120, "taking off", fail)
        wall0, cpu0, takeoff_ns = time.perf_counter(), _cpu_s(), comm.executive.takeoff_ns
        load0 = os.getloadavg()[0]
        start_flight_s: float | None = None
        wall_limit = 300.0 + 30.0 * spec.seconds  # a stuck mission must end the bench
        last_print = 0.0
        while True:
            flight = comm.executive.flight_time_s(mission.now_ns)
            phase = comm.phase
            if (session.failure is not None or phase is OperatorPhase.LANDED
                    or flight >= spec.seconds):
                break
            if time.perf_counter() - wall0 > wall_limit:
                session.failure = f"no {spec.seconds} s of flight in {wall_limit} s"
                break
            if start_flight_s is None and phase is OperatorPhase.READY:
                command("start")
                start_flight_s = round(comm.executive.flight_time_s(mission.now_ns), 2)
            if spec.progress and time.perf_counter() - last_print > 5.0:
                last_print = time.perf_counter()
                ms = [m for _, m in session.ticks[-250:]]
                sys.stderr.write(
                    f"station-load {spec.name}: flight {flight:5.1f}/{spec.seconds:g} s, "
                    f"{phase.value}, tick p50 {np.median(ms) if ms else 0:.1f} ms (last 250), "
                    f"{(app.server_stats() or {}).get('connections')} connections\n")
                sys.stderr.flush()
            time.sleep(0.1)
        wall_s, cpu_s = time.perf_counter() - wall0, _cpu_s() - cpu0
        load1 = os.getloadavg()[0]
        flight_s = comm.executive.flight_time_s(mission.now_ns)
        peak_rss = _peak_rss_mb()
        tick = TickStats.of(window_ticks(list(session.ticks), takeoff_ns, spec.seconds))
        sessions, viewer_cpu = clients.finish() if clients is not None else ({}, None)
        time.sleep(SETTLE_S)
        stats = app.server_stats() or {}
        n_conns = stats.get("connections")
        buffered = bound = None
        if clients is not None and n_conns:
            buffered = stats.get("max_buffered_bytes")
            biggest = max((len(p) for k in PAYLOAD_KINDS if (p := app.hub.latest(k))),
                          default=0)
            bound = app.cfg.write_limit_bytes + biggest + BUFFER_SLACK_BYTES
    errors = {k: v for k, v in sessions.items() if k.startswith("error")}
    return LoadRun(
        name=spec.name, viewers=spec.viewers, stalled_client=clients is not None, tick=tick,
        flight_s=round(flight_s, 2), wall_s=round(wall_s, 2),
        realtime_factor=round(flight_s / wall_s, 3) if wall_s > 0 else None,
        peak_rss_mb=round(peak_rss, 1), peak_rss_before_takeoff_mb=round(rss_before, 1),
        viewer_sessions=sum(v for k, v in sessions.items() if not k.startswith("error")),
        viewer_errors=errors, viewer_pause_s=spec.viewer_pause_s,
        process_cpu_s=round(cpu_s, 2), viewer_process_cpu_s=viewer_cpu,
        load_average=(round(load0, 2), round(load1, 2)),
        commands=tally_commands(list(session.requests), list(session.results), operator),
        server_connections_end=n_conns, stalled_buffered_bytes=buffered,
        stalled_buffer_bound_bytes=bound,
        takeoff_sim_s=None if takeoff_ns is None else round(takeoff_ns * 1e-9, 3),
        start_flight_s=start_flight_s, final_phase=comm.phase.value,
        keyframes=len(mission.slam.map.keyframes), tracking_losses=comm.executive.tracking_losses,
        failure=session.failure, operator_replies=replies)


def _run_isolated(spec: RunSpec) -> LoadRun:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return LoadRun.from_dict(pool.submit(measure_run, spec).result())


# --- the benchmark ------------------------------------------------------------------------
def bench_station_load(room: str = "airlab", seed: int = 1, seconds: float = 60.0,
                       viewers: int = 20, json_path: str | Path | None = None,
                       config_path: str | Path | None = None, progress: bool = True,
                       viewer_pause_s: float = 0.0) -> dict[str, Any]:
    """The two missions (without, then with the viewers) and the bound; the result dict
    (also written to ``json_path``), its ``table`` a printable summary."""
    from monoexplore.mission.config import load_mission_config

    cfg_path = None if config_path is None else str(config_path)
    period_ms = float(load_mission_config(cfg_path).mission.control_period_ms)
    runs = []
    for name, n in (("no_viewers", 0), ("viewers", viewers)):
        if progress:
            sys.stderr.write(f"station-load {name}: starting the mission ({room}, seed {seed},"
                             f" {seconds:g} s of flight, {n} viewers)\n")
        runs.append(_run_isolated(RunSpec(name, room, seed, seconds, n, cfg_path, progress,
                                          viewer_pause_s)))
    bound = evaluate_bound(runs[0], runs[1], period_ms)
    result = {
        "room": room, "seed": seed, "seconds": seconds, "viewers": viewers,
        "viewer_pause_s": viewer_pause_s,
        "period_ms": period_ms, "runs": {r.name: r.to_dict() for r in runs},
        "bound": asdict(bound), "table": load_table(runs, bound),
    }
    if json_path is not None:
        atomic_write(Path(json_path), json.dumps(result, indent=2, allow_nan=False) + "\n")
    return result
