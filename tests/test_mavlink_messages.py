"""The vehicle's message encoders, schedule and protocol checks, without a socket: a
sample in, pymavlink messages out, packed and decoded as a ground station would."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from fdm_explorer.config import OriginConfig  # noqa: E402
from fdm_explorer.ground.mavlink import dialect, mavutil, messages  # noqa: E402
from fdm_explorer.ground.mavlink.offboard import (  # noqa: E402
    POSITION_GAIN_PER_S,
    VELOCITY_GAIN_PER_S,
    Setpoint,
    asks_for_yaw,
    outer_loop,
    setpoint_of,
    setpoint_rejection,
)
from fdm_explorer.ground.mavlink.params import Param, param_value, refusal  # noqa: E402
from fdm_explorer.ground.telemetry import Sample  # noqa: E402

MOD = dialect()
PACKER = MOD.MAVLink(None, srcSystem=1, srcComponent=1)
PARSER = MOD.MAVLink(None)


def wire(msg):
    """``msg`` packed (MAVLink 2) and decoded again."""
    out = PARSER.parse_buffer(bytearray(msg.pack(PACKER)))
    assert out is not None and len(out) == 1 and out[0].get_type() == msg.get_type()
    return out[0]


def sample(**kw) -> Sample:
    base = dict(
        episode=0,
        time_s=2.0,
        pos_m=(1200.0, -3400.0, 5000.0),
        lat_deg=47.1234567,
        lon_deg=8.7654321,
        alt_m=5400.25,
        height_m=5000.0,
        vel_ned_mps=(100.0, 200.0, -10.0),
        roll_rad=0.3,
        pitch_rad=0.1,
        yaw_rad=1.5 * math.pi,
        airspeed_mps=230.0,
        throttle=0.75,
        target_pos_m=(0.0, 0.0, 4000.0),
        target_lat_deg=47.0,
        target_lon_deg=8.5,
        target_alt_m=4400.0,
        target_vel_ned_mps=(0.0, 150.0, 5.0),
        distance_m=3700.0,
        boot_s=12.345,
    )
    base.update(kw)
    return Sample(**base)


def test_global_position_int_units_and_clamps():
    s = sample()
    m = wire(messages.global_position_int(s))
    assert m.time_boot_ms == 12_345
    assert (m.lat, m.lon) == (471_234_567, 87_654_321)
    assert (m.alt, m.relative_alt) == (5_400_250, 5_000_000)
    assert (m.vx, m.vy, m.vz) == (10_000, 20_000, -1_000)
    assert m.hdg == round(math.degrees(math.atan2(200.0, 100.0)) * 100)
    fast = wire(messages.global_position_int(sample(vel_ned_mps=(400.0, -400.0, 0.0))))
    assert (fast.vx, fast.vy) == (messages.INT16_MAX, -messages.INT16_MAX)  # 327.67 m/s


def test_local_position_ned_is_the_map_frame_in_ned():
    s = sample()
    m = wire(messages.local_position_ned(s))
    assert (m.x, m.y, m.z) == pytest.approx((-3400.0, 1200.0, -5000.0))
    assert (m.vx, m.vy, m.vz) == pytest.approx((100.0, 200.0, -10.0))


def test_attitude_wraps_yaw_and_derives_body_rates():
    s = sample()
    m = wire(messages.attitude(s))
    assert m.yaw == pytest.approx(-0.5 * math.pi)  # [-pi, pi] on the wire
    assert (m.rollspeed, m.pitchspeed, m.yawspeed) == (0.0, 0.0, 0.0)  # no previous sample
    prev = sample(time_s=1.9, roll_rad=0.2, pitch_rad=0.1, yaw_rad=1.5 * math.pi)
    p, q, r = messages.body_rates(s, prev)
    assert p == pytest.approx(1.0)  # a pure roll rate of 0.1 rad in 0.1 s
    assert (q, r) == pytest.approx((0.0, 0.0), abs=1e-12)
    other = sample(episode=1, time_s=1.9)
    assert messages.body_rates(s, other) == (0.0, 0.0, 0.0)  # another episode's sample
    # a yaw rate across north: the short way round
    a, b = (
        sample(yaw_rad=0.05, roll_rad=0.0, pitch_rad=0.0),
        sample(time_s=1.9, yaw_rad=2 * math.pi - 0.05, roll_rad=0.0, pitch_rad=0.0),
    )
    assert messages.body_rates(a, b)[2] == pytest.approx(1.0)


def test_vfr_hud_and_gps_raw_int():
    s = sample()
    hud = wire(messages.vfr_hud(s))
    assert hud.airspeed == pytest.approx(230.0) and hud.heading == 270
    assert hud.throttle == 75 and hud.climb == pytest.approx(10.0)
    assert hud.groundspeed == pytest.approx(math.hypot(100.0, 200.0), rel=1e-6)
    assert hud.alt == pytest.approx(5400.25)
    gps = wire(messages.gps_raw_int(s))
    assert gps.time_usec == 12_345_000 and gps.fix_type == MOD.GPS_FIX_TYPE_3D_FIX
    assert (gps.lat, gps.lon, gps.alt) == (471_234_567, 87_654_321, 5_400_250)
    assert gps.vel == round(math.hypot(100.0, 200.0) * 100) and gps.satellites_visible == 12


def test_adsb_vehicle_of_the_target():
    m = wire(messages.adsb_vehicle(sample()))
    assert m.ICAO_address == messages.TARGET_ICAO and m.callsign == "TARGET"
    assert (m.lat, m.lon, m.altitude) == (470_000_000, 85_000_000, 4_400_000)
    assert m.heading == 9000 and m.hor_velocity == 15_000
    assert m.ver_velocity == -500  # 5 m/s down: -5 m/s climb
    assert m.altitude_type == MOD.ADSB_ALTITUDE_TYPE_GEOMETRIC
    assert m.flags & MOD.ADSB_FLAGS_SIMULATED and m.flags & MOD.ADSB_FLAGS_VALID_CALLSIGN


def test_vehicle_messages():
    hb = wire(messages.heartbeat(in_episode=True, offboard=False))
    assert hb.type == MOD.MAV_TYPE_FIXED_WING and hb.system_status == MOD.MAV_STATE_ACTIVE
    assert hb.autopilot == MOD.MAV_AUTOPILOT_PX4  # custom modes named as PX4's
    assert hb.base_mode & MOD.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & MOD.MAV_MODE_FLAG_SAFETY_ARMED
    assert mavutil().mode_string_v10(hb) == "MISSION"  # MAVProxy's name: the policy flies
    hb = wire(messages.heartbeat(in_episode=False, offboard=True))
    assert hb.system_status == MOD.MAV_STATE_STANDBY
    assert mavutil().mode_string_v10(hb) == "OFFBOARD"  # a peer flies
    assert (hb.custom_mode >> 16) & 0xFF == 6  # PX4's main mode OFFBOARD (MAVSDK's)
    st = wire(messages.sys_status(received=75, bad_frames=25))
    assert st.drop_rate_comm == 2500 and st.errors_comm == 25
    assert wire(messages.sys_status(0, 0)).drop_rate_comm == 0
    home = wire(
        messages.home_position(OriginConfig(lat_deg=47.5, lon_deg=8.25, ground_alt_m=400.0), 3.0)
    )
    assert (home.latitude, home.longitude, home.altitude) == (475_000_000, 82_500_000, 400_000)
    assert home.time_usec == 3_000_000
    av = wire(messages.autopilot_version())
    assert av.capabilities & MOD.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    for field in ("present", "enabled", "health"):  # the map is the fence: no breach
        assert getattr(st, f"onboard_control_sensors_{field}") & MOD.MAV_SYS_STATUS_GEOFENCE
    assert st.onboard_control_sensors_health & MOD.MAV_SYS_STATUS_PREARM_CHECK  # is_armable
    assert (st.voltage_battery, st.current_battery, st.battery_remaining) == (
        65535,
        -1,
        -1,
    )  # not sent, as MAVLink marks it
    ess = wire(messages.extended_sys_state())
    assert (ess.vtol_state, ess.landed_state) == (
        MOD.MAV_VTOL_STATE_FW,
        MOD.MAV_LANDED_STATE_IN_AIR,
    )
    origin = wire(
        messages.gps_global_origin(
            OriginConfig(lat_deg=47.5, lon_deg=8.25, ground_alt_m=400.0), 3.0
        )
    )
    assert (origin.latitude, origin.longitude, origin.altitude, origin.time_usec) == (
        475_000_000,
        82_500_000,
        400_000,
        3_000_000,
    )
    st = wire(messages.system_time(1_700_000_000_123_456, 12.345))
    assert (st.time_unix_usec, st.time_boot_ms) == (1_700_000_000_123_456, 12_345)


def test_ftp_request_is_nacked():
    """Any FTP request: a NAK (unknown command) with seq + 1, the session and the request's
    opcode, to the sender; a reply (ACK/NAK) is not answered."""

    def ftp(seq, session, opcode):
        payload = [seq & 0xFF, seq >> 8, session, opcode] + [0] * 247
        msg = MOD.MAVLink_file_transfer_protocol_message(0, 1, 1, payload)
        packer = MOD.MAVLink(None, srcSystem=255, srcComponent=190)
        return PARSER.parse_buffer(bytearray(msg.pack(packer)))[0]

    nak = wire(messages.ftp_nak(ftp(0x1FF, 3, 4)))  # OpenFileRO, seq 511
    p = bytes(nak.payload)
    assert (nak.target_system, nak.target_component, nak.target_network) == (255, 190, 0)
    assert struct.unpack("<H", p[:2])[0] == 0x200
    assert (p[2], p[3], p[4], p[5], p[12]) == (3, 129, 1, 4, messages.FTP_ERR_UNKNOWN_COMMAND)
    assert messages.ftp_nak(ftp(7, 3, 128)) is None and messages.ftp_nak(ftp(7, 3, 129)) is None


def test_statustext_chunks():
    one = messages.statustext("short", MOD.MAV_SEVERITY_INFO, 7)
    assert len(one) == 1 and one[0].id == 0 and wire(one[0]).text == "short"
    text = "x" * 120
    chunks = [wire(m) for m in messages.statustext(text, MOD.MAV_SEVERITY_WARNING, 7)]
    assert [(m.id, m.chunk_seq) for m in chunks] == [(7, 0), (7, 1), (7, 2)]
    assert "".join(m.text for m in chunks) == text
    empty = messages.statustext("", MOD.MAV_SEVERITY_INFO, 1)
    assert len(empty) == 1 and wire(empty[0]).text == ""  # one message, no text


def test_every_streamed_message_has_an_encoder():
    s = sample()
    for name in messages.STREAM_PERIODS_S:
        if name in messages.VEHICLE_STREAMS:  # the vehicle's own, not the sample's
            continue
        assert wire(messages.SAMPLE_ENCODERS[name](s, None)).get_type() == name


def test_stream_schedule():
    sch = messages.StreamSchedule()
    assert set(sch.due(0.0)) == set(messages.STREAM_PERIODS_S)  # all due at the start
    assert list(sch.due(0.05)) == ["ATTITUDE"]
    assert sch.streamed(MOD.MAVLINK_MSG_ID_ATTITUDE) == "ATTITUDE"
    assert sch.streamed(MOD.MAVLINK_MSG_ID_HEARTBEAT) is None and sch.streamed(99999) is None
    sch.set_interval("ADSB_VEHICLE", -1, 0.05)
    sch.set_interval("VFR_HUD", 10, 0.05)  # faster than the tick: the tick
    assert sch.periods["ADSB_VEHICLE"] == 0.0 and sch.periods["VFR_HUD"] == 0.05
    assert "VFR_HUD" in set(sch.due(0.05))  # due at once
    sch.set_interval("VFR_HUD", 0, 0.1)
    assert sch.periods["VFR_HUD"] == messages.STREAM_PERIODS_S["VFR_HUD"]
    assert "ADSB_VEHICLE" not in set(sch.due(10.0))


def test_param_checks():
    ro = Param("SCN_LEVEL", 2.0, True, integer=True)
    speed = Param("SIM_SPEED", 1.0, False, 0.0, 1e6)
    assert refusal(ro, 3.0) == "SCN_LEVEL is read-only during a run"
    assert refusal(speed, 4.0) is None and refusal(speed, 0.0) is None
    assert "refused: allowed 0 or 0.001 to 1e+06" in refusal(speed, 1e-4)
    assert refusal(speed, 1e6) is None  # the bounds themselves are allowed
    assert refusal(speed, 1.5e6) == "SIM_SPEED = 1.5e+06 refused: allowed 0 or 0.001 to 1e+06"
    timeout = Param("OFFB_TIMEOUT", 1.0, False, 0.05, 3600.0)
    assert refusal(timeout, 3600.5) == "OFFB_TIMEOUT = 3600.5 refused: allowed 0.05 to 3600"
    assert refusal(timeout, 0.04) == "OFFB_TIMEOUT = 0.04 refused: allowed 0.05 to 3600"
    assert "refused" in refusal(speed, math.nan)
    pv = wire(param_value([ro, speed], 1))
    assert (pv.param_id, pv.param_value, pv.param_count, pv.param_index) == ("SIM_SPEED", 1.0, 2, 1)
    # The contract changed with issue 19 (this line pinned INT32 before): every
    # parameter is REAL32, an integer one the float32 holding it exactly, so that a
    # bytewise decoder (MAVSDK) and a C-cast one (MAVProxy) read the same 2.
    level = wire(param_value([ro, speed], 0))
    assert level.param_type == MOD.MAV_PARAM_TYPE_REAL32 and level.param_value == 2.0
    raw = level.get_msgbuf()[10:14]  # MAVLink 2 header (10 bytes), then param_value
    assert struct.unpack("<f", raw)[0] == 2.0  # the bytes hold 2.0f, not the bits of 2
    assert "PARAM_SET of type 6 refused" in refusal(speed, 4.0, MOD.MAV_PARAM_TYPE_INT32)
    assert refusal(speed, 4.0, MOD.MAV_PARAM_TYPE_REAL32) is None
    count = Param("N", 2.0, False, 0.0, 10.0, integer=True)
    assert refusal(count, 2.5) == "N = 2.5 refused: an integer is needed"
    assert refusal(count, 3.0) is None
    with pytest.raises(ValueError, match="parameter N = 2.5 must be an integer"):
        Param("N", 2.5, integer=True)
    av = wire(messages.autopilot_version()).capabilities
    assert av & MOD.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    assert not av & (
        MOD.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | MOD.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    )


def test_param_set_of_any_type_but_real32_is_refused_and_changes_nothing():
    """Every parameter travels as REAL32: a PARAM_SET of each other MAV_PARAM_TYPE (the
    integers of every size and sign, REAL64) is refused naming its type, the value kept and
    echoed; the same set as REAL32 is taken."""
    from fdm_explorer.ground.mavlink.params import ParamProtocol

    types = [
        t
        for t in MOD.enums["MAV_PARAM_TYPE"]
        if t != MOD.MAV_PARAM_TYPE_REAL32
        and not MOD.enums["MAV_PARAM_TYPE"][t].name.endswith("_ENUM_END")
    ]
    assert len(types) >= 9  # UINT8 .. INT64, REAL64
    speed = Param("SIM_SPEED", 1.0, False, 0.0, 1e6)
    sent, said = [], []
    proto = ParamProtocol(
        [speed], sent.append, lambda *a: said.append(a[0]), lambda line: None, lambda p: None
    )
    for t in types:
        assert f"PARAM_SET of type {t} refused" in refusal(speed, 4.0, t), t
        proto.on_set(MOD.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 4.0, t))
        assert speed.value == 1.0 and sent[-1].param_value == 1.0, t
    assert len(said) == len(types)
    proto.on_set(MOD.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 4.0, MOD.MAV_PARAM_TYPE_REAL32))
    assert speed.value == 4.0 and sent[-1].param_value == 4.0


def test_setpoint_checks():
    """Position, velocity and acceleration groups, each all three fields or none, in
    MAV_FRAME_LOCAL_NED: accepted; anything else rejected naming the field or frame."""

    def sp(mask, frame=MOD.MAV_FRAME_LOCAL_NED, acc=(1.0, 2.0, 3.0), vel=(0.0, 0.0, 0.0)):
        return MOD.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, 0, 0, 0, *vel, *acc, 0, 0
        )

    accel_only = 0x0C3F  # positions, velocities, yaw and yaw rate ignored
    velocity = 0x09C7  # MAVSDK's set_velocity_ned: yaw used
    position = 0x09F8  # MAVSDK's set_position_ned
    for mask in (accel_only, velocity, position, 0x0000, 0x0C00):
        assert setpoint_rejection(sp(mask)) is None, hex(mask)
    assert not asks_for_yaw(sp(accel_only)) and asks_for_yaw(sp(velocity))
    got = setpoint_of(sp(velocity, vel=(4.0, 5.0, 6.0)))
    assert got.pos is None and got.acc is None and list(got.vel) == [4.0, 5.0, 6.0]
    assert list(setpoint_of(sp(accel_only)).acc) == [1.0, 2.0, 3.0]
    assert "frame 8 (MAV_FRAME_BODY_NED)" in setpoint_rejection(
        sp(accel_only, frame=MOD.MAV_FRAME_BODY_NED)
    )
    why = setpoint_rejection(sp(accel_only | 0x0040))  # afx ignored, afy and afz used
    assert "uses afy, afz but ignores afx" in why and "acceleration" in why
    assert "uses vx but ignores vy, vz" in setpoint_rejection(sp(0x0C37 | 0x01C0))
    assert "asks for a force" in setpoint_rejection(sp(accel_only | 0x0200))
    assert "ignores every position" in setpoint_rejection(sp(0x0FFF & ~0x0200))
    assert setpoint_rejection(sp(accel_only, acc=(math.inf, 0, 0))) == "afx = inf is not finite"
    assert setpoint_rejection(sp(velocity, vel=(0, math.nan, 0))) == "vy = nan is not finite"
    assert setpoint_rejection(sp(velocity, acc=(math.nan, 0, 0))) is None  # (ignored field)


def test_outer_loop():
    """Acceleration alone as sent; velocity: K_v times the error plus the feed-forward;
    position: a velocity toward the point at K_p times the distance, its speed within
    [v_min, v_max]."""
    vel = np.array([200.0, 0.0, 0.0])
    pos = np.array([100.0, 50.0, -3000.0])
    a = np.array([1.0, -2.0, 0.5])
    np.testing.assert_array_equal(outer_loop(Setpoint(acc=a), pos, vel, 100.0, 300.0), a)
    v_sp = np.array([0.0, 200.0, 0.0])
    np.testing.assert_allclose(
        outer_loop(Setpoint(vel=v_sp, acc=a), pos, vel, 100.0, 300.0),
        a + VELOCITY_GAIN_PER_S * (v_sp - vel),
    )
    far = pos + [0.0, 1e5, 0.0]  # full speed toward it
    np.testing.assert_allclose(
        outer_loop(Setpoint(pos=far), pos, vel, 100.0, 300.0),
        VELOCITY_GAIN_PER_S * (np.array([0.0, 300.0, 0.0]) - vel),
    )
    mid = pos + [0.0, 0.0, -1000.0]  # K_p * 1000 m = 200 m/s up, inside the envelope
    np.testing.assert_allclose(
        outer_loop(Setpoint(pos=mid), pos, vel, 100.0, 300.0),
        VELOCITY_GAIN_PER_S * (np.array([0.0, 0.0, -POSITION_GAIN_PER_S * 1000.0]) - vel),
    )
    near = pos + [10.0, 0.0, 0.0]  # below v_min: v_min toward it
    np.testing.assert_allclose(
        outer_loop(Setpoint(pos=near), pos, vel, 100.0, 300.0),
        VELOCITY_GAIN_PER_S * (np.array([100.0, 0.0, 0.0]) - vel),
    )
    np.testing.assert_allclose(outer_loop(Setpoint(pos=pos), pos, vel, 100.0, 300.0), 0.0)


def test_wall_clock_limit():
    """Each stream's wall-clock ceiling: ATTITUDE and GLOBAL_POSITION_INT 50 Hz, the rest
    their own rate, at most 10 Hz; a message within one wall period of the last is held."""
    sch = messages.StreamSchedule()
    lim = messages.WallClockLimit(sch)
    assert lim.ceiling_hz("ATTITUDE") == lim.ceiling_hz("GLOBAL_POSITION_INT") == 50.0
    assert lim.ceiling_hz("SYS_STATUS") == 1.0 and lim.ceiling_hz("VFR_HUD") == 4.0
    assert lim.ceiling_hz("LOCAL_POSITION_NED") == 10.0
    sch.set_interval("VFR_HUD", 50_000, 0.0)  # 20 Hz asked: 10 Hz on the wire at most
    assert lim.ceiling_hz("VFR_HUD") == messages.WALL_MAX_HZ == 10.0
    times = [k * 0.001 for k in range(3000)]  # due every ms of wall clock for 3 s
    sent = [t for t in times if lim.admit("ATTITUDE", t)]
    assert 145 <= len(sent) <= 150  # 50 Hz for 3 s (one ms of jitter per send at most)
    assert min(b - a for a, b in zip(sent, sent[1:], strict=False)) >= 0.02 - 1e-9
    assert [t for t in times if lim.admit("SYS_STATUS", t)] == [0.0, 1.0, 2.0]
