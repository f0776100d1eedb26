"""CPU per stage (issue 13): exclusive nesting, callback attribution, /proc readings and the
report field."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from monoexplore.bus import profile as prof
from monoexplore.bus.profile import STAGES, CpuProfile, child_workers, stage_of_callback


class _Clock:
    def __init__(self) -> None:
        self.t = 0

    def __call__(self) -> int:
        return self.t


def test_a_nested_stage_is_taken_out_of_the_outer_one(monkeypatch) -> None:
    clock = _Clock()
    monkeypatch.setattr(prof.time, "thread_time_ns", clock)
    p = CpuProfile()
    with p.stage("physics_sensors"):
        clock.t += 3_000_000  # 3 ms of physics ...
        with p.stage("slam_tracking"):  # ... a publish runs the tracker: 5 ms ...
            clock.t += 5_000_000
            with p.stage("exploration"):  # ... whose publish runs the planner: 1 ms
                clock.t += 1_000_000
        clock.t += 2_000_000  # ... and 2 ms more physics
    assert dict(p.ns) == {"physics_sensors": 5_000_000, "slam_tracking": 5_000_000,
                          "exploration": 1_000_000}
    table = p.per_sim_second(2.0)
    assert table["physics_sensors"] == 2.5 and table["slam_tracking"] == 2.5
    assert table["exploration"] == 0.5 and table["total"] == 5.5
    assert set(STAGES) <= set(table)  # every stage listed, 0.0 when none
    assert table["rendering"] == 0.0


def test_bus_callbacks_are_charged_to_their_owners_stage(monkeypatch) -> None:
    from monoexplore.bus import Bus
    from monoexplore.clock import SimClock
    from monoexplore.messages import Event, Header

    class FusionNode:  # named like the real node: the owner's class decides
        def on(self, e: Event) -> None:
            clock.t += 7

    clock = _Clock()
    monkeypatch.setattr(prof.time, "thread_time_ns", clock)
    bus = Bus(SimClock())
    p = CpuProfile()
    assert bus.use_profile(p)
    node = FusionNode()
    bus.subscribe("/events", node.on)
    bus.subscribe("/events", lambda e: None)  # no owner: "other"
    bus.publish("/events", Event(Header(0, 0, "map"), "x"))
    assert p.ns["fusion"] == 7 and p.ns["other"] == 0
    assert stage_of_callback(node.on) == "fusion" and stage_of_callback(print) == "other"


def test_proc_readings_of_this_process_and_its_workers() -> None:
    if not os.path.exists("/proc/self/stat"):
        pytest.skip("no /proc on this system")
    ns = prof._proc_cpu_ns("/proc/self/stat")
    assert ns is not None and ns >= 0
    assert prof._proc_cpu_ns("/proc/self/no-such-file") is None
    # a child whose command line names the render server counts as the render worker
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)",
                              "monoexplore.sim.render_server"])
    try:
        for _ in range(50):  # the child's command line appears once it has exec'd
            if child_workers().get("rendering") == child.pid:
                break
            time.sleep(0.1)
        assert child_workers().get("rendering") == child.pid
        assert prof._proc_cpu_ns(f"/proc/{child.pid}/stat") is not None
    finally:
        child.kill()
        child.wait()


def test_the_report_keeps_the_stage_table_and_refuses_bad_values() -> None:
    from monoexplore.eval.report import ReportError, _as_stage_table

    t = _as_stage_table("stage_cpu_ms_per_s", {"fusion": 12.5, "total": 12.5})
    assert dict(t) == {"fusion": 12.5, "total": 12.5}
    for bad in ({}, {"fusion": -1.0}, {"fusion": float("nan")}, {"fusion": True}, [1.0]):
        with pytest.raises(ReportError):
            _as_stage_table("stage_cpu_ms_per_s", bad)


def test_stage_table_lists_largest_first_with_shares() -> None:
    from monoexplore.bench.loop import stage_table

    t = stage_table({"fusion": 100.0, "slam_tracking": 300.0, "station": 0.0, "total": 400.0})
    lines = t.splitlines()
    assert lines[2] == "| slam_tracking | 300.0 | 75 % |"
    assert lines[3] == "| fusion | 100.0 | 25 % |"
    assert lines[-1] == "| **total** | **400.0** | 100 % |"


def test_bench_loop_measures_every_busy_stage_of_a_short_scripted_flight(tmp_path) -> None:
    """The real loop for a few seconds: the tracker, the renderer (a worker process, read
    from /proc), the drone step, fusion and the recorder all show CPU; total = the sum."""
    import json

    from monoexplore.cli import main

    if not os.path.exists("/proc/self/task"):
        pytest.skip("no /proc on this system")
    out = tmp_path / "loop.json"
    assert main(["bench", "loop", "--room", "airlab", "--seconds", "4", "--quiet",
                 "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    st = r["stage_cpu_ms_per_s"]
    for busy in ("slam_tracking", "rendering", "physics_sensors", "fusion", "recording"):
        assert st[busy] > 0.0, busy
    assert st["station"] == 0.0  # no station in this run
    assert abs(st["total"] - sum(v for k, v in st.items() if k != "total")) < 0.05
    assert r["strategy"] == "star" and r["flight_time_s"] > 0
    assert r["table"].startswith("| stage |")
