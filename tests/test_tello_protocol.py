"""Issue 15: the Tello SDK 2.0 wire protocol as pure functions (state string, rc sticks,
frames and units, H.264 over 1460-byte datagrams), on exact cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monoexplore.backends.h264 import nal_type, nal_units
from monoexplore.backends.tello.protocol import (
    VIDEO_MTU,
    FrameAssembler,
    RcScale,
    TelloPorts,
    TelloProtocolError,
    altimeter_range_m,
    cmd_from_rc,
    format_rc,
    format_state,
    navdata_from_state,
    packetize,
    parse_rc,
    parse_state,
    rc_from_cmd,
    state_from_navdata,
    tof_cm_from_range,
)
from monoexplore.errors import ConfigError
from monoexplore.messages import CmdVel, FlightState, Header, Navdata

SAMPLE = (b"mid:-1;x:0;y:0;z:0;mpry:0,0,0;pitch:0;roll:5;yaw:0;vgx:0;vgy:0;vgz:0;templ:46;"
          b"temph:49;tof:10;h:0;bat:100;baro:18.92;time:0;agx:-12.00;agy:16.00;agz:-993.00;\r\n")


def test_the_sdk_sample_state_string_parses_to_its_fields():
    s = parse_state(SAMPLE)
    assert (s.pitch_deg, s.roll_deg, s.yaw_deg) == (0.0, 5.0, 0.0)
    assert (s.tof_cm, s.h_cm, s.bat_pct, s.baro_m) == (10.0, 0.0, 100.0, 18.92)
    assert (s.agx, s.agy, s.agz) == (-12.0, 16.0, -993.0)
    assert s.extra == {"mpry": "0,0,0"}  # commas: kept as a string


def test_unknown_keys_are_kept_and_a_bad_datagram_is_refused_whole():
    assert parse_state(SAMPLE.replace(b"mid:-1;", b"mid:-1;newkey:abc;")).extra["newkey"] == "abc"
    with pytest.raises(TelloProtocolError, match="missing bat"):
        parse_state(SAMPLE.replace(b"bat:100;", b""))
    with pytest.raises(TelloProtocolError, match="vgx"):
        parse_state(SAMPLE.replace(b"vgx:0;", b"vgx:fast;"))
    with pytest.raises(TelloProtocolError, match="key:value"):
        parse_state(b"pitch 0;")
    with pytest.raises(UnicodeDecodeError):
        parse_state(b"\xff\xfe")


def test_no_echo_from_the_tof_is_nan_not_ten_centimetres():
    assert math.isnan(altimeter_range_m(parse_state(SAMPLE)))  # tof 10 = no echo
    assert altimeter_range_m(parse_state(SAMPLE.replace(b"tof:10;", b"tof:87;"))) == 0.87


def test_navdata_is_flu_and_si():
    """Tello: pitch up positive, yaw clockwise, vgy right, vgz down, dm/s. Stack: FLU."""
    s = parse_state(b"pitch:10;roll:-5;yaw:90;vgx:3;vgy:2;vgz:-1;tof:120;h:110;bat:80;"
                    b"agx:0;agy:0;agz:-1000;")
    n = navdata_from_state(s, Header(1, 5, "base_link"), FlightState.HOVERING)
    assert n.pitch_rad == pytest.approx(-math.radians(10))
    assert n.roll_rad == pytest.approx(math.radians(-5))
    assert n.yaw_rad == pytest.approx(-math.pi / 2)  # 90 deg clockwise = -90 deg CCW
    assert (n.vx_mps, n.vy_mps, n.vz_mps) == pytest.approx((0.3, -0.2, 0.1))
    assert n.altitude_m == pytest.approx(1.2) and n.battery_pct == 80.0
    assert n.accel_mps2 == pytest.approx((0.0, 0.0, 9.80665))  # at rest: +1 g up
    assert n.state is FlightState.HOVERING


def test_the_tof_is_the_range_sensors_reading_or_ten_without_an_echo():
    assert tof_cm_from_range(1.234) == pytest.approx(123.4)
    assert tof_cm_from_range(0.29) == 10.0 and tof_cm_from_range(math.nan) == 10.0
    n = Navdata(Header(0, 0, "base_link"), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5, 50.0,
                FlightState.FLYING)
    assert state_from_navdata(n, 150.0).tof_cm == pytest.approx(150.0)  # from the navdata
    # the emulator passes its ultrasound range: over a 0.75 m desk the ToF reads 0.75 m
    assert state_from_navdata(n, 150.0, range_m=0.75).tof_cm == pytest.approx(75.0)
    assert state_from_navdata(n, 150.0, range_m=math.nan).tof_cm == 10.0


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi),
       st.floats(-2, 2), st.floats(-2, 2), st.floats(-1, 1), st.floats(0.31, 5.0))
def test_the_emulators_state_is_the_inverse_to_the_tellos_resolution(roll, pitch, yaw, vx, vy,
                                                                     vz, alt):
    n = Navdata(Header(0, 0, "base_link"), roll, pitch, yaw, vx, vy, vz, alt, 50.0,
                FlightState.FLYING, accel_mps2=(0.1, -0.2, 9.8))
    back = navdata_from_state(parse_state(format_state(state_from_navdata(n, 100.0))),
                              n.header, FlightState.FLYING)
    deg = math.radians(0.5) + 1e-9  # integer degrees
    assert abs(back.roll_rad - roll) <= deg and abs(back.pitch_rad - pitch) <= deg
    assert abs(math.remainder(back.yaw_rad - yaw, 2 * math.pi)) <= deg
    for a, b in ((back.vx_mps, vx), (back.vy_mps, vy), (back.vz_mps, vz)):
        assert abs(a - b) <= 0.05 + 1e-9  # integer dm/s
    assert abs(back.altitude_m - alt) <= 0.005 + 1e-9  # integer cm
    assert back.accel_mps2 == pytest.approx((0.1, -0.2, 9.8), abs=0.01)


def test_rc_sticks_from_the_normalised_command():
    assert rc_from_cmd(CmdVel(0.5, 0.0, 0.0, 0.0)) == (0, 50, 0, 0)  # forward = pitch forward
    assert rc_from_cmd(CmdVel(0.0, 0.3, 0.0, 0.0)) == (-30, 0, 0, 0)  # left = roll left
    assert rc_from_cmd(CmdVel(0.0, 0.0, -0.2, 0.0)) == (0, 0, -20, 0)  # down
    assert rc_from_cmd(CmdVel(0.0, 0.0, 0.0, 1.0)) == (0, 0, 0, -100)  # CCW = yaw left
    assert rc_from_cmd(CmdVel(2.0, -3.0, 0.0, 0.0)) == (100, 100, 0, 0)  # clipped
    assert rc_from_cmd(CmdVel(float("nan"), 0.1, 0.0, 0.0)) == (-10, 0, 0, 0)  # NaN axis: 0
    assert rc_from_cmd(CmdVel(1.0, 0.0, 0.0, 0.0), RcScale(pitch=40.0)) == (0, 40, 0, 0)
    assert format_rc((1, -2, 3, -4)) == b"rc 1 -2 3 -4"
    # the emulator's side: the inverse (roll left 30, pitch forward 50, down 20, yaw left)
    assert cmd_from_rc(-30, 50, -20, -100) == CmdVel(0.5, 0.3, -0.2, 1.0)
    cmd = CmdVel(0.25, -0.5, 0.75, -0.1)
    assert cmd_from_rc(*rc_from_cmd(cmd)) == cmd


def test_rc_takes_four_integers_within_the_sticks():
    assert parse_rc("rc 0 -100 100 5") == (0, -100, 100, 5)
    for bad in ("rc 0 0 0", "rc 0.5 0 0 0", "rc 0 0 0 101", "rcx 0 0 0 0", "takeoff"):
        with pytest.raises(TelloProtocolError):
            parse_rc(bad)
    with pytest.raises(ConfigError, match="rc scale"):
        RcScale(yaw=0.0)
    with pytest.raises(ConfigError, match="port"):
        TelloPorts(command=70000)


def _encoded_frames(n: int = 20) -> list[bytes]:
    from monoexplore.emulate.link import H264Encoder as _Encoder

    rng = np.random.default_rng(3)
    img = (rng.random((72, 96)) * 255).astype(np.uint8)
    enc = _Encoder(96, 72, 30.0, gop=5)
    aus = []
    for k in range(n):
        aus.extend(enc.encode(np.roll(img, 2 * k, axis=1)))
    return aus


def test_frames_travel_as_tello_datagrams_and_decode_on_the_other_side():
    """SPS and PPS alone in small datagrams before each IDR, the rest in 1460-byte pieces,
    a short one ending each frame; the assembler gives back whole frames that PyAV
    decodes, one picture per frame sent."""
    import av

    aus = _encoded_frames()
    assert len(aus) == 20
    idr = [au for au in aus if any(nal_type(n) == 5 for n in nal_units(au))]
    assert len(idr) == 4  # GOP 5
    asm, dec, got = FrameAssembler(), av.CodecContext.create("h264", "r"), 0
    for au in aus:
        grams = packetize(au)
        assert all(len(g) <= VIDEO_MTU for g in grams) and len(grams[-1]) < VIDEO_MTU
        if au in idr:
            assert [nal_type(g) for g in grams[:2]] == [7, 8]  # SPS, PPS first, alone
        out = [f for g in grams for f in asm.feed(g)]
        assert len(out) == 1  # exactly one frame back per frame sent
        for f in out:
            got += len(dec.decode(av.Packet(f)))
    got += len(dec.decode(None))
    assert got == 20


def test_a_frame_of_exactly_n_datagrams_still_ends():
    """A body that is a multiple of 1460 bytes would never end with a short datagram: the
    sender appends a filler NAL; and a new frame's first datagram closes a frame left open."""
    body = b"\x00\x00\x00\x01\x65" + b"\x11" * (2 * VIDEO_MTU - 5)
    grams = packetize(body)
    assert len(grams) == 3 and len(grams[-1]) == 5 and nal_type(grams[-1]) == 12
    asm = FrameAssembler()
    assert [len(f) for g in grams for f in asm.feed(g)] == [2 * VIDEO_MTU + 5]
    asm = FrameAssembler()
    assert asm.feed(body[:VIDEO_MTU]) == [] and asm.feed(body[VIDEO_MTU:]) == []  # open
    nxt = b"\x00\x00\x00\x01\x41\x9a" + b"\x22" * 10  # next frame: a slice at macroblock 0
    assert asm.feed(nxt) == [body, nxt]


def test_a_lost_end_of_frame_does_not_grow_the_buffer_without_bound():
    asm = FrameAssembler(max_bytes=10 * VIDEO_MTU)
    piece = b"\x00\x00\x00\x01\x65" + b"\x11" * (VIDEO_MTU - 5)
    for _ in range(25):
        asm.feed(piece[:4] + b"\x33" * (VIDEO_MTU - 4))  # mid-frame pieces, no end
    assert asm.overflows >= 2


def test_an_emulators_truth_log_is_a_tum_trajectory_and_a_summary(tmp_path):
    """Scoring a run flown through the wire needs the emulator's truth: TUM lines (unix
    time, x y z, a yaw quaternion) at its period, and PATH.json written once at close."""
    import json
    import time as _time

    from monoexplore.emulate.link import TruthLog

    class _Truth:
        position = np.array([1.0, 2.0, 0.5])
        yaw = math.pi / 2

    log = TruthLog(tmp_path / "t.tum", _Truth(), lambda: {"collisions": 0}, period_s=0.05)
    for k in range(10):  # 0.0 .. 0.09 s: two samples at a 0.05 s period
        log.sample(k * 0.01)
    log.close()
    log.close()  # idempotent
    lines = (tmp_path / "t.tum").read_text().splitlines()
    assert lines[0].startswith("# timestamp") and len(lines) == 3
    t, x, y, z, qx, qy, qz, qw = (float(v) for v in lines[1].split())
    assert abs(t - _time.time()) < 60 and (x, y, z) == (1.0, 2.0, 0.5)
    assert (qx, qy) == (0.0, 0.0) and (qz, qw) == pytest.approx((math.sqrt(0.5),) * 2, abs=1e-6)
    assert json.loads((tmp_path / "t.json").read_text()) == {"collisions": 0}


def test_an_emulators_capture_stamp_rides_in_an_sei_before_the_first_slice():
    """(issue 15) The capture and send times an emulator writes (microseconds) come back from
    the access unit, through the Tello's packetisation and our frame assembler, and PyAV
    decodes the stamped frame; an access unit without the stamp gives None."""
    import numpy as np

    from monoexplore.backends.h264 import (
        capture_stamp,
        capture_stamp_sei,
        nal_type,
        nal_units,
        with_nal_before_first_slice,
    )
    from monoexplore.backends.tello.protocol import FrameAssembler, packetize
    from monoexplore.emulate.link import H264Encoder

    enc = H264Encoder(160, 120, 30.0)
    img = (np.indices((120, 160)).sum(axis=0) % 256).astype(np.uint8)
    au = enc.encode(img)[0]
    assert capture_stamp(au) is None
    stamped = with_nal_before_first_slice(au, capture_stamp_sei(1766512345.123456,
                                                                1766512345.223457))
    types = [nal_type(n) for n in nal_units(stamped)]
    first_slice = next(i for i, t in enumerate(types) if t in (1, 5))
    assert types[first_slice - 1] == 6 and types[:2] == [7, 8]
    asm, out = FrameAssembler(), []
    for d in packetize(stamped):
        out += asm.feed(d)
    assert len(out) == 1
    cap, sent = capture_stamp(out[0])
    assert cap == pytest.approx(1766512345.123456, abs=1e-6)
    assert sent == pytest.approx(1766512345.223457, abs=1e-6)
    import av

    codec = av.CodecContext.create("h264", "r")
    frames = codec.decode(av.Packet(out[0]))
    assert len(frames) == 1 and frames[0].width == 160
