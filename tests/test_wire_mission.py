"""Issue 15: a whole mission through the wire. ``explore`` flies the Tello backend against the
Tello emulator on loopback (real UDP, real H.264, the wall clock); the emulator dies in the
air. The client side must send the landing command, land the mission, and keep a finished
recording and a report; ``monoexplore score`` then scores the run from what it recorded."""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest

from _link import TelloEmulatorThread
from monoexplore.backends.tello.drone import TelloConfig
from monoexplore.bus import read_recording, scan_recording
from monoexplore.eval import Outcome
from monoexplore.eval.report import load_report
from monoexplore.messages import Event
from monoexplore.mission.config import MissionConfig
from monoexplore.mission.runner import explore
from monoexplore.mission.score import score_run
from monoexplore.world import load_room

pytestmark = pytest.mark.slow


def test_a_killed_link_mid_flight_lands_and_keeps_the_recording(tmp_path):
    emu = TelloEmulatorThread("airlab", 1, truth_log=tmp_path / "truth.txt")
    cfg = MissionConfig()
    cfg = dataclasses.replace(cfg, mission=dataclasses.replace(
        cfg.mission, landing_timeout_s=4.0))  # no touchdown will ever be reported
    airborne = threading.Event()

    def kill_when_flying() -> None:  # the emulator dies 6 s of wall time after take-off
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and not emu.emu.truth.flight_time_s > 0:
            time.sleep(0.1)
        airborne.set()
        time.sleep(6.0)
        emu.stop.set()

    killer = threading.Thread(target=kill_when_flying, daemon=True)
    killer.start()
    out = tmp_path / "run"
    tello = TelloConfig(ports=emu.ports, hover_after_s=0.3, land_after_s=1.0)
    try:
        report = explore("airlab", 1, out, max_flight_time_s=120, progress=False, config=cfg,
                         drone="tello:127.0.0.1", backend_options={"tello_config": tello})
    finally:
        emu.close()
    assert airborne.is_set()
    # the mission saw its navdata go stale and landed: outcome lost, not a flight on
    assert report.outcome is Outcome.LOST and report.stop_reason == "navdata_stale"
    assert report.scoring == "floor_plan" and report.collisions is None
    assert load_report(out / "report.json") == report
    info = scan_recording(out / "run.mcap")
    assert info.complete  # the footer was written: the recording finished
    link = [m.msg.detail.get("what") for m in read_recording(out / "run.mcap", ["/events"])
            if isinstance(m.msg, Event) and m.msg.name == "drone_link"]
    assert "link_lost" in link and "link_lost_landing" in link  # `land` went on the wire
    assert "clock_unix_at_zero_s" in info.metadata["monoexplore"]

    # scored afterwards from the recording and the emulator's truth log
    scored = score_run(out, load_room("airlab"), tmp_path / "truth.txt")
    assert scored.scoring == "floor_plan+truth_log"
    assert scored.collisions == 0 and scored.path_length_m is not None
    assert scored.ate_rmse_m is not None and scored.ate_rmse_m < 1.0
