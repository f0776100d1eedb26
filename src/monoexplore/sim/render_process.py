"""Rendering in a worker process, pipelined with the simulation (real parallelism on 2 cores).

MuJoCo's render calls and the autonomy stack's Python both want the interpreter lock, so a
render *thread* gains little; a worker process does. :class:`ProcessRenderer` starts
``python -m monoexplore.sim.render_server`` (a fresh interpreter: nothing of the caller's
``__main__`` is re-imported), which builds the same :class:`~monoexplore.sim.render.MujocoRenderer`
(same scene, camera, noise seed, exposure) and renders each requested pose, in request order,
into a slot of a shared-memory ring; a one-line acknowledgement per frame comes back on a pipe.

The simulator asks for a frame at capture time (:meth:`submit`) and collects it when the frame
*arrives* (:meth:`result`), one camera latency later (100 ms: three frames): the render runs while
the main process steps physics and tracks the previous frame. Requests are served strictly in
order by one renderer, so the noise and exposure sequences -- and so the images -- are identical
to in-process rendering with the same seed (tested). Also usable synchronously (:meth:`render`).
"""

from __future__ import annotations

import logging
import pickle
import select
import subprocess
import sys
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

from monoexplore.bus.profile import stage as profile_stage
from monoexplore.errors import MonoexploreError
from monoexplore.geometry.camera import CameraModel
from monoexplore.sim.interfaces import FrameLost as InterfaceFrameLost
from monoexplore.worker_process import RestartBudget, stop_worker
from monoexplore.world.room import Room

log = logging.getLogger("monoexplore.sim")


@dataclass(frozen=True)
class RenderSpec:
    """Everything the worker needs to build the renderer (pickled to it at start)."""

    room: Room
    camera: CameraModel
    texels_per_m: float = 160.0
    noise_std: float = 2.0
    auto_exposure: bool = False
    seed: int = 0


class RenderWorkerError(MonoexploreError):
    """The render worker could not start, failed on a frame, or died."""


class _WorkerGone(RenderWorkerError):
    """The worker process is not there any more (its pipes broke)."""


class FrameLost(RenderWorkerError, InterfaceFrameLost):
    """A frame the worker died before delivering (issue 14): the camera dropped it."""


class ProcessRenderer:
    """A ``Renderer`` whose frames are made in a worker process, ``slots`` frames in flight."""

    def __init__(self, spec: RenderSpec, slots: int = 8, start_timeout_s: float = 120.0,
                 max_restarts: int = 2) -> None:
        if slots < 2:
            raise MonoexploreError(f"ProcessRenderer needs >= 2 slots, got {slots}")
        self.camera = spec.camera
        shape = (spec.camera.height, spec.camera.width, 3)
        self._shape, self._slots = shape, slots
        self._frame_bytes = int(np.prod(shape))
        self._shm: shared_memory.SharedMemory | None = shared_memory.SharedMemory(
            create=True, size=self._frame_bytes * slots)
        self._ring = np.ndarray((slots, *shape), np.uint8, buffer=self._shm.buf)
        self._next, self._acked = 0, 0  # next ticket to hand out; tickets rendered so far
        self._done: dict[int, np.ndarray] = {}
        self._spec, self._start_timeout_s = spec, start_timeout_s
        # (issue 14) a worker that dies is started again, at most max_restarts times; the
        # frames it had not delivered are lost (FrameLost); past that the camera is dead:
        # every later frame is lost too
        self.budget = RestartBudget(max_restarts)
        self.camera_dead = False
        self._lost: set[int] = set()
        self._proc: subprocess.Popen | None = None
        try:
            self._start()
        except RenderWorkerError:
            self.close()
            raise

    def _start(self) -> None:
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "monoexplore.sim.render_server"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        except OSError as exc:
            raise RenderWorkerError(f"render worker did not start: {exc}") from exc
        assert self._shm is not None
        self._send((self._spec, self._shm.name, self._slots))
        if not select.select([self._proc.stdout], [], [], self._start_timeout_s)[0]:
            raise RenderWorkerError(
                f"render worker not ready after {self._start_timeout_s:g} s")
        self._expect("ready")

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def status(self) -> dict[str, object]:
        return self.budget.status("render", camera_dead=self.camera_dead)

    def _lost_worker(self, why: object) -> None:
        """The worker died: its undelivered frames are lost; start another one (within
        ``max_restarts``) or declare the camera dead."""
        proc, self._proc = self._proc, None
        may_restart = self.budget.died(proc)
        self._lost.update(range(self._acked, self._next))
        self._acked = self._next
        if not may_restart:
            self.camera_dead = True
            log.warning("render worker died (%s): no restarts left, the camera is dead", why)
            return
        try:
            self._start()
        except RenderWorkerError as exc:
            self.camera_dead = True
            proc, self._proc = self._proc, None
            if proc is not None:
                stop_worker(proc, 1.0)
            log.warning("render worker died (%s) and did not restart (%s): the camera is dead",
                        why, exc)
            return
        self.budget.restarts += 1
        log.warning("render worker died (%s): restarted (%d of %d)", why,
                    self.budget.restarts, self.budget.max_restarts)

    # --- the protocol --------------------------------------------------------------------

    def _send(self, obj: object) -> None:
        proc = self._alive()
        try:
            pickle.dump(obj, proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)  # type: ignore[arg-type]
            proc.stdin.flush()  # type: ignore[union-attr]
        except (OSError, ValueError) as exc:
            raise _WorkerGone(f"render worker is gone: {exc}") from exc

    def _receive(self) -> tuple:
        proc = self._alive()
        try:
            return pickle.load(proc.stdout)  # type: ignore[arg-type]
        except (EOFError, OSError, pickle.UnpicklingError) as exc:
            raise _WorkerGone(f"render worker died (exit code {proc.poll()})") from exc

    def _expect(self, what: str) -> tuple:
        msg = self._receive()
        if msg[0] == "error":
            raise RenderWorkerError(f"render worker failed: {msg[1]}")
        if msg[0] != what:
            raise RenderWorkerError(f"render worker protocol: expected {what!r}, got {msg[0]!r}")
        return msg

    def _alive(self) -> subprocess.Popen:
        if self._proc is None:
            raise RenderWorkerError("renderer is closed")
        return self._proc

    def _collect_one(self) -> None:
        """Wait for the oldest outstanding frame and copy it out of its slot (the copy is
        image transport in the loop's CPU profile, the wait is not CPU)."""
        _, ticket = self._expect("done")
        if ticket != self._acked:
            raise RenderWorkerError(f"render worker out of order: {ticket} != {self._acked}")
        with profile_stage("image_transport"):
            self._done[ticket] = self._ring[ticket % self._slots].copy()
        self._acked += 1

    # --- the Renderer API ----------------------------------------------------------------

    def submit(self, T_world_cam: np.ndarray) -> int:
        """Queue a frame at pose ``T_world_cam``; returns the ticket for :meth:`result`."""
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise MonoexploreError(f"T_world_cam must be a finite 4x4 matrix, got shape {T.shape}")
        if self._shm is None:
            raise RenderWorkerError("renderer is closed")
        if self._proc is not None and self._proc.poll() is not None:  # died since last frame
            self._lost_worker(f"exit code {self._proc.returncode}")
        try:
            while self._next - self._acked >= self._slots - 1:  # ring full: free the oldest
                self._collect_one()
        except _WorkerGone as exc:
            self._lost_worker(exc)
        ticket = self._next
        self._next += 1
        if self.camera_dead:
            self._lost.add(ticket)
            self._acked = self._next
            return ticket
        try:
            self._send(("render", ticket, T))
        except _WorkerGone as exc:
            self._lost_worker(exc)  # the frames before this one are lost ...
            if not self.camera_dead:  # ... this one goes to the new worker
                self._lost.discard(ticket)
                self._acked = ticket
                try:
                    self._send(("render", ticket, T))
                except _WorkerGone as exc2:
                    self._lost_worker(exc2)
        return ticket

    def result(self, ticket: int) -> np.ndarray:
        """The frame of ``ticket`` (blocks until rendered); each ticket can be read once."""
        if not 0 <= ticket < self._next:
            raise MonoexploreError(f"unknown render ticket {ticket}")
        while ticket not in self._done:
            if ticket in self._lost:
                self._lost.discard(ticket)
                raise FrameLost(f"frame {ticket} lost with the render worker")
            if ticket < self._acked:
                raise MonoexploreError(f"render ticket {ticket} was already read")
            try:
                self._collect_one()
            except _WorkerGone as exc:
                self._lost_worker(exc)
        return self._done.pop(ticket)

    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Synchronous: submit and wait."""
        return self.result(self.submit(T_world_cam))

    # --- lifetime ------------------------------------------------------------------------

    def _release_shm(self) -> None:
        shm, self._shm = self._shm, None
        if shm is not None:
            self._ring = np.zeros((0, *self._shape), np.uint8)
            shm.close()
            shm.unlink()

    def close(self) -> None:
        """Stop the worker and free the shared memory. Idempotent."""
        proc, self._proc = self._proc, None
        if proc is not None:
            stop_worker(proc, 10.0)
        self._release_shm()

    def __enter__(self) -> ProcessRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # no module globals here: ``contextlib`` may be gone at interpreter shutdown (it
        # printed "Exception ignored in ProcessRenderer.__del__" after an emulator run)
        try:  # noqa: SIM105 -- shutdown: nothing left to free or report
            self.close()
        except Exception:
            pass
