"""``monoexplore bench station-load`` (issue 14 item 5): the pure parts (tick statistics, the
flight window, the command tally by client, the bound of docs/station.md, the table), the
operator's tokened command against a station, and -- slow -- a short real run end to end.
No timed assertion: timing is the benchmark's business."""

from __future__ import annotations

import dataclasses
import json
import threading

import numpy as np
import pytest

from monoexplore.bench.station_clients import churning_viewers, operator_command
from monoexplore.bench.station_load import (
    CommandTally,
    LoadBound,
    LoadRun,
    TickStats,
    evaluate_bound,
    load_table,
    tally_commands,
    window_ticks,
)
from monoexplore.mission.commands import CommandRequest, OperatorCommand

S = 1_000_000_000


def test_tick_stats_are_percentiles_of_the_given_ticks():
    st = TickStats.of(np.arange(1, 101, dtype=float))
    assert st.ticks == 100 and st.median_ms == pytest.approx(50.5)
    assert st.p95_ms == pytest.approx(95.05) and st.p99_ms == pytest.approx(99.01)
    assert st.max_ms == 100.0
    assert TickStats.of([]) == TickStats(0, None, None, None, None)


def test_the_window_keeps_the_ticks_of_the_flight_only():
    ticks = [(k * S // 10, float(k)) for k in range(100)]  # 10 s at 10 Hz, ms = index
    assert window_ticks(ticks, 2 * S, 3.0) == [float(k) for k in range(20, 50)]
    assert window_ticks(ticks, None, 3.0) == []


def _req(client: str, authorised: bool, source: str = "station") -> dict:
    return {"command": "takeoff", "source": source, "authorised": authorised,
            "client": client, "reason": ""}


def test_commands_are_told_apart_by_the_operators_clients_not_by_their_flag():
    requests = [(1, _req("127.0.0.1:5000", True)), (2, _req("127.0.0.1:6000", False)),
                (3, _req("127.0.0.1:6001", True)),  # a viewer's request marked authorised
                (4, _req("127.0.0.1:6002", False)), (5, _req("", True, source="cli"))]
    results = [{"request_seq": 1, "accepted": True}, {"request_seq": 2, "accepted": False},
               {"request_seq": 3, "accepted": True}, {"request_seq": 4, "accepted": False},
               {"request_seq": 5, "accepted": True}]
    t = tally_commands(requests, results, {"127.0.0.1:5000"})
    assert t == CommandTally(operator_received=1, operator_accepted=1, viewer_received=3,
                             viewer_authorised=1, viewer_accepted=1, other_received=1)


def _run(**kw) -> LoadRun:
    base = LoadRun(
        name="no_viewers", viewers=0, stalled_client=False,
        tick=TickStats(3000, 25.0, 60.0, 120.0, 2000.0), flight_s=60.0, wall_s=100.0,
        realtime_factor=0.6, peak_rss_mb=800.0, peak_rss_before_takeoff_mb=600.0,
        viewer_sessions=0, viewer_errors={}, viewer_pause_s=0.0, process_cpu_s=90.0,
        viewer_process_cpu_s=None, load_average=(2.0, 2.5),
        commands=CommandTally(2, 2, 0, 0, 0, 1), server_connections_end=0,
        stalled_buffered_bytes=None, stalled_buffer_bound_bytes=None, takeoff_sim_s=3.0,
        start_flight_s=11.0, final_phase="exploring", keyframes=30, tracking_losses=0)
    return dataclasses.replace(base, **kw)


def _loaded(**kw) -> LoadRun:
    return _run(**{"name": "viewers", "viewers": 20, "stalled_client": True,
                   "tick": TickStats(3000, 26.5, 61.0, 125.0, 2100.0),
                   "peak_rss_mb": 850.0, "viewer_sessions": 900,
                   "commands": CommandTally(2, 2, 900, 0, 0, 1),
                   "server_connections_end": 1, "stalled_buffered_bytes": 90_000,
                   "stalled_buffer_bound_bytes": 120_000, **kw})


def test_the_bound_holds_and_says_so_honestly_about_the_p99():
    b = evaluate_bound(_run(), _loaded(), period_ms=20.0)
    assert b.median_within_2ms and b.median_delta_ms == pytest.approx(1.5)
    assert b.rss_growth_under_100mb and b.rss_growth_mb == pytest.approx(50.0)
    assert b.no_viewer_command_authorised and b.no_viewer_command_accepted
    assert b.viewer_commands_reached_the_mission and b.connections_back_to_stalled
    assert b.stalled_buffer_within_bound
    # the real mission's own p99 is over a period: reported for both runs, not hidden
    assert not b.p99_under_period and not b.p99_under_period_without_viewers
    assert b.p99_delta_ms == pytest.approx(5.0)
    assert b.station_bound_kept  # the p99 is not the station's doing


@pytest.mark.parametrize("change, broken", [
    ({"tick": TickStats(3000, 27.5, 61.0, 125.0, 2100.0)}, "median_within_2ms"),
    ({"peak_rss_mb": 900.5}, "rss_growth_under_100mb"),
    ({"commands": CommandTally(2, 2, 900, 1, 0, 1)}, "no_viewer_command_authorised"),
    ({"commands": CommandTally(2, 2, 900, 0, 1, 1)}, "no_viewer_command_accepted"),
    ({"commands": CommandTally(2, 2, 0, 0, 0, 1)}, "viewer_commands_reached_the_mission"),
    ({"server_connections_end": 3}, "connections_back_to_stalled"),
    ({"stalled_buffered_bytes": 130_000}, "stalled_buffer_within_bound"),
])
def test_each_broken_part_of_the_bound_is_named_and_fails_the_whole(change, broken):
    b = evaluate_bound(_run(), _loaded(**change), period_ms=20.0)
    assert getattr(b, broken) is False
    assert not b.station_bound_kept
    others = {f.name for f in dataclasses.fields(LoadBound)
              if f.type in ("bool", "bool | None")} - {
        broken, "station_bound_kept", "p99_under_period", "p99_under_period_without_viewers"}
    assert all(getattr(b, k) is not False for k in others), b


def test_a_failed_mission_fails_the_bound_and_an_empty_run_is_not_a_pass():
    assert not evaluate_bound(_run(failure="boom"), _loaded(), 20.0).station_bound_kept
    empty = _loaded(tick=TickStats.of([]))
    b = evaluate_bound(_run(), empty, 20.0)
    assert b.median_delta_ms is None and not b.median_within_2ms and not b.p99_under_period


def test_runs_round_trip_through_their_dict_and_the_table_shows_both():
    runs = [_run(), _loaded()]
    assert [LoadRun.from_dict(json.loads(json.dumps(r.to_dict()))) for r in runs] == runs
    table = load_table(runs, evaluate_bound(*runs, 20.0))
    assert "| no_viewers | 3000 |" in table and "viewers (20 + 1 stalled)" in table
    assert "station bound kept (all but p99): yes" in table
    assert "p99 tick under one 20 ms period: with viewers NO" in table


def test_the_operator_commands_with_the_token_and_churning_viewers_never_do():
    from monoexplore.station.app import StationApp
    from test_station_unit import SynthSession

    session = SynthSession()  # never ticked here: the hub holds no payload, only the hello
    got: list[CommandRequest] = []
    session.submit = got.append  # the requests the server hands to the mission
    app = StationApp(session, session.cfg).start()
    try:
        reply, addr = operator_command(app.port, app.token, "takeoff")
        assert reply["ok"] and reply["command"] == "takeoff"
        (req,) = got
        assert req.command is OperatorCommand.TAKEOFF and req.authorised and req.client == addr
        session.run(0.3)  # a few frames: the viewers read the hello and three payloads
        stop, tries = threading.Event(), []
        t = threading.Thread(target=churning_viewers, args=(app.port, 2, stop, tries),
                             kwargs={"pause_s": 0.05})
        t.start()
        session.run(1.5)
        stop.set()
        t.join(20)
        roles = [x for x in tries if not x.startswith("error")]
        assert roles and set(roles) == {"viewer"}, tries[:5]
        viewers = got[1:]
        assert viewers and all(not r.authorised and r.client != addr for r in viewers)
    finally:
        app.stop(land=False)


@pytest.mark.slow
def test_a_short_real_run_writes_every_key_and_no_viewer_ever_commands(tmp_path, capsys):
    """Two real missions (a 1 s flight each) with the live station; 2 viewers + a stalled
    client in the second. Keys and the security verdicts only -- never the timings."""
    from monoexplore.cli import main

    out = tmp_path / "load.json"
    code = main(["bench", "station-load", "--seconds", "1", "--viewers", "2", "--quiet",
                 "--json", str(out)])
    assert code in (0, 1)  # 1: a timing part of the bound failed on this machine
    result = json.loads(out.read_text())
    assert set(result) >= {"room", "seed", "seconds", "viewers", "period_ms", "runs", "bound",
                           "table"}
    runs = result["runs"]
    assert set(runs) == {"no_viewers", "viewers"}
    for r in runs.values():
        assert r["failure"] is None
        assert set(r["tick"]) == {"ticks", "median_ms", "p95_ms", "p99_ms", "max_ms"}
        assert r["tick"]["ticks"] > 0 and r["flight_s"] >= 1.0
        assert r["peak_rss_mb"] > 0 and r["commands"]["operator_accepted"] >= 1
        assert r["commands"]["viewer_authorised"] == 0 and r["commands"]["viewer_accepted"] == 0
        assert r["commands"]["operator_received"] == len(r["operator_replies"])  # told apart
    assert runs["no_viewers"]["viewer_sessions"] == 0
    assert runs["viewers"]["viewer_sessions"] > 0
    assert runs["viewers"]["commands"]["viewer_received"] > 0
    assert runs["viewers"]["server_connections_end"] == 1  # the stalled one alone
    b = result["bound"]
    assert b["no_viewer_command_authorised"] and b["no_viewer_command_accepted"]
    assert b["viewer_commands_reached_the_mission"] and b["connections_back_to_stalled"]
    assert "station bound kept" in capsys.readouterr().out
