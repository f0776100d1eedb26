"""A small Tello SDK 2.0 client: its own sockets (ports configurable, nothing global), a
state thread, a video thread that reassembles and decodes H.264 with PyAV and keeps only the
newest frame, and a command channel that matches each reply to its command.

Threads only receive and decode; nothing here flies on its own (the link-loss policy is the
backend's, :mod:`monoexplore.backends.tello.drone`)."""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from monoexplore.backends.h264 import capture_stamp, latency_ms
from monoexplore.backends.tello.protocol import (
    VIDEO_MTU,
    FrameAssembler,
    TelloPorts,
    TelloProtocolError,
    TelloState,
    format_rc,
    parse_state,
)
from monoexplore.errors import MonoexploreError

log = logging.getLogger(__name__)


class TelloLinkError(MonoexploreError):
    """No answer, or a refusal, from the drone."""


@dataclass(frozen=True, slots=True)
class StateSample:
    arrival_ns: int  # time.monotonic_ns() at arrival
    state: TelloState


@dataclass(frozen=True, slots=True)
class VideoFrame:
    arrival_ns: int  # time.monotonic_ns() when the last datagram of the frame arrived
    image: np.ndarray  # uint8 (h, w), grey
    decode_ms: float


class TelloClient:
    """Talks to one Tello at ``host``. ``bind_host`` is the local address the state and video
    sockets listen on (all interfaces by default, as a Tello sends to the client's address
    on the Wi-Fi)."""

    def __init__(self, host: str = "192.168.10.1", ports: TelloPorts | None = None,
                 bind_host: str = "", reply_timeout_s: float = 7.0) -> None:
        self.host, self.ports = host, ports or TelloPorts()
        self.reply_timeout_s = reply_timeout_s
        self._cmd = self._udp(bind_host, 0)
        self._state_sock = self._udp(bind_host, self.ports.state)
        self._video_sock = self._udp(bind_host, self.ports.video, rcvbuf=4 << 20)
        self._lock = threading.Lock()  # one command waits for its reply at a time
        self._states: deque[StateSample] = deque(maxlen=256)
        self._frame: VideoFrame | None = None
        self._frame_lock = threading.Lock()
        self._stop = threading.Event()
        self.counters = {"states": 0, "bad_states": 0, "frames": 0, "frames_replaced": 0,
                         "decode_errors": 0, "video_datagrams": 0, "stale_replies": 0}
        self.last_state_ns: int | None = None
        self.decode_ms: deque[float] = deque(maxlen=1000)  # per decoded frame, newest last
        # (issue 15) per frame an emulator stamped: (capture -> decoded, sent -> decoded) ms
        self.latency_ms: deque[tuple[float, float]] = deque(maxlen=1000)
        self._threads = [threading.Thread(target=self._state_loop, name="tello-state",
                                          daemon=True),
                         threading.Thread(target=self._video_loop, name="tello-video",
                                          daemon=True)]
        for t in self._threads:
            t.start()

    @staticmethod
    def _udp(host: str, port: int, rcvbuf: int | None = None) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if rcvbuf:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        try:
            s.bind((host, port))
        except OSError as exc:
            s.close()
            raise TelloLinkError(f"cannot listen on UDP {host or '*'}:{port}: {exc.strerror} "
                                 "(another Tello client running?)") from exc
        s.settimeout(0.2)
        return s

    # --- commands ----------------------------------------------------------------------------

    def command(self, text: str, timeout_s: float | None = None) -> str:
        """Send ``text`` and return the drone's reply (stripped). Replies left over from an
        earlier command (late ones) are discarded first, so a reply belongs to this command."""
        timeout = self.reply_timeout_s if timeout_s is None else timeout_s
        with self._lock:
            self._drain_replies()
            self._cmd.sendto(text.encode("ascii"), (self.host, self.ports.command))
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                try:
                    data, _ = self._cmd.recvfrom(2048)
                except TimeoutError:
                    continue
                except OSError as exc:
                    raise TelloLinkError(f"tello {text!r}: {exc}") from exc
                return data.decode("ascii", errors="replace").strip()
        raise TelloLinkError(f"tello {text!r}: no reply from {self.host} in {timeout:g} s")

    def command_ok(self, text: str, timeout_s: float | None = None) -> None:
        """:meth:`command`, and anything but ``ok`` (any case) is a TelloLinkError."""
        reply = self.command(text, timeout_s)
        if reply.lower() != "ok":
            raise TelloLinkError(f"tello {text!r}: {reply or 'empty reply'}")

    def send_nowait(self, text: str) -> None:
        """A command without a reply (``rc``; ``emergency`` may not answer)."""
        try:
            self._cmd.sendto(text.encode("ascii"), (self.host, self.ports.command))
        except OSError as exc:
            log.warning("tello %r not sent: %s", text, exc)

    def rc(self, sticks: tuple[int, int, int, int]) -> None:
        self.send_nowait(format_rc(sticks).decode("ascii"))

    def _drain_replies(self) -> None:
        self._cmd.setblocking(False)
        try:
            while True:
                self._cmd.recvfrom(2048)
                self.counters["stale_replies"] += 1
        except (BlockingIOError, OSError):
            pass
        finally:
            self._cmd.settimeout(0.2)

    # --- received data ---------------------------------------------------------------------

    def states(self) -> list[StateSample]:
        """The state samples that arrived since the last call, oldest first."""
        out = []
        while self._states:
            out.append(self._states.popleft())
        return out

    def take_frame(self) -> VideoFrame | None:
        """The newest decoded frame not taken yet (older untaken ones were replaced)."""
        with self._frame_lock:
            f, self._frame = self._frame, None
        return f

    def _state_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self._state_sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic_ns()
            try:
                st = parse_state(data)
            except (TelloProtocolError, UnicodeDecodeError) as exc:
                self.counters["bad_states"] += 1
                log.debug("dropped a tello state datagram: %s", exc)
                continue
            self.counters["states"] += 1
            self.last_state_ns = now
            self._states.append(StateSample(now, st))

    def _video_loop(self) -> None:
        import av  # PyAV: only the video thread needs it

        codec = av.CodecContext.create("h264", "r")
        assembler = FrameAssembler(VIDEO_MTU)
        while not self._stop.is_set():
            try:
                data = self._video_sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.counters["video_datagrams"] += 1
            for au in assembler.feed(data):
                now = time.monotonic_ns()
                t0 = time.perf_counter()
                stamp = capture_stamp(au)
                try:
                    frames = codec.decode(av.Packet(au))
                except av.error.FFmpegError as exc:  # joined mid-stream, a lost datagram
                    self.counters["decode_errors"] += 1
                    log.debug("tello video: %s", exc)
                    continue
                for fr in frames:
                    img = fr.to_ndarray(format="gray")
                    f = VideoFrame(now, img, (time.perf_counter() - t0) * 1e3)
                    self.decode_ms.append(f.decode_ms)
                    if stamp is not None:
                        self.latency_ms.append(latency_ms(stamp))
                    with self._frame_lock:
                        if self._frame is not None:
                            self.counters["frames_replaced"] += 1
                        self._frame = f
                    self.counters["frames"] += 1

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        for s in (self._cmd, self._state_sock, self._video_sock):
            s.close()
