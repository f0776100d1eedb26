"""Bad input, tried systematically (issue 14 item 4): every row is one bad input to the CLI or
to a file it reads. Each must end in one line naming the problem, exit status 2, no
traceback, and nothing written half-way that looks complete (a given ``--out`` is not
created, an existing one is left as it was)."""

from __future__ import annotations

import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from monoexplore.cli import main

GOOD_ROOM = ("version: 1\nname: box\noutline: [[0, 0], [5, 0], [5, 4], [0, 4]]\n"
             "start: {position: [2.5, 2.0], yaw: 0.0}\n")


@dataclass(frozen=True)
class Bad:
    name: str
    argv: Callable[[Path], list[str]]  # tmp folder -> arguments
    says: str  # a piece of the one-line error
    prepare: Callable[[Path], None] | None = None
    out: str | None = None  # a path (under tmp) that must not exist afterwards


def _file(name: str, text: str) -> Callable[[Path], None]:
    return lambda d: (d / name).write_text(text)


def _bytes(name: str, data: bytes) -> Callable[[Path], None]:
    return lambda d: (d / name).write_bytes(data)


def _dataset(d: Path, *, complete: bool = True, width: int | None = None) -> None:
    """A small EuRoC dataset of random frames; optionally left unfinished or with a
    calibration whose image size is not the frames'."""
    from monoexplore.dataset import EurocWriter
    from monoexplore.geometry.camera import ardrone_front_camera
    from monoexplore.geometry.transforms import R_BODY_CAM, make_T
    from monoexplore.messages import Header, Image

    root, rng = d / "ds", np.random.default_rng(0)
    w = EurocWriter(root, ardrone_front_camera(), make_T(R_BODY_CAM, [0.2, 0, 0]),
                    {"room": "box", "trajectory": "survey"})
    for i in range(3):
        t = 1_000_000_000 + i * 33_333_333
        w.write_image(Image(Header(i, t, "camera"), rng.integers(0, 255, (360, 640, 3),
                                                                  dtype=np.uint8)), t)
    w.close()
    if complete:
        w.finish()
    if width is not None:
        cal = root / "mav0" / "cam0" / "camera_info.yaml"
        info = yaml.safe_load(cal.read_text())
        info["image_width"] = width
        cal.write_text(yaml.safe_dump(info))


def _busy_port() -> tuple[socket.socket, int]:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s, s.getsockname()[1]


_HOLD: list[socket.socket] = []


def _port_in_use(d: Path) -> None:
    s, port = _busy_port()
    _HOLD.append(s)
    (d / "port").write_text(str(port))


CASES = [
    # --- room files and room specs ---
    Bad("room: malformed YAML", lambda d: ["explore", "--room", str(d / "r.yaml"), "--out",
        str(d / "o")], "YAML error", _file("r.yaml", GOOD_ROOM + "outline: [[0, 0]\n"), "o"),
    Bad("room: unknown key", lambda d: ["explore", "--room", str(d / "r.yaml"), "--out",
        str(d / "o")], "room field 'bogus': unknown key", _file("r.yaml", GOOD_ROOM + "bogus: 1\n"),
        "o"),
    Bad("room: NaN coordinate", lambda d: ["explore", "--room", str(d / "r.yaml"), "--out",
        str(d / "o")], "must be finite", _file("r.yaml", GOOD_ROOM.replace("[5, 4]", "[5, .nan]")),
        "o"),
    Bad("room: no such file", lambda d: ["explore", "--room", str(d / "none.yaml"), "--out",
        str(d / "o")], "no such file", None, "o"),
    Bad("room: gen: without a seed", lambda _d: ["check-room", "gen:abc"], "expected gen:N"),
    Bad("room: gen: range backwards", lambda d: ["bench", "explore", "--rooms", "gen:5-2",
        "--out", str(d / "o")], "range runs backwards", None, "o"),
    Bad("room: gen: open range", lambda d: ["bench", "explore", "--rooms", "gen:1-", "--out",
        str(d / "o")], "expected gen:N or gen:A-B", None, "o"),
    Bad("check-room: a folder", lambda d: ["check-room", str(d)], "no such file"),
    # --- configuration files ---
    Bad("config: no such file", lambda d: ["explore", "--config", str(d / "none.yaml"),
        "--out", str(d / "o")], "none.yaml", None, "o"),
    Bad("config: unknown key", lambda d: ["explore", "--config", str(d / "c.yaml"), "--out",
        str(d / "o")], "mission.bogus", _file("c.yaml", "mission:\n  bogus: 1\n"), "o"),
    Bad("config: NaN value", lambda d: ["explore", "--config", str(d / "c.yaml"), "--out",
        str(d / "o")], "mission.step_m", _file("c.yaml", "mission:\n  step_m: .nan\n"), "o"),
    Bad("config: not a mapping", lambda d: ["bench", "control", "--config", str(d / "c.yaml")],
        "c.yaml", _file("c.yaml", "- 1\n- 2\n")),
    # --- numeric flags ---
    Bad("negative flight time", lambda d: ["explore", "--max-flight-time", "-5", "--out",
        str(d / "o")], "max_flight_time_s", None, "o"),
    Bad("negative seed", lambda d: ["explore", "--seed", "-1", "--out", str(d / "o")],
        "--seed", None, "o"),
    Bad("negative jobs", lambda d: ["bench", "explore", "--jobs", "-1", "--out", str(d / "o")],
        "--jobs", None, "o"),
    Bad("zero seeds", lambda d: ["bench", "explore", "--seeds", "0", "--out", str(d / "o")],
        "--seeds", None, "o"),
    Bad("unknown strategy", lambda d: ["bench", "explore", "--strategies", "bogus", "--out",
        str(d / "o")], "unknown 'bogus'", None, "o"),
    Bad("absurd recording length", lambda d: ["record", "--room", "airlab", "--trajectory",
        "survey", "--seconds", "1e9", "--out", str(d / "o")], "at most 3600", None, "o"),
    Bad("record: the simulator without a trajectory", lambda d: ["record", "--room", "airlab",
        "--out", str(d / "o")], "needs --room and --trajectory", None, "o"),
    Bad("record: a hardware drone given a room", lambda d: ["record", "--drone",
        "tello:127.0.0.1", "--room", "airlab", "--out", str(d / "o")],
        "carried by hand, not flown", None, "o"),
    Bad("negative frames", lambda d: ["bench", "render", "--frames", "-3", "--json",
        str(d / "r.json")], "frames must be >= 1", None, "r.json"),
    Bad("NaN pose", lambda d: ["render", "--room", "airlab", "--pose", "nan", "0", "1", "0",
        "--out", str(d / "v.png")], "must be finite", None, "v.png"),
    Bad("negative generator seed", lambda d: ["rooms", "generate", "--seed", "-3", "--out",
        str(d / "g.yaml")], "--seed", None, "g.yaml"),
    Bad("port out of range", lambda _d: ["station", "--port", "70000"], "station.port"),
    Bad("port in use", lambda d: ["station", "--port", (d / "port").read_text(), "--out",
        str(d / "o")], "address already in use", _port_in_use, "o"),
    Bad("unknown drone backend", lambda d: ["explore", "--drone", "bebop", "--out",
        str(d / "o")], "unknown backend 'bebop'", None, "o"),
    # --- emulators (issue 15): refused before the simulator starts ---
    Bad("emulator ports not three numbers", lambda _d: ["emulate", "tello", "--ports",
        "8889,8890"], "need three port numbers"),
    Bad("emulator loss not a probability", lambda _d: ["emulate", "ardrone", "--loss", "1.5"],
        "--loss must be a probability"),
    Bad("emulator port out of range", lambda _d: ["emulate", "tello", "--ports",
        "8889,8890,70000"], "tello port video must be 0..65535"),
    Bad("emulator fps beyond the camera", lambda _d: ["emulate", "tello", "--fps", "100"],
        "--fps must be in [1, 30]"),
    # --- output folders ---
    Bad("--out is a file", lambda d: ["explore", "--out", str(d / "f")], "is a file",
        _file("f", "x")),
    Bad("--out holds an earlier run", lambda d: ["explore", "--out", str(d / "run")],
        "already holds files", lambda d: (d / "run").mkdir() or (d / "run" / "report.json")
        .write_text("{}")),
    Bad("--out cannot be created", lambda _d: ["explore", "--out", "/proc/monoexplore/run"],
        "cannot create it"),
    # --- recordings ---
    Bad("replay: not an MCAP", lambda d: ["replay", str(d / "x.mcap")], "is not an MCAP file",
        _file("x.mcap", "not an mcap\n")),
    Bad("replay: empty file", lambda d: ["replay", str(d / "x.mcap")], "holds no recorded",
        _bytes("x.mcap", b"")),
    Bad("replay: truncated MCAP header", lambda d: ["replay", str(d / "x.mcap")], "x.mcap",
        _bytes("x.mcap", b"\x89MCAP0\r\n\x01")),
    Bad("replay: no such file", lambda d: ["replay", str(d / "none.mcap")], "does not exist"),
    Bad("station replay: not an MCAP", lambda d: ["station", "--port", "0", "--replay",
        str(d / "x.mcap")], "x.mcap holds no messages", _file("x.mcap", "junk")),
    # --- datasets and calibrations ---
    Bad("dataset: a folder of other files", lambda d: ["bench", "slam", "--dataset",
        str(d / "mine"), "--json", str(d / "s.json")], "is not a EuRoC dataset",
        lambda d: (d / "mine").mkdir() or (d / "mine" / "notes.txt").write_text("x"), "s.json"),
    Bad("dataset: foreign EuRoC folder (no calibration)", lambda d: ["identify", "--dataset",
        str(d / "eu")], "calibration file not found",
        lambda d: (d / "eu" / "mav0" / "cam0").mkdir(parents=True)),
    Bad("dataset: no mav0", lambda d: ["identify", "--dataset", str(d / "none")],
        "not a EuRoC/ASL dataset"),
    Bad("dataset: recording did not finish", lambda d: ["bench", "slam", "--dataset",
        str(d / "ds"), "--json", str(d / "s.json")], "did not finish",
        lambda d: _dataset(d, complete=False), "s.json"),
    Bad("calibration: wrong image size", lambda d: ["bench", "slam", "--dataset",
        str(d / "ds"), "--json", str(d / "s.json"), "--inline-mapper"], "calibration is 320x",
        lambda d: _dataset(d, width=320), "s.json"),
]


def test_the_table_has_at_least_25_bad_inputs() -> None:
    assert len(CASES) >= 25 and len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_a_bad_input_is_one_clear_line_and_exit_2(case: Bad, tmp_path: Path, capsys) -> None:
    if case.prepare is not None:
        case.prepare(tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    try:
        code = main(case.argv(tmp_path))
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert case.says in err, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("monoexplore")]
    assert len(lines) == 1, err  # one line names the problem (argparse adds its usage)
    if case.out is not None:
        assert not (tmp_path / case.out).exists(), f"{case.out} was written"
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert after == before, "files appeared or vanished"
