"""Issue 15: the AR.Drone 2.0 wire protocol as pure functions (AT commands, navdata, PaVE),
on exact cases from the SDK and HARDWARE.md."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monoexplore.backends.ardrone.protocol import (
    CTRL_HOVERING,
    FRAME_IDR,
    REF_BASE,
    STATE_EMERGENCY,
    STATE_FLYING,
    ArdroneProtocolError,
    AtSequencer,
    NavdataPacket,
    PaveHeader,
    PaveReader,
    at,
    at_pcmd,
    at_ref,
    cmd_from_pcmd,
    f2i,
    i2f,
    navdata_from_packet,
    pack_navdata,
    pack_pave,
    packet_from_navdata,
    parse_at,
    parse_navdata,
    pcmd_args,
)
from monoexplore.messages import CmdVel, FlightState, Header, Navdata


def test_floats_travel_as_the_int32_with_their_bits():
    assert f2i(-0.8) == -1085485875 and f2i(0.75) == 1061158912  # HARDWARE.md's examples
    assert i2f(f2i(0.1)) == pytest.approx(0.1, rel=1e-7)


def test_at_commands_as_the_sdk_formats_them():
    assert at_ref(5, takeoff=True) == "AT*REF=5,290718208\r"
    assert at_ref(6, takeoff=False) == "AT*REF=6,290717696\r"
    assert at_ref(7, False, emergency=True) == "AT*REF=7,290717952\r"
    assert at("CONFIG", 3, "general:navdata_demo", "TRUE") == (
        'AT*CONFIG=3,"general:navdata_demo","TRUE"\r')
    assert at("COMWDG", 9) == "AT*COMWDG=9\r"
    # forward 0.8 = pitch -0.8 (nose down), left 0.5 = roll -0.5, CCW 0.75 = yaw -0.75
    assert at_pcmd(10, CmdVel(0.8, 0.5, 0.0, 0.75)) == (
        f"AT*PCMD=10,1,{f2i(-0.5)},{f2i(-0.8)},0,{f2i(-0.75)}\r")
    assert at_pcmd(11, CmdVel()) == "AT*PCMD=11,0,0,0,0,0\r"  # all zero: hover flag
    assert pcmd_args(CmdVel(float("nan"), 0.0, 0.2, 0.0))[0] == 1


def test_the_emulator_reads_what_the_client_writes():
    dgram = (at_ref(1, True) + at_pcmd(2, CmdVel(0.3, -0.2, 0.1, -0.4))
             + 'AT*CONFIG=3,"a:b","x,y"\n').encode()
    cmds = parse_at(dgram)
    assert [c.name for c in cmds] == ["REF", "PCMD", "CONFIG"] and [c.seq for c in cmds] == [
        1, 2, 3]
    assert cmds[0].ints() == (REF_BASE | 1 << 9,)
    flag, *vals = cmds[1].ints()
    back = cmd_from_pcmd(flag, *(i2f(v) for v in vals))
    assert (back.linear_x, back.linear_y, back.linear_z, back.angular_z) == pytest.approx(
        (0.3, -0.2, 0.1, -0.4), abs=1e-7)  # float32 on the wire
    assert cmds[2].args == ("a:b", "x,y")  # a quoted comma stays in its string
    assert cmd_from_pcmd(0, 0.5, 0.5, 0.5, 0.5) == CmdVel()  # flag 0: hover
    for bad in (b"REF=1,2\r", b"AT*REF\r", b"AT*REF=x,1\r", b"A" * 1025):
        with pytest.raises(ArdroneProtocolError):
            parse_at(bad)


def test_sequence_numbers_must_increase_and_one_restarts():
    s = AtSequencer()
    assert [s.accept(n) for n in (1, 2, 2, 5, 3, 6, 1, 2)] == [
        True, True, False, True, False, True, True, True]
    assert s.dropped == 2


def test_navdata_packs_and_parses_with_its_checksum():
    p = NavdataPacket(state=1 << STATE_FLYING, sequence=42, ctrl_state=CTRL_HOVERING << 16,
                      battery_pct=77, theta_mdeg=-1500.0, phi_mdeg=250.0, psi_mdeg=90000.0,
                      altitude_mm=1020, vx_mmps=300.0, vy_mmps=-100.0, vz_mmps=20.0, frames=9,
                      accs_mg=(10.0, -20.0, -1000.0), gyros_dps=(1.0, 2.0, 3.0))
    raw = pack_navdata(p)
    assert struct.unpack_from("<I", raw)[0] == 0x55667788
    assert struct.unpack_from("<HH", raw, 16) == (0, 148)  # the demo option's tag and size
    assert raw[-8:-4] == b"\xff\xff\x08\x00"  # checksum option last
    q = parse_navdata(raw)
    assert q == p
    assert q.major == CTRL_HOVERING
    bad = bytearray(raw)
    bad[30] ^= 0xFF
    with pytest.raises(ArdroneProtocolError, match="checksum"):
        parse_navdata(bytes(bad))
    with pytest.raises(ArdroneProtocolError, match="header"):
        parse_navdata(b"\x00" * 40)
    with pytest.raises(ArdroneProtocolError, match="overruns"):
        parse_navdata(raw[:60])


def test_navdata_in_the_stacks_frames():
    p = NavdataPacket(state=1 << STATE_FLYING, sequence=1, ctrl_state=CTRL_HOVERING << 16,
                      theta_mdeg=2000.0, phi_mdeg=-1000.0, psi_mdeg=-45000.0, altitude_mm=0,
                      vx_mmps=100.0, vy_mmps=200.0, vz_mmps=-300.0)
    n = navdata_from_packet(p, Header(1, 0, "base_link"))
    assert n.pitch_rad == pytest.approx(-math.radians(2.0))  # nose up: negative in FLU
    assert n.roll_rad == pytest.approx(math.radians(-1.0))
    assert n.yaw_rad == pytest.approx(math.radians(45.0))  # 45 deg counter-clockwise
    assert (n.vx_mps, n.vy_mps, n.vz_mps) == pytest.approx((0.1, -0.2, 0.3))
    assert math.isnan(n.altitude_m) and n.state is FlightState.HOVERING
    em = NavdataPacket(state=1 << STATE_EMERGENCY, sequence=2)
    assert navdata_from_packet(em, Header(2, 0, "base_link")).state is FlightState.EMERGENCY


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-3.1, 3.1), st.floats(-2, 2),
       st.floats(-2, 2), st.floats(-1, 1), st.floats(0.01, 5.0),
       st.sampled_from([FlightState.LANDED, FlightState.FLYING, FlightState.HOVERING,
                        FlightState.TAKING_OFF, FlightState.LANDING]))
def test_the_emulators_packet_is_the_inverse(roll, pitch, yaw, vx, vy, vz, alt, state):
    n = Navdata(Header(0, 0, "base_link"), roll, pitch, yaw, vx, vy, vz, alt, 60.0, state,
                gyro_radps=(0.01, -0.02, 0.03), accel_mps2=(0.1, -0.2, 9.8))
    back = navdata_from_packet(parse_navdata(pack_navdata(packet_from_navdata(n, 0, 1))),
                               n.header)
    for a, b in ((back.roll_rad, roll), (back.pitch_rad, pitch), (back.yaw_rad, yaw),
                 (back.vx_mps, vx), (back.vy_mps, vy), (back.vz_mps, vz)):
        assert a == pytest.approx(b, abs=1e-5)
    assert back.altitude_m == pytest.approx(alt, abs=5e-4)  # integer mm
    assert back.state is state
    assert back.gyro_radps == pytest.approx((0.01, -0.02, 0.03), abs=1e-6)
    assert back.accel_mps2 == pytest.approx((0.1, -0.2, 9.8), abs=1e-4)


def test_pave_frames_come_back_whole_from_any_split_of_the_tcp_stream():
    frames = [pack_pave(PaveHeader(0, k, 33 * k, FRAME_IDR if k % 3 == 0 else 3),
                        bytes([k]) * (100 + 50 * k)) for k in range(6)]
    stream = b"junk" + b"".join(frames)
    for step in (1, 7, 64, 1000, len(stream)):
        r = PaveReader()
        got = [x for i in range(0, len(stream), step) for x in r.feed(stream[i:i + step])]
        assert [h.frame_number for h, _ in got] == list(range(6))
        assert [len(b) for _, b in got] == [100 + 50 * k for k in range(6)]
        assert got[3][0].frame_type == FRAME_IDR and got[3][0].display_wh == (640, 360)
        assert r.skipped == 4  # the junk before the first signature


def test_ardrone_sdks_video_decoder_rejects_a_frame_laid_out_as_the_sdk_says():
    """The evidence for the client bug the link test pins: one real x264 frame in a PaVE
    header as ``video_encapsulation.h`` lays it out -- our reader and PyAV decode it, and
    ardrone-sdk 0.4.4's decoder refuses it on its size check (it indexes the codec byte as
    the header size)."""
    import av

    video = pytest.importorskip("ardrone.video", reason="pip install ardrone-sdk==0.4.4")
    from monoexplore.emulate.link import H264Encoder

    img = (np.random.default_rng(0).random((48, 64)) * 255).astype(np.uint8)
    (au,) = H264Encoder(64, 48, 30.0).encode(img)
    pave = pack_pave(PaveHeader(len(au), 1, 0, FRAME_IDR, (64, 48), (64, 48)), au)
    ((h, payload),) = list(PaveReader().feed(pave))
    assert h.header_size == 64 and payload == au
    assert len(av.CodecContext.create("h264", "r").decode(av.Packet(payload))) == 1
    with pytest.raises(video.DecodeError, match="size did not match"):
        video.Decoder().decode(pave)
