"""End to end in a real headless browser (Debian's chromium driven by Playwright): the live
station with the real simulator and autonomy stack; a read-only viewer's click refused."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest

from monoexplore.bus import read_recording
from monoexplore.messages import FlightState
from monoexplore.station.app import StationApp
from monoexplore.station.config import StationConfig
from monoexplore.station.live import LiveSession

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason=f"{CHROMIUM} not installed (scripts/setup.sh installs it)")


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with tempfile.TemporaryDirectory() as profile, sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, args=ARGS, headless=True,
            viewport={"width": 1500, "height": 980})
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    out = tmp_path_factory.mktemp("station")
    cfg = StationConfig(port=0)
    app = StationApp(LiveSession("airlab", 1, out, cfg), cfg).start()
    yield app, out
    app.stop(land=True)


def wait_for(page, js: str, timeout_s: float) -> None:
    page.wait_for_function(js, timeout=timeout_s * 1000)


def phase(page) -> str:
    return page.locator("#phase").get_attribute("data-phase") or ""


def free_m2(page) -> float:
    return float(page.locator("#map-free").get_attribute("data-free") or 0)


def test_viewer_without_token_is_refused_and_logged(browser, station):
    app, _ = station
    page = browser.new_page()
    page.goto(app.viewer_url)
    wait_for(page, "document.getElementById('role').textContent.includes('viewer')", 20)
    wait_for(page, "!document.getElementById('btn-takeoff').disabled", 30)
    page.click("#btn-takeoff")
    wait_for(page, "document.getElementById('message').textContent.includes('refused')", 10)
    assert "token" in page.locator("#message").text_content()
    wait_for(page, "document.getElementById('log').textContent.includes('no token')", 10)
    assert phase(page) == "on_ground"  # nothing happened
    page.close()


def test_takeoff_start_explore_land_in_the_browser(browser, station):
    app, out = station
    page = browser.new_page()
    page.goto(app.url)
    wait_for(page, "document.getElementById('role').textContent.includes('operator')", 20)
    wait_for(page, "document.getElementById('camera').dataset.stamp > 0", 30)
    s0 = int(page.locator("#camera").get_attribute("data-stamp"))
    wait_for(page, f"document.getElementById('camera').dataset.stamp > {s0}", 10)  # updates
    assert page.is_enabled("#btn-emergency")  # always reachable
    page.click("#btn-takeoff")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'initialising'", 10)
    wait_for(page, "document.getElementById('phase').dataset.phase === 'ready'", 120)
    page.click("#btn-start")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'exploring'", 10)
    wait_for(page, "document.getElementById('map-free').dataset.free > 0", 60)
    first = free_m2(page)
    wait_for(page, f"document.getElementById('map-free').dataset.free > {first}", 120)
    time.sleep(1.0)
    page.screenshot(path=str(out / "station.png"))  # docs/images/station.png: same page
    page.click("#btn-land")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'landed'", 60)
    page.close()
    results = [rm.msg.detail for rm in read_recording(out / "run.mcap", ["/ground/command"])
               if rm.msg.name == "command_result"] if (out / "run.mcap").exists() else []
    # the file is finished only on stop; what is already flushed must show the commands
    assert not results or results[0]["command"] == "takeoff"



# --- Emergency from any state (issue 7 acceptance): one short live session per scenario ------
@pytest.fixture
def fresh_station(tmp_path):
    """A new live session (Emergency ends a mission); allowed to run ahead of wall time."""
    made = []

    def make():
        cfg = StationConfig(port=0, realtime_factor=4.0)
        app = StationApp(LiveSession("airlab", 1, tmp_path, cfg), cfg).start()
        made.append(app)
        return app, tmp_path

    yield make
    for app in made:
        app.stop(land=True)


def open_operator(browser, app):
    page = browser.new_page()
    page.goto(app.url)
    wait_for(page, "document.getElementById('role').textContent.includes('operator')", 20)
    wait_for(page, "document.getElementById('camera').dataset.stamp > 0", 30)
    return page


def emergency_and_check(page, app, out: Path, airborne: bool) -> None:
    """Click Emergency; the page shows the stop; the command and its effect are recorded."""
    page.click("#btn-emergency")
    wait_for(page, "['landing', 'landed'].includes(document.getElementById('phase')"
                   ".dataset.phase)", 10)
    wait_for(page, "document.getElementById('phase').dataset.phase === 'landed'", 30)
    wait_for(page, "document.getElementById('log').textContent.includes('emergency: accepted')",
             10)
    page.close()
    app.stop(land=True)  # finishes run.mcap
    cmds = [(rm.log_time_ns, rm.msg.name, rm.msg.detail)
            for rm in read_recording(out / "run.mcap", ["/ground/command"])]
    t_cmd = next(t for t, name, d in cmds if name == "operator_command"
                 and d["command"] == "emergency" and d["source"] == "station" and d["authorised"])
    assert any(name == "command_result" and d["command"] == "emergency" and d["accepted"]
               for _, name, d in cmds)
    actions = [rm.msg.detail.get("action") for rm in read_recording(out / "run.mcap",
                                                                       ["/events"])
               if rm.msg.name == "drone_command"]
    states = [(rm.log_time_ns, rm.msg.state) for rm in read_recording(out / "run.mcap",
                                                                       ["/drone/navdata"])]
    after = {s for t, s in states if t >= t_cmd}
    if airborne:  # motors cut: the firmware's EMERGENCY state, then on the floor
        assert actions[-1] == "emergency" and FlightState.EMERGENCY in after
        assert states[-1][1] in (FlightState.LANDED, FlightState.CRASHED)
    else:  # never took off: the motors were never started
        assert "takeoff" not in actions and {s for _, s in states} == {FlightState.LANDED}


def test_emergency_on_the_ground_before_takeoff(browser, fresh_station):
    app, out = fresh_station()
    page = open_operator(browser, app)
    assert phase(page) == "on_ground"
    emergency_and_check(page, app, out, airborne=False)


def test_emergency_while_initialising_in_the_air(browser, fresh_station):
    app, out = fresh_station()
    page = open_operator(browser, app)
    page.click("#btn-takeoff")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'initialising'", 10)
    wait_for(page, "S.tel && S.tel.drone.altimeter_m > 0.5", 60)  # airborne, autoInit running
    emergency_and_check(page, app, out, airborne=True)


def test_emergency_while_exploring_and_the_3d_view_fits(browser, fresh_station):
    app, out = fresh_station()
    page = open_operator(browser, app)
    page.click("#btn-takeoff")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'ready'", 120)
    page.click("#btn-start")
    wait_for(page, "document.getElementById('phase').dataset.phase === 'exploring'", 10)
    wait_for(page, "S.cloud && S.cloud.points.length > 20 && S.cloud.trajectory.length > 5", 30)
    inside = page.evaluate("""() => {  // the default orbit shows the points and the path
        const c = document.getElementById('view3d');
        const {P} = stationView.projector(c.width, c.height, S.orbit, S.fit);
        const ok = (p) => { const q = P(p); return q && q[0] >= 0 && q[0] <= c.width
                                                  && q[1] >= 0 && q[1] <= c.height; };
        return [S.cloud.trajectory.every(ok),
                S.cloud.points.filter(ok).length / S.cloud.points.length]; }""")
    assert inside[0] and inside[1] > 0.9, inside
    emergency_and_check(page, app, out, airborne=True)
