"""Kill tests: a recording process interrupted by SIGINT leaves a finished file holding every
message published before the interrupt; one killed by SIGKILL leaves a file that reads back to
within a second of the kill (and repairs into one that rosbags opens)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path as FsPath

import pytest
from rosbags.highlevel import AnyReader

from monoexplore.bus import read_recording, repair_recording, scan_recording

CHILD = r'''
import signal, sys, time
import numpy as np
from monoexplore.bus import Bus, McapRecorder, RecorderConfig
from monoexplore.clock import WallClock
from monoexplore.messages import Header, Image, PoseStamped

path, mode = sys.argv[1], sys.argv[2]
# A process started from a worker that ignores or blocks SIGINT (pytest-xdist workers, a
# background job without job control) inherits that disposition and Python then installs no
# KeyboardInterrupt handler; the product installs its own handlers (mission/runner.py), and so
# does this child.
signal.signal(signal.SIGINT, signal.default_int_handler)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
clock = WallClock()
bus = Bus(clock)
rng = np.random.default_rng(0)
img = np.kron(rng.integers(0, 255, (9, 16, 3), np.uint8), np.ones((40, 40, 1), np.uint8))
done = 0
try:
    with McapRecorder(path, bus, RecorderConfig(flush_interval_s=0.5)):
        print("READY", flush=True)
        while True:
            h = Header(done, clock.now_ns(), "map")
            bus.publish("/ekf/pose", PoseStamped(h, (float(done), 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
            if mode == "flat" or done % 6 == 0:
                bus.publish("/drone/image", Image(h, img))
            done += 1
            if done % 20 == 0:
                print("P", done, h.stamp_ns, flush=True)
            if mode == "paced":
                time.sleep(0.005)
except KeyboardInterrupt:
    print("DONE", done, flush=True)
'''


def _start(tmp_path: FsPath, mode: str) -> tuple[subprocess.Popen, FsPath]:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    path = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, str(script), str(path), mode],
                            stdout=subprocess.PIPE, text=True)
    watchdog = threading.Timer(150.0, proc.kill)  # a hung child fails the test, not the suite
    watchdog.daemon = True
    watchdog.start()
    assert proc.stdout.readline().strip() == "READY"
    return proc, path


def _run_for(proc: subprocess.Popen, seconds: float) -> int:
    """Read progress lines until the child has published for ``seconds``; its last stamp."""
    first = last = None
    while first is None or last - first < seconds * 1e9:
        line = proc.stdout.readline().split()
        assert line and line[0] == "P", f"child stopped early: {line}"
        last = int(line[2])
        first = last if first is None else first
    return last


def _pose_seqs(path: FsPath) -> list[int]:
    return [m.msg.header.seq for m in read_recording(path, ["/ekf/pose"])]


@pytest.mark.parametrize("mode", ["paced", "flat"])
def test_sigint_leaves_a_finished_file_with_everything_published(tmp_path: FsPath,
                                                                 mode: str) -> None:
    proc, path = _start(tmp_path, mode)
    _run_for(proc, 1.0)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)  # draining a flooded queue on a loaded machine
    assert proc.returncode == 0
    done = int(out.split("DONE")[1].split()[0])
    seqs = _pose_seqs(path)
    assert seqs == list(range(len(seqs)))  # no gap, no loss
    assert len(seqs) in (done, done + 1)  # +1: interrupted after publish, before counting
    info = scan_recording(path)
    assert info.complete
    with AnyReader([path]) as reader:  # finished: summary and index are there
        assert reader.message_count == info.message_count


def test_sigkill_loses_at_most_the_last_second(tmp_path: FsPath) -> None:
    proc, path = _start(tmp_path, "paced")
    last_stamp = _run_for(proc, 2.5)
    proc.kill()
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    info = scan_recording(path)
    assert not info.complete
    seqs = _pose_seqs(path)
    assert seqs == list(range(len(seqs)))
    assert info.end_ns >= last_stamp - 1_000_000_000, (
        f"lost {(last_stamp - info.end_ns) / 1e9:.2f} s before the kill")
    fixed = repair_recording(path, tmp_path / "fixed.mcap")
    assert fixed.complete and fixed.message_count == info.message_count
    with AnyReader([tmp_path / "fixed.mcap"]) as reader:
        assert reader.message_count == info.message_count


def test_a_program_that_forgets_close_still_exits_with_a_finished_file(tmp_path: FsPath) -> None:
    script = tmp_path / "forgot.py"
    script.write_text(
        "import sys\n"
        "from monoexplore.bus import Bus, McapRecorder\n"
        "from monoexplore.clock import SimClock\n"
        "from monoexplore.messages import CmdVel\n"
        "bus = Bus(SimClock())\n"
        "McapRecorder(sys.argv[1], bus).start()\n"
        "bus.publish('/cmd_vel', CmdVel())\n")
    path = tmp_path / "run.mcap"
    subprocess.run([sys.executable, str(script), str(path)], check=True, timeout=30)
    info = scan_recording(path)
    assert info.complete and info.message_count == 1
