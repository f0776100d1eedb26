"""End to end in a real headless browser (Debian's chromium driven by Playwright): the live
station with the real simulator and autonomy stack; a read-only viewer's click refused."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest

from monoexplore.bus import read_recording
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

