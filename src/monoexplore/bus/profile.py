"""Where the CPU goes (issue 13): CPU time per stage of the loop, measured in every run.

Three sources, so that nothing is counted twice:

- **the loop's own thread**: every bus callback and every stage the runner brackets
  (:meth:`CpuProfile.stage`) is timed with the thread's CPU clock
  (``time.thread_time_ns``); a stage inside another (a callback run by a publish from the
  drone's step) is taken out of the outer one, so each nanosecond belongs to one stage;
- **helper threads** (the SLAM mapper, the recorder, the station), read from
  ``/proc/self/task/<tid>/stat`` by their thread names;
- **worker processes** (the renderer, the bundle-adjustment server), read from
  ``/proc/<pid>/stat``.

``stage_cpu_ms_per_s`` = CPU milliseconds per simulated second for each stage. A thread or
process the system cannot read (no ``/proc``) is left out; :meth:`CpuProfile.
sample_threads_and_workers` returns its name.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator

#: The stages, in the order a table lists them.
STAGES = ("physics_sensors", "image_transport", "rendering", "slam_tracking", "slam_mapping",
          "fusion", "exploration", "mission", "control", "recording", "station",
          "evaluation", "other")

#: Bus subscribers by the class that owns the callback.
_OWNER_STAGE = {
    "SlamNode": "slam_tracking", "FusionNode": "fusion", "ExplorationNode": "exploration",
    "FloorViewNode": "exploration", "BlankViewNode": "exploration", "Planner": "exploration",
    "CommunicationNode": "mission", "MissionExecutive": "mission", "ControlNode": "control",
    "DroneNode": "physics_sensors",
    "McapRecorder": "recording", "Mission": "evaluation",
}

#: Helper threads by name prefix.
_THREAD_STAGE = (("slam-mapper", "slam_mapping"), ("mcap-recorder", "recording"),
                 ("station", "station"))

_local = threading.local()


def stage_of_callback(cb: Callable) -> str:
    owner = getattr(cb, "__self__", None)
    if owner is None:
        return "other"
    for cls in type(owner).__mro__:
        if cls.__name__ in _OWNER_STAGE:
            return _OWNER_STAGE[cls.__name__]
    return "other"


class CpuProfile:
    """Exclusive CPU time per stage on the threads that use it (see the module docstring)."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = defaultdict(int)
        self._lock = threading.Lock()
        self._labels: dict[Callable, str] = {}

    # --- in-thread stages ---------------------------------------------------------------------
    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        stack = _stack()
        stack.append(0)  # CPU of stages nested in this one
        t0 = time.thread_time_ns()
        try:
            yield
        finally:
            dt = time.thread_time_ns() - t0
            inner = stack.pop()
            with self._lock:
                self.ns[name] += dt - inner
            if stack:
                stack[-1] += dt

    def call(self, cb: Callable, msg: object) -> None:
        """``cb(msg)`` as the stage its owner belongs to (a bus callback)."""
        label = self._labels.get(cb)
        if label is None:
            label = self._labels.setdefault(cb, stage_of_callback(cb))
        with self.stage(label):
            cb(msg)

    # --- whole threads and processes ----------------------------------------------------------
    def sample_threads_and_workers(self, worker_pids: dict[str, int] | None = None
                                   ) -> list[str]:
        """Add the CPU of the named helper threads and of the worker processes so far
        (``stage -> pid``; default: this process's children found by their command lines,
        :data:`_WORKER_STAGE`); returns what could not be read. Call once, at the end."""
        if worker_pids is None:
            worker_pids = child_workers()
        missing = []
        for t in threading.enumerate():
            stage = next((s for p, s in _THREAD_STAGE if t.name.startswith(p)), None)
            if stage is None or t.native_id is None:
                continue
            ns = _proc_cpu_ns(f"/proc/self/task/{t.native_id}/stat")
            if ns is None:
                missing.append(t.name)
            else:
                with self._lock:
                    self.ns[stage] += ns
        for stage, pid in worker_pids.items():
            ns = _proc_cpu_ns(f"/proc/{pid}/stat")
            if ns is None:
                missing.append(stage)
            else:
                with self._lock:
                    self.ns[stage] += ns
        return missing

    def per_sim_second(self, sim_s: float) -> dict[str, float]:
        """CPU ms per simulated second, every stage listed (0.0 when none), and ``total``."""
        with self._lock:
            ns = dict(self.ns)
        out = {s: round(ns.get(s, 0) * 1e-6 / max(sim_s, 1e-9), 2) for s in STAGES}
        for s, v in ns.items():  # a stage outside the list still shows
            if s not in out:
                out[s] = round(v * 1e-6 / max(sim_s, 1e-9), 2)
        out["total"] = round(sum(v for k, v in out.items() if k != "total"), 2)
        return out


def _stack() -> list[int]:
    s = getattr(_local, "stack", None)
    if s is None:
        s = _local.stack = []
    return s


#: Worker processes by a module name in their command line.
_WORKER_STAGE = (("monoexplore.sim.render_server", "rendering"),
                 ("monoexplore.slam.ba_server", "slam_mapping"))


def child_workers() -> dict[str, int]:
    """``stage -> pid`` of this process's worker children (Linux ``/proc``; else empty). Two
    workers of one stage: the later one wins (a restarted worker)."""
    out: dict[str, int] = {}
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/children", encoding="ascii") as f:
                pids = [int(p) for p in f.read().split()]
        except (OSError, ValueError):
            continue
        for pid in pids:
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            for module, stage in _WORKER_STAGE:
                if module in cmd:
                    out[stage] = pid
    return out


_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _proc_cpu_ns(path: str) -> int | None:
    """utime + stime of a /proc stat file, in ns (None: not readable)."""
    try:
        with open(path, encoding="ascii") as f:
            text = f.read()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[-1].split()  # after "pid (comm)": state is field 3
    try:
        utime, stime = int(fields[11]), int(fields[12])
    except (IndexError, ValueError):
        return None
    return (utime + stime) * 1_000_000_000 // _CLK_TCK


# --- the active profile of this thread (instrumentation points outside the bus) ---------------
def activate(profile: CpuProfile | None) -> None:
    """Make ``profile`` the one :func:`stage` uses on this thread (None: none)."""
    _local.active = profile


@contextlib.contextmanager
def stage(name: str) -> Iterator[None]:
    """Time a block as ``name`` on this thread's active profile (no profile: no cost)."""
    p: CpuProfile | None = getattr(_local, "active", None)
    if p is None:
        yield
        return
    with p.stage(name):
        yield
