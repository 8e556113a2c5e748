"""The simulation as a MAVLink vehicle: the script contract, the ground-station protocol,
the telemetry's content, the tlog round trip and signing on a live link."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from gcs import Gcs  # noqa: E402

from fdm_explorer.config import load_scenario  # noqa: E402
from fdm_explorer.core.geometry import geodetic_to_map, map_to_geodetic  # noqa: E402
from fdm_explorer.evaluation.runner import resolve, run_episodes  # noqa: E402
from fdm_explorer.ground.live import LiveStream  # noqa: E402
from fdm_explorer.ground.mavlink import mavutil  # noqa: E402
from fdm_explorer.ground.mavlink.vehicle import STREAM_PERIODS_S, Vehicle  # noqa: E402
from fdm_explorer.policies.baselines import make_baseline  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONSOLE = Path(sys.executable).parent / "fdm-explorer"


@pytest.fixture
def gcs():
    g = Gcs()
    yield g
    g.close()


def short(duration_s: float = 8.0, **kw):
    sc = load_scenario("explorer").replace(episode={"duration_s": duration_s, **kw})
    return resolve("kinematic", scenario=sc)


def fly(sc, prof, vehicle, *, speed=math.inf, episodes=1, policy="pursuit"):
    stream = LiveStream(sc, [vehicle], speed=speed, poller=vehicle.poll, what="test")
    return run_episodes(
        make_baseline(policy, sc, prof, seed=0),
        sc,
        prof,
        "kinematic",
        episodes,
        0,
        record=episodes,
        stream=stream,
    )


def read_tlog(path: Path) -> list:
    log = mavutil().mavlink_connection(str(path))
    out = []
    while (m := log.recv_msg()) is not None:
        out.append(m)
    return out


# ------------------------------------------------------------------ the script contract


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_demo_streams_answers_params_within_2_s_and_exits_0(gcs, tmp_path):
    """``fdm-explorer demo --episodes 1 --speed 20 --mavlink udpout:127.0.0.1:PORT``:
    MAVLink 2 frames from 1:1, a PARAM_REQUEST_LIST answered within 2 s, exit 0 at the end
    of the episode (400 s simulated at 20x: ~20 s)."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [
            str(CONSOLE),
            "demo",
            "--episodes",
            "1",
            "--speed",
            "20",
            "--mavlink",
            gcs.url,
            "--figure",
            str(tmp_path / "d.png"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    try:
        first = gcs.wait_for("HEARTBEAT", timeout_s=60.0)
        assert first is not None, "no HEARTBEAT within 60 s"
        assert gcs.frames[0][0] == 0xFD  # MAVLink 2 magic
        assert (first.get_srcSystem(), first.get_srcComponent()) == (1, 1)
        assert first.type == gcs.mod.MAV_TYPE_FIXED_WING
        gcs.heartbeat()
        asked = time.monotonic()
        gcs.send(gcs.mod.MAVLink_param_request_list_message(1, 1))
        pv = gcs.wait_for("PARAM_VALUE", timeout_s=2.0)
        took = time.monotonic() - asked
        assert pv is not None, "no PARAM_VALUE within 2 s of PARAM_REQUEST_LIST"
        assert took < 2.0
        deadline = time.monotonic() + 5.0
        while (
            len({m.param_id for m in gcs.of("PARAM_VALUE")}) < pv.param_count
            and time.monotonic() < deadline
        ):
            gcs.pump(0.1)
        assert len({m.param_id for m in gcs.of("PARAM_VALUE")}) == pv.param_count
        while proc.poll() is None and time.monotonic() - asked < 90.0:
            gcs.pump(0.2)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert all(f[0] == 0xFD for f in gcs.frames)
    kinds = {m.get_type() for m in gcs.msgs}
    assert {
        "HEARTBEAT",
        "SYS_STATUS",
        "GLOBAL_POSITION_INT",
        "ATTITUDE",
        "VFR_HUD",
        "GPS_RAW_INT",
        "HOME_POSITION",
        "LOCAL_POSITION_NED",
        "ADSB_VEHICLE",
    } <= kinds
    assert "ground station heartbeat from system 255 component 190" in err
    assert "streamed" in out and "mavlink: sent" in out
    # the whole 400 s episode, stamped in simulated time
    last = max(m.time_boot_ms for m in gcs.of("GLOBAL_POSITION_INT"))
    assert last == 400_000


# ------------------------------------------------------------------ the protocol


@pytest.fixture
def vehicle(gcs):
    sc, prof = short()
    v = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lambda text: None)
    v.poll()  # the first heartbeat: the GCS learns the vehicle's address
    assert gcs.wait_for("HEARTBEAT", 2.0) is not None
    yield v
    v.close()


def ask(gcs, vehicle, *msgs, wait_s: float = 0.3) -> list:
    for m in msgs:
        gcs.send(m)
    time.sleep(0.02)
    vehicle.poll(0.05)
    return gcs.pump(wait_s)


def test_param_protocol(gcs, vehicle):
    mod = gcs.mod
    got = ask(gcs, vehicle, mod.MAVLink_param_request_list_message(1, 1))
    pvs = [m for m in got if m.get_type() == "PARAM_VALUE"]
    names = [m.param_id for m in pvs]
    assert len(pvs) == pvs[0].param_count == len(vehicle.params)
    assert [m.param_index for m in pvs] == list(range(len(pvs)))
    assert {"SCN_TAU_S", "SCN_LEVEL", "AC_NF", "SIM_SPEED", "OFFB_TIMEOUT"} <= set(names)
    tau = next(m for m in pvs if m.param_id == "SCN_TAU_S")
    assert tau.param_value == pytest.approx(0.4, rel=1e-6)
    # read by name and by index
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_param_request_read_message(1, 1, b"AC_NF", -1),
        mod.MAVLink_param_request_read_message(1, 1, b"", 0),
    )
    reads = [m for m in got if m.get_type() == "PARAM_VALUE"]
    assert [m.param_id for m in reads] == ["AC_NF", names[0]]
    assert reads[0].param_value == pytest.approx(vehicle.profile.n_f)
    # a writable one is set and echoed; a read-only one keeps its value, with a STATUSTEXT
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_param_set_message(1, 1, b"OFFB_TIMEOUT", 2.5, mod.MAV_PARAM_TYPE_REAL32),
        mod.MAVLink_param_set_message(1, 1, b"SCN_TAU_S", 1.0, mod.MAV_PARAM_TYPE_REAL32),
    )
    echo = {m.param_id: m.param_value for m in got if m.get_type() == "PARAM_VALUE"}
    assert echo == {"OFFB_TIMEOUT": 2.5, "SCN_TAU_S": pytest.approx(0.4, rel=1e-6)}
    assert vehicle.param("OFFB_TIMEOUT") == 2.5 and vehicle.param("SCN_TAU_S") == 0.4
    texts = [m.text for m in got if m.get_type() == "STATUSTEXT"]
    assert any("SCN_TAU_S is read-only" in t for t in texts)
    # out of range: refused, the value in force echoed
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_param_set_message(1, 1, b"OFFB_TIMEOUT", -1.0, mod.MAV_PARAM_TYPE_REAL32),
    )
    assert [m.param_value for m in got if m.get_type() == "PARAM_VALUE"] == [2.5]
    # every parameter REAL32, the integer ones holding their value (issue 19)
    assert {m.param_type for m in pvs} == {mod.MAV_PARAM_TYPE_REAL32}
    level = next(m for m in pvs if m.param_id == "SCN_LEVEL")
    assert level.param_value == float(vehicle.scenario.episode.level)
    # a set of another type, or of an unknown name: a refusal, not a time-out
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_param_set_message(1, 1, b"OFFB_TIMEOUT", 3.0, mod.MAV_PARAM_TYPE_INT32),
        mod.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, mod.MAV_PARAM_TYPE_REAL32),
    )
    assert [m.param_value for m in got if m.get_type() == "PARAM_VALUE"] == [2.5]
    texts = [m.text for m in got if m.get_type() == "STATUSTEXT"]
    assert any("OFFB_TIMEOUT is REAL32" in t for t in texts), texts
    assert any("no parameter NO_SUCH" in t for t in texts), texts
    errs = [(m.param_id, m.error, m.target_system) for m in got if m.get_type() == "PARAM_ERROR"]
    assert errs == [("NO_SUCH", mod.MAV_PARAM_ERROR_DOES_NOT_EXIST, 255)]


def test_sim_speed_param_changes_the_pace(gcs, vehicle):
    seen = []
    vehicle.on_speed = seen.append
    ask(
        gcs,
        vehicle,
        gcs.mod.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 0.0, gcs.mod.MAV_PARAM_TYPE_REAL32),
        gcs.mod.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 4.0, gcs.mod.MAV_PARAM_TYPE_REAL32),
    )
    assert seen == [math.inf, 4.0]


def test_connect_commands_mission_and_unsupported(gcs, vehicle):
    mod = gcs.mod

    def cmd(command, *p):
        p = list(p) + [0.0] * (7 - len(p))
        return mod.MAVLink_command_long_message(1, 1, command, 0, *p)

    got = ask(
        gcs,
        vehicle,
        cmd(mod.MAV_CMD_REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
        cmd(mod.MAV_CMD_REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_HOME_POSITION),
        cmd(mod.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1),
        cmd(mod.MAV_CMD_COMPONENT_ARM_DISARM, 0),
        cmd(mod.MAV_CMD_REQUEST_MESSAGE, 9999),
        mod.MAVLink_mission_request_list_message(1, 1, mod.MAV_MISSION_TYPE_MISSION),
        mod.MAVLink_mission_request_list_message(1, 1, mod.MAV_MISSION_TYPE_FENCE),
        mod.MAVLink_mission_count_message(1, 1, 3, mod.MAV_MISSION_TYPE_MISSION),
    )
    acks = [(m.command, m.result) for m in got if m.get_type() == "COMMAND_ACK"]
    assert acks == [
        (mod.MAV_CMD_REQUEST_MESSAGE, mod.MAV_RESULT_ACCEPTED),
        (mod.MAV_CMD_REQUEST_MESSAGE, mod.MAV_RESULT_ACCEPTED),
        (mod.MAV_CMD_REQUEST_PROTOCOL_VERSION, mod.MAV_RESULT_UNSUPPORTED),
        (mod.MAV_CMD_COMPONENT_ARM_DISARM, mod.MAV_RESULT_DENIED),  # in flight
        (mod.MAV_CMD_REQUEST_MESSAGE, mod.MAV_RESULT_DENIED),
    ]
    assert all(
        (m.target_system, m.target_component) == (255, 190)
        for m in got
        if m.get_type() == "COMMAND_ACK"
    )
    av = next(m for m in got if m.get_type() == "AUTOPILOT_VERSION")
    assert av.capabilities & mod.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & mod.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    home = next(m for m in got if m.get_type() == "HOME_POSITION")
    o = vehicle.scenario.origin
    assert (home.latitude, home.longitude) == (round(o.lat_deg * 1e7), round(o.lon_deg * 1e7))
    counts = [(m.count, m.mission_type) for m in got if m.get_type() == "MISSION_COUNT"]
    assert counts == [(0, mod.MAV_MISSION_TYPE_MISSION), (0, mod.MAV_MISSION_TYPE_FENCE)]
    assert [m.type for m in got if m.get_type() == "MISSION_ACK"] == [mod.MAV_MISSION_UNSUPPORTED]


@pytest.mark.parametrize("offboard", [False, True])
def test_flight_modes_and_arming(gcs, offboard):
    """The heartbeat names the mode as PX4 does (MISSION: the policy flies; OFFBOARD with
    --offboard); DO_SET_MODE to it is accepted, to the other or an unknown mode denied
    with a STATUSTEXT saying why; arm accepted (armed already), disarm denied."""
    mod = gcs.mod
    sc, prof = short()
    clock = [0.0]  # the rate limit's wall clock, moved on by the test
    v = Vehicle(
        gcs.url,
        sc,
        prof,
        "kinematic",
        offboard=offboard,
        on_log=lambda text: None,
        clock=lambda: clock[0],
    )
    try:
        v.poll()
        hb = gcs.wait_for("HEARTBEAT", 2.0)
        assert hb is not None and hb.autopilot == mod.MAV_AUTOPILOT_PX4
        assert mavutil().mode_string_v10(hb) == ("OFFBOARD" if offboard else "MISSION")
        custom = mod.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mod.MAV_MODE_FLAG_SAFETY_ARMED

        def cmd(command, *p):
            p = list(p) + [0.0] * (7 - len(p))
            return mod.MAVLink_command_long_message(1, 1, command, 0, *p)

        def answer(*p):  # (MAVSDK's offboard.start(): main mode 6; MISSION: 4 / 4)
            got = ask(gcs, v, cmd(mod.MAV_CMD_DO_SET_MODE, *p))
            acks = [
                m.result
                for m in got
                if m.get_type() == "COMMAND_ACK" and m.command == mod.MAV_CMD_DO_SET_MODE
            ]
            assert len(acks) == 1, got
            return acks[0], "".join(m.text for m in got if m.get_type() == "STATUSTEXT")

        own, other = (
            ((custom, 6, 0), (custom, 4, 4)) if offboard else ((custom, 4, 4), (custom, 6, 0))
        )
        assert answer(*own) == (mod.MAV_RESULT_ACCEPTED, "")
        result, text = answer(*other)
        assert result == mod.MAV_RESULT_DENIED
        assert (
            "MISSION refused: an external peer flies"
            if offboard
            else "OFFBOARD refused: offboard control is off (run with --offboard)"
        ) in text
        clock[0] += 1.05  # (one STATUSTEXT per reason per second)
        result, text = answer(custom, 2, 0)
        assert result == mod.MAV_RESULT_DENIED and "mode ALTCTL refused" in text
        clock[0] += 1.05
        result, text = answer(0, 6, 0)
        assert result == mod.MAV_RESULT_DENIED and "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED" in text
        got = ask(
            gcs,
            v,
            cmd(mod.MAV_CMD_COMPONENT_ARM_DISARM, 1),
            cmd(mod.MAV_CMD_COMPONENT_ARM_DISARM, 0),
        )
        acks = [m.result for m in got if m.get_type() == "COMMAND_ACK"]
        assert acks == [mod.MAV_RESULT_ACCEPTED, mod.MAV_RESULT_DENIED]
        assert "disarm refused: the aircraft is in flight" in "".join(
            m.text for m in got if m.get_type() == "STATUSTEXT"
        )
    finally:
        v.close()


def test_a_pace_below_the_requested_one_is_reported(gcs):
    """A run that cannot keep --speed 20 (every sample costs 5 ms: at most 10x): a
    STATUSTEXT says so, the read-only SIM_PACE holds the measure (PARAM_REQUEST_READ),
    SIM_SPEED still the request, and the run's summary names the pace flown."""
    from fdm_explorer.ground.tools import GroundTools

    class Slow:  # a sink that costs wall clock (and reads the ground station's input)
        def begin_episode(self, *a: object) -> None: ...
        def end_episode(self, *a: object) -> None: ...
        def sample(self, s: object) -> None:
            gcs.pump(0.0)
            time.sleep(0.005)

    sc, prof = short(40.0)
    with GroundTools(
        sc, prof, "kinematic", mavlink=gcs.url, speed=20.0, on_log=lambda text: None
    ) as ground:
        v = ground.vehicle
        v.poll()
        assert gcs.wait_for("HEARTBEAT", 2.0) is not None
        gcs.heartbeat()
        ground.stream.sinks.append(Slow())
        run_episodes(
            make_baseline("pursuit", sc, prof, seed=0),
            sc,
            prof,
            "kinematic",
            1,
            0,
            stream=ground.stream,
        )
        pace = v.param("SIM_PACE")
        assert 0.0 < pace < 18.0 and v.param("SIM_SPEED") == 20.0
        got = ask(
            gcs,
            v,
            gcs.mod.MAVLink_param_request_read_message(1, 1, b"SIM_PACE", -1),
            gcs.mod.MAVLink_param_set_message(
                1, 1, b"SIM_PACE", 20.0, gcs.mod.MAV_PARAM_TYPE_REAL32
            ),
        )
        values = [m.param_value for m in got if m.get_type() == "PARAM_VALUE"]
        assert values == [pytest.approx(pace, rel=1e-6)] * 2  # read; the set refused
        summary = ground.summary()
    said = "".join(m.text for m in gcs.of("STATUSTEXT"))
    assert "below the 20x requested (SIM_SPEED): the machine cannot keep up" in said, said
    assert "SIM_PACE is read-only" in said
    assert summary[0].startswith("pace: ") and "below the 20x requested" in summary[0], summary


def test_timesync_request_is_answered(gcs, vehicle):
    """A TIMESYNC request (tc1 = 0) gets one TIMESYNC with tc1 the vehicle's clock [ns,
    nonzero] and ts1 echoed; a reply (tc1 != 0) is not answered; nothing is an error."""
    mod = gcs.mod
    vehicle.boot_s = 12.5
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_timesync_message(0, 123_456_789),
        mod.MAVLink_timesync_message(5, 42),
    )
    syncs = [(m.tc1, m.ts1) for m in got if m.get_type() == "TIMESYNC"]
    assert syncs == [(12_500_000_000, 123_456_789)]
    assert vehicle.bad_frames == 0 and not vehicle.bad_reasons
    assert not [m for m in got if m.get_type() == "STATUSTEXT"]
    vehicle.boot_s = 0.0  # before the first sample: tc1 still set
    got = ask(gcs, vehicle, mod.MAVLink_timesync_message(0, 7))
    assert [(m.tc1, m.ts1) for m in got if m.get_type() == "TIMESYNC"] == [(1, 7)]


def test_ping_request_is_answered(gcs, vehicle):
    """A PING request (targets 0, as MAVSDK sends it) is answered to its sender with its
    seq and time; a PING reply is not answered."""
    mod = gcs.mod
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_ping_message(123_456, 7, 0, 0),
        mod.MAVLink_ping_message(999, 8, 1, 1),
    )
    pings = [m for m in got if m.get_type() == "PING"]
    assert [(m.time_usec, m.seq, m.target_system, m.target_component) for m in pings] == [
        (123_456, 7, 255, 190)
    ]


def test_vehicle_state_ftp_and_greeting(gcs, vehicle):
    """A ground station's first heartbeat gets home and GPS_GLOBAL_ORIGIN at once; an FTP
    request a NAK; EXTENDED_SYS_STATE and SYSTEM_TIME by request (no sample yet) and by
    interval."""
    mod = gcs.mod
    gcs.heartbeat()
    payload = [5, 0, 0, 4] + [0] * 247  # seq 5, session 0, OpenFileRO
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_file_transfer_protocol_message(0, 1, 1, payload),
        mod.MAVLink_command_long_message(
            1,
            1,
            mod.MAV_CMD_REQUEST_MESSAGE,
            0,
            mod.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            0,
            0,
            0,
            0,
            0,
            0,
        ),
        mod.MAVLink_command_long_message(
            1, 1, mod.MAV_CMD_REQUEST_MESSAGE, 0, mod.MAVLINK_MSG_ID_SYSTEM_TIME, 0, 0, 0, 0, 0, 0
        ),
        mod.MAVLink_command_long_message(
            1,
            1,
            mod.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mod.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            500_000,
            0,
            0,
            0,
            0,
            0,
        ),
    )
    kinds = [m.get_type() for m in got]
    assert {"HOME_POSITION", "GPS_GLOBAL_ORIGIN"} <= set(kinds)
    o = vehicle.scenario.origin
    gorigin = next(m for m in got if m.get_type() == "GPS_GLOBAL_ORIGIN")
    assert (gorigin.latitude, gorigin.longitude) == (round(o.lat_deg * 1e7), round(o.lon_deg * 1e7))
    nak = next(m for m in got if m.get_type() == "FILE_TRANSFER_PROTOCOL")
    assert (nak.payload[0], nak.payload[3], nak.payload[5]) == (6, 129, 4)
    assert [m.result for m in got if m.get_type() == "COMMAND_ACK"] == [mod.MAV_RESULT_ACCEPTED] * 3
    assert next(m for m in got if m.get_type() == "EXTENDED_SYS_STATE").landed_state == (
        mod.MAV_LANDED_STATE_IN_AIR
    )
    assert "SYSTEM_TIME" in kinds
    assert vehicle.periods["EXTENDED_SYS_STATE"] == pytest.approx(0.5)
    assert vehicle.bad_frames == 0


def test_commands_for_another_system_are_left_alone(gcs, vehicle):
    mod = gcs.mod
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_command_long_message(
            2,
            1,
            mod.MAV_CMD_REQUEST_MESSAGE,
            0,
            mod.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0,
            0,
            0,
            0,
            0,
            0,
        ),
        mod.MAVLink_param_request_list_message(7, 1),
    )
    assert not [m for m in got if m.get_type() in ("COMMAND_ACK", "PARAM_VALUE")]


def test_message_interval(gcs, vehicle):
    mod = gcs.mod
    got = ask(
        gcs,
        vehicle,
        mod.MAVLink_command_long_message(
            1,
            1,
            mod.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mod.MAVLINK_MSG_ID_ATTITUDE,
            200_000,
            0,
            0,
            0,
            0,
            0,
        ),
        mod.MAVLink_command_long_message(
            1,
            1,
            mod.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mod.MAVLINK_MSG_ID_ADSB_VEHICLE,
            -1,
            0,
            0,
            0,
            0,
            0,
        ),
    )
    assert [m.result for m in got if m.get_type() == "COMMAND_ACK"] == [mod.MAV_RESULT_ACCEPTED] * 2
    assert vehicle.periods["ATTITUDE"] == pytest.approx(0.2)
    assert vehicle.periods["ADSB_VEHICLE"] == 0.0


def test_gcs_heartbeat_is_noticed_and_logged(gcs):
    sc, prof = short()
    lines: list[str] = []
    v = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lines.append)
    try:
        v.poll()
        gcs.wait_for("HEARTBEAT", 2.0)
        assert v.ground_stations == []
        gcs.heartbeat()
        time.sleep(0.02)
        v.poll(0.05)
        assert v.ground_stations == [(255, 190)]
        assert "ground station heartbeat from system 255 component 190" in lines
    finally:
        v.close()


def test_no_listener_is_normal(tmp_path):
    """Streaming to a port nobody listens on: the episode flies, nothing is raised."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # closed: the kernel answers "port unreachable"
    sc, prof = short(4.0)
    v = Vehicle(
        f"udpout:127.0.0.1:{port}",
        sc,
        prof,
        "kinematic",
        on_log=lambda t: None,
        tlog=tmp_path / "x.tlog",
    )
    try:
        eps, _ = fly(sc, prof, v)
    finally:
        v.close()
    assert eps[0]["termination"] == "time_limit"
    # 41 made (4 s at 10 Hz, both ends): at --speed max most kept off the wire by its
    # 50 Hz wall-clock ceiling (issue 19), every one in the tlog
    assert v.sent["GLOBAL_POSITION_INT"] + v.link.decimated["GLOBAL_POSITION_INT"] == 41
    assert v.sent["GLOBAL_POSITION_INT"] >= 1


# ------------------------------------------------------------------ telemetry and tlog


@pytest.mark.parametrize("ground_alt_m", [0.0, 1250.0])
def test_telemetry_rates_content_and_tlog_round_trip(gcs, tmp_path, ground_alt_m):
    """An episode streamed and logged; the tlog read back with pymavlink: every message
    type at its rate in simulated time, positions equal to the episode's own trajectory
    (GLOBAL_POSITION_INT within its 1e-7 deg / 1 mm quantisation: 2 cm, 1 mm; the
    target's ADSB_VEHICLE likewise), velocities and the target's flags; with the ground
    (home) at 1250 m too: altitudes above sea level (GLOBAL_POSITION_INT.alt, ADS-B),
    heights above home (relative_alt), home at the ground."""
    sc, prof = short(8.0)
    sc = sc.replace(origin={"ground_alt_m": ground_alt_m})
    tlog = tmp_path / "run.tlog"
    v = Vehicle(gcs.url, sc, prof, "kinematic", tlog=tlog, on_log=lambda t: None)
    try:
        gcs.pump()
        eps, trajs = fly(sc, prof, v)
    finally:
        v.close()
    msgs = read_tlog(tlog)
    assert len(msgs) == v.tlog.frames
    mine = [m for m in msgs if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]
    assert len(mine) == len(msgs)
    by = {}
    for m in mine:
        by.setdefault(m.get_type(), []).append(m)
    for name, period in STREAM_PERIODS_S.items():  # 8 s, both ends included
        assert len(by[name]) == round(8.0 / period) + 1, name
    gpi = {m.time_boot_ms: m for m in by["GLOBAL_POSITION_INT"]}
    tr = trajs[0]
    o = sc.origin
    for t, pos in zip(tr.time_s, tr.ucav_pos_m, strict=True):
        m = gpi[round(t * 1000)]
        x, y, h = geodetic_to_map(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, o)
        assert np.hypot(x - pos[0], y - pos[1]) < 0.02, t
        assert abs(h - pos[2]) <= 0.001 and abs(m.relative_alt / 1000 - pos[2]) <= 0.001
        assert abs(m.alt - (pos[2] + ground_alt_m) * 1000) <= 0.5  # above sea level
    homes = by["HOME_POSITION"]
    assert homes and all(m.altitude == round(ground_alt_m * 1000) for m in homes)
    # the same positions converted forward, and the target in ADS-B at 2 Hz
    stamps = np.array([m._timestamp for m in mine])
    t0 = stamps[0]
    adsb = [(round(m._timestamp - t0, 3), m) for m in by["ADSB_VEHICLE"]]
    assert [t for t, _ in adsb] == pytest.approx(np.arange(0, 8.01, 0.5), abs=1e-6)
    step_of = {round(t, 3): k for k, t in enumerate(tr.time_s)}
    checked = 0
    for t, m in adsb:
        k = step_of.get(t)
        if k is None:
            continue
        lat, lon, alt = map_to_geodetic(*tr.target_pos_m[k], o)
        assert abs(m.lat - lat * 1e7) <= 0.5 and abs(m.lon - lon * 1e7) <= 0.5
        assert abs(m.altitude - alt * 1000) <= 0.5
        assert abs(m.altitude - (tr.target_pos_m[k][2] + ground_alt_m) * 1000) <= 0.5  # AMSL
        mod = gcs.mod
        want = (
            mod.ADSB_FLAGS_VALID_COORDS
            | mod.ADSB_FLAGS_VALID_ALTITUDE
            | mod.ADSB_FLAGS_VALID_HEADING
            | mod.ADSB_FLAGS_VALID_VELOCITY
            | mod.ADSB_FLAGS_VALID_CALLSIGN
            | mod.ADSB_FLAGS_SIMULATED
            | mod.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
        )
        assert m.flags == want and m.callsign == "TARGET"
        assert m.altitude_type == mod.ADSB_ALTITUDE_TYPE_GEOMETRIC
        checked += 1
    assert checked == 4  # 2, 4, 6 and 8 s: where the 0.4 s steps meet the 2 Hz reports
    # velocity NED in cm/s, heading, the local frame
    last = by["LOCAL_POSITION_NED"][-1]
    x, y, h = tr.ucav_pos_m[-1]
    assert (last.x, last.y, last.z) == pytest.approx((y, x, -h), abs=0.01)
    g = by["GLOBAL_POSITION_INT"][-1]
    vel = tr.vel_before_mps[-1] + tr.accel_enu[-1] * sc.episode.cycle_s  # ENU after
    assert (g.vx, g.vy, g.vz) == pytest.approx((vel[1] * 100, vel[0] * 100, -vel[2] * 100), abs=1.0)
    assert by["HEARTBEAT"][0].type == gcs.mod.MAV_TYPE_FIXED_WING
    assert by["HEARTBEAT"][0].base_mode & gcs.mod.MAV_MODE_FLAG_SAFETY_ARMED
    active = [m.system_status for m in by["HEARTBEAT"]]
    assert gcs.mod.MAV_STATE_ACTIVE in active and active[-1] == gcs.mod.MAV_STATE_STANDBY
    texts = [m.text for m in by["STATUSTEXT"]]
    assert texts[0].startswith("episode 0 start")
    # the tlog's clock is simulated time: 8 s between the first and the last sample
    assert stamps[-1] - t0 == pytest.approx(8.0, abs=1e-3)


def pump_while(gcs, busy: threading.Event) -> threading.Thread:
    """The ground station reading in a thread until ``busy`` is cleared (its stamps:
    the wall clock of arrival)."""

    def run():
        while busy.is_set():
            gcs.pump(0.05)
        gcs.pump(0.2)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("speed", [20.0, math.inf])
def test_streams_held_to_their_wall_clock_ceiling(gcs, tmp_path, speed):
    """At --speed 20 and max: no stream exceeds its wall-clock ceiling in any second of
    arrival (ATTITUDE, GLOBAL_POSITION_INT 50 Hz; the rest their rate, at most 10 Hz),
    while the tlog keeps every message at its simulated-time rate."""
    sc, prof = short(60.0)
    tlog = tmp_path / "fast.tlog"
    v = Vehicle(gcs.url, sc, prof, "kinematic", tlog=tlog, speed=speed, on_log=lambda t: None)
    busy = threading.Event()
    busy.set()
    reader = pump_while(gcs, busy)
    try:
        fly(sc, prof, v, speed=speed)
    finally:
        v.close()
        busy.clear()
        reader.join(5.0)
    assert gcs.stamps, "nothing arrived"
    t0 = gcs.stamps[0]
    per_second: dict[tuple[str, int], int] = {}
    for m, t in zip(gcs.msgs, gcs.stamps, strict=True):
        key = (m.get_type(), int(t - t0))
        per_second[key] = per_second.get(key, 0) + 1
    wall_s = gcs.stamps[-1] - t0
    for (name, sec), n in per_second.items():
        if name in STREAM_PERIODS_S:
            assert n <= max(1.0, v.wall_limit.ceiling_hz(name)), (name, sec, n, speed)
    for name in STREAM_PERIODS_S:  # the slow ones over the whole run
        n = sum(1 for m in gcs.msgs if m.get_type() == name)
        assert n <= v.wall_limit.ceiling_hz(name) * wall_s + 1, (name, n, wall_s, speed)
    if speed == 20.0:  # 60 s at 20x: ~3 s of wall clock, ATTITUDE at its ceiling
        assert max(n for (name, _), n in per_second.items() if name == "ATTITUDE") >= 30
        rate = sum(1 for m in gcs.msgs if m.get_type() in STREAM_PERIODS_S) / wall_s
        assert rate < 200, rate  # (it was about 1,050 messages/s before issue 19)
    by = {}
    for m in read_tlog(tlog):
        by[m.get_type()] = by.get(m.get_type(), 0) + 1
    for name, period in STREAM_PERIODS_S.items():  # the tlog: simulated-time rates
        assert by[name] == round(60.0 / period) + 1, name


def test_heartbeat_at_1_hz_wall_clock_without_polls(gcs):
    """Between episodes and until exit nothing polls: the heartbeat's thread keeps 1 Hz."""
    sc, prof = short()
    v = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lambda t: None)
    try:
        v.poll()  # the first heartbeat: the GCS learns the address; then no poll
        got = gcs.pump(2.6)
    finally:
        v.close()
    beats = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert 2 <= len(beats) <= 4, len(beats)


def test_an_idle_run_answers_its_ground_station(gcs):
    """Outside an episode, a run that does not poll (loading its model, rendering
    figures) still answers: the heartbeat's thread reads the input once the run has not
    polled for IDLE_POLL_AFTER_S, so a parameter list comes within about a second."""
    from fdm_explorer.ground.mavlink.vehicle import IDLE_POLL_AFTER_S

    sc, prof = short()
    v = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lambda t: None)
    try:
        v.poll()  # the first heartbeat: the GCS learns the address; then no poll
        assert gcs.wait_for("HEARTBEAT", 2.0) is not None
        asked = time.monotonic()
        gcs.send(gcs.mod.MAVLink_param_request_list_message(1, 1))
        pv = gcs.wait_for("PARAM_VALUE", 10.0)
        took = time.monotonic() - asked
    finally:
        v.close()
    assert pv is not None and took < IDLE_POLL_AFTER_S + 5.0  # (a loaded machine's slack)
    assert v.received["PARAM_REQUEST_LIST"] == 1
    quiet = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lambda t: None, idle_input=False)
    try:  # only its polls read the input: nothing read in 2.5 s without one
        quiet.poll()
        gcs.pump(0.5)  # (its frames: the ground station answers to its address now)
        gcs.send(gcs.mod.MAVLink_param_request_list_message(1, 1))
        time.sleep(IDLE_POLL_AFTER_S + 1.5)
        assert quiet.received["PARAM_REQUEST_LIST"] == 0
        quiet.poll(0.2)
        assert quiet.received["PARAM_REQUEST_LIST"] == 1
    finally:
        quiet.close()


def test_tlog_records_what_was_received_too(gcs, tmp_path):
    sc, prof = short()
    tlog = tmp_path / "in.tlog"
    v = Vehicle(gcs.url, sc, prof, "kinematic", tlog=tlog, on_log=lambda t: None)
    try:
        v.poll()
        gcs.wait_for("HEARTBEAT", 2.0)
        ask(gcs, v, gcs.mod.MAVLink_param_request_read_message(1, 1, b"AC_NF", -1))
    finally:
        v.close()
    msgs = read_tlog(tlog)
    src = [(m.get_type(), m.get_srcSystem()) for m in msgs]
    assert ("PARAM_REQUEST_READ", 255) in src and ("PARAM_VALUE", 1) in src
    assert src.index(("PARAM_REQUEST_READ", 255)) < src.index(("PARAM_VALUE", 1))


def test_attitude_of_the_kinematic_model_banks_into_the_turn(gcs, tmp_path):
    """Pursuit turns toward the target: the derived roll has the sign of the turn (yaw
    rate), and yaw follows the velocity's track."""
    sc, prof = short(12.0)
    v = Vehicle(gcs.url, sc, prof, "kinematic", on_log=lambda t: None, tlog=tmp_path / "att.tlog")
    try:
        fly(sc, prof, v)
    finally:
        v.close()
    msgs = read_tlog(tmp_path / "att.tlog")  # every sample (the wire: 50 Hz wall clock)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    turning = [m for m in att if abs(m.yawspeed) > 0.02]
    assert len(turning) > 20
    assert all(np.sign(m.roll) == np.sign(m.yawspeed) for m in turning)
    vfr = {round(m.heading) for m in msgs if m.get_type() == "VFR_HUD"}
    assert len(vfr) > 3


# ------------------------------------------------------------------ signing on the link


def test_signed_link(gcs, tmp_path):
    """With a key: telemetry is signed; the GCS's signed request is answered, an unsigned
    one dropped and counted; one forged frame with a future timestamp locks no one out."""
    from fdm_explorer.ground.mavlink.signing import enable_signing

    key = bytes(range(32))
    sc, prof = short()
    v = Vehicle(gcs.url, sc, prof, "kinematic", signing_key=key, on_log=lambda t: None)
    try:
        v.poll()
        gcs.pump(0.3)
        assert gcs.frames and all(f[2] & 0x01 for f in gcs.frames)  # incompat flag: signed
        unsigned = gcs.mod.MAVLink_param_request_read_message(1, 1, b"AC_NF", -1)
        got = ask(gcs, v, unsigned)
        assert not [m for m in got if m.get_type() == "PARAM_VALUE"]
        assert v.signing.dropped_unsigned == 1
        enable_signing(gcs.mav, key, link_id=0)
        got = ask(gcs, v, gcs.mod.MAVLink_param_request_read_message(1, 1, b"AC_NF", -1))
        assert [m.param_id for m in got if m.get_type() == "PARAM_VALUE"] == ["AC_NF"]
        # a forged frame: the GCS's ids, a timestamp a day ahead, a wrong hash
        forged = bytearray(
            gcs.mod.MAVLink_param_request_read_message(1, 1, b"SCN_LEVEL", -1).pack(gcs.mav)
        )
        ts = gcs.mav.signing.timestamp + 100_000 * 86_400
        forged[-12:-6] = ts.to_bytes(6, "little")
        forged[-6:] = bytes(6)
        gcs.send_raw(bytes(forged))
        got = ask(gcs, v, gcs.mod.MAVLink_param_request_read_message(1, 1, b"AC_NG", -1))
        assert [m.param_id for m in got if m.get_type() == "PARAM_VALUE"] == ["AC_NG"]
        assert v.signing.dropped_bad_signature == 1
        assert v.bad_frames == 0
    finally:
        v.close()


def test_mavlink2_even_after_pymavlink_was_imported_for_mavlink1(gcs):
    """The pitfall of SPEC §9: pymavlink imported first (MAVLink 1, its default dialect);
    the vehicle still speaks MAVLink 2 of the common dialect."""
    code = (
        "import os; os.environ.pop('MAVLINK20', None)\n"
        "from pymavlink import mavutil\n"
        "assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == '1.0'\n"
        "from fdm_explorer.config import load_scenario\n"
        "from fdm_explorer.evaluation.runner import resolve\n"
        "from fdm_explorer.ground.mavlink.vehicle import Vehicle\n"
        "sc, prof = resolve('kinematic')\n"
        f"v = Vehicle({gcs.url!r}, sc, prof, 'kinematic', on_log=lambda t: None)\n"
        "v.poll(); v.close()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)
    hb = gcs.wait_for("HEARTBEAT", 5.0)
    assert hb is not None and gcs.frames[0][0] == 0xFD


def test_ctrl_c_during_a_live_run_keeps_the_tlog(gcs, tmp_path):
    """Ctrl-C while streaming at real time: exit status 130 with one line, and the tlog
    holds what was sent, the standby heartbeat of the close last."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    tlog = tmp_path / "cut.tlog"
    proc = subprocess.Popen(
        [
            str(CONSOLE),
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            "--mavlink",
            gcs.url,
            "--tlog",
            str(tlog),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    try:
        assert gcs.wait_for("GLOBAL_POSITION_INT", timeout_s=60.0) is not None
        gcs.pump(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "fdm-explorer: interrupted"
    msgs = read_tlog(tlog)
    assert len([m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]) >= 5
    last = msgs[-1]
    assert last.get_type() == "HEARTBEAT" and last.system_status == gcs.mod.MAV_STATE_STANDBY


def test_each_protocol_module_registers_its_messages(vehicle):
    """The link hands each message type to one protocol's handler: these and no more."""
    assert vehicle.handled_messages == {
        "HEARTBEAT",
        "PARAM_REQUEST_LIST",
        "PARAM_REQUEST_READ",
        "PARAM_SET",
        "MISSION_REQUEST_LIST",
        "MISSION_COUNT",
        "MISSION_CLEAR_ALL",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "TIMESYNC",
        "COMMAND_LONG",
        "COMMAND_INT",
        "SET_POSITION_TARGET_LOCAL_NED",
        "FILE_TRANSFER_PROTOCOL",
        "SET_MODE",
        "PING",
    }
