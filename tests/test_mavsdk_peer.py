"""MAVSDK from PyPI (the native binding, ``pip install mavsdk``) as a real peer (issue 19).

MAVSDK listens on a free UDP port (``udpin://``) and the simulation streams to it
(``--mavlink udpout:``), as MAVSDK's users run it against PX4 SITL:

- against ``demo --episodes 1 --speed 20``: position, attitude, velocity, home, flight
  mode, in-air state, health and every parameter read through MAVSDK's plugins hold the
  values the vehicle sent (its tlog) and holds (its parameters, integers included); its
  ``offboard.start()`` is refused with a reason (no ``--offboard``);
- against ``evaluate --offboard --speed 20``: ``scripts/examples/offboard_pursuit_mavsdk.py``
  arms, starts offboard and flies the UCAV with velocity setpoints to a capture.

Skipped, with the reason, only where ``import mavsdk`` fails (no wheel for the platform).
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

try:
    import mavsdk  # noqa: F401

    MAVSDK_MISSING = None
except ImportError as exc:  # (no wheel for this platform, or not installed)
    MAVSDK_MISSING = f"MAVSDK cannot be imported here ({exc}): pip install mavsdk"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(MAVSDK_MISSING is not None, reason=str(MAVSDK_MISSING)),
]

from fdm_explorer.cli import DEMO_SCENARIO  # noqa: E402
from fdm_explorer.config import load_aircraft, load_scenario  # noqa: E402
from fdm_explorer.ground.mavlink import mavutil  # noqa: E402
from fdm_explorer.ground.mavlink.vehicle import OFFBOARD_TIMEOUT_S, vehicle_params  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CONSOLE = Path(sys.executable).parent / "fdm-explorer"
SCRIPT = ROOT / "scripts" / "examples" / "offboard_pursuit_mavsdk.py"
#: How long MAVSDK waits for the vehicle (the console script's start-up) [s].
CONNECT_TIMEOUT_S = 90.0
#: Longest run: a 400 s episode at 20 times real time (20 s) after its start-up.
RUN_TIMEOUT_S = 150.0
#: MAVSDK's set_velocity_ned type_mask: position, acceleration and yaw rate ignored.
VELOCITY_MASK = 0x09C7


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    """``fdm-explorer ARGS`` running this checkout's code, Ctrl-C at its default."""
    path = os.environ.get("PYTHONPATH")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + (os.pathsep + path if path else ""))
    return subprocess.Popen(
        [str(CONSOLE), *args],
        cwd=cwd,
        env=env,
        text=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _finish(proc: subprocess.Popen) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _tlog(path: Path) -> list[Any]:
    log = mavutil().mavlink_connection(str(path))
    out = []
    while (m := log.recv_msg()) is not None:
        out.append(m)
    return out


async def _until(get: Any, ok: Any, timeout_s: float = 30.0) -> Any:
    """``await get()`` until ``ok(value)`` (MAVSDK's getters answer from its cache)."""
    end = time.monotonic() + timeout_s
    while True:
        value = await get()
        if ok(value) or time.monotonic() > end:
            return value
        await asyncio.sleep(0.05)


async def _read_demo(url: str) -> dict[str, Any]:
    """Connect on ``url`` and read the vehicle through MAVSDK's plugins, mid-episode."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    got: dict[str, Any] = {"texts": []}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=CONNECT_TIMEOUT_S)
        assert system is not None, "MAVSDK found no autopilot"
        tel = TelemetryAsync(system)

        async def texts() -> None:
            async for st in tel.subscribe_status_text():
                got["texts"].append(st.text)

        task = asyncio.create_task(texts())
        got["autopilot"] = await system.autopilot_type()
        got["position"] = await _until(tel.position, lambda p: math.isfinite(p.latitude_deg))
        got["in_air"] = await _until(tel.in_air, bool)
        got["attitude"] = await tel.attitude_euler()
        got["velocity"] = await tel.velocity_ned()
        got["home"] = await _until(tel.home, lambda h: math.isfinite(h.latitude_deg))
        got["flight_mode"] = await tel.flight_mode()
        got["armed"] = await tel.armed()
        got["health"] = await _until(tel.health, lambda h: h.is_armable)
        t0 = time.monotonic()
        got["params"] = await ParamAsync(system).get_all_params()
        got["params_s"] = time.monotonic() - t0
        offboard = OffboardAsync(system)
        await offboard.set_velocity_ned(VelocityNedYaw(200.0, 0.0, 0.0, 0.0))
        try:
            await offboard.start()
            got["offboard_start"] = "accepted"
        except OffboardError as exc:
            got["offboard_start"] = exc.result.name
        await _until(
            lambda: asyncio.sleep(0, got["texts"]),
            lambda t: any("OFFBOARD refused" in x for x in t),
            5.0,
        )
        task.cancel()
    return got


def test_mavsdk_reads_the_demo(tmp_path: Path) -> None:
    """MAVSDK against ``demo --episodes 1 --speed 20``: every value it reads is one the
    vehicle sent (the tlog) or holds (its parameters: REAL32, SCN_LEVEL reads 3, not the
    bits of 3.0f); the mode is named (MISSION), in air, armable; offboard.start() without
    --offboard is denied and a STATUSTEXT says why."""
    sc = load_scenario(DEMO_SCENARIO["kinematic"])
    params = vehicle_params(
        sc,
        load_aircraft(sc.aircraft),
        "kinematic",
        speed=20.0,
        offboard_timeout_s=OFFBOARD_TIMEOUT_S,
    )
    port = _free_port()
    tlog = tmp_path / "demo.tlog"
    demo = _start(
        [
            "demo",
            "--episodes",
            "1",
            "--speed",
            "20",
            "--mavlink",
            f"udpout:127.0.0.1:{port}",
            "--tlog",
            str(tlog),
            "--figure",
            str(tmp_path / "demo.png"),
        ],
        tmp_path,
    )
    try:
        got = asyncio.run(_read_demo(f"udpin://127.0.0.1:{port}"))
    finally:
        out, err = _finish(demo)
    assert demo.returncode == 0, (out, err)

    from mavsdk.asyncio import Autopilot
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    assert got["autopilot"] == Autopilot.PX4
    assert got["flight_mode"] == FlightMode.MISSION  # the policy flies
    assert got["in_air"] and got["armed"]
    h = got["health"]
    assert h.is_armable and h.is_global_position_ok and h.is_home_position_ok
    # (battery: SYS_STATUS marks it not sent, as MAVLink says; MAVSDK shows the marker
    # as 65.535 V, since it decodes voltage_battery without checking UINT16_MAX)
    o = sc.origin
    home = got["home"]
    assert round(home.latitude_deg * 1e7) == round(o.lat_deg * 1e7)
    assert round(home.longitude_deg * 1e7) == round(o.lon_deg * 1e7)
    assert home.absolute_altitude_m == pytest.approx(o.ground_alt_m, abs=1e-3)

    ap = got["params"]
    assert ap.int_params == []  # every parameter REAL32, as the vehicle says
    read = {p.name: p.value for p in ap.float_params}
    assert sorted(read) == sorted(p.name for p in params)
    for p in params:  # float32 on the wire; integers exactly
        assert read[p.name] == pytest.approx(p.value, rel=1e-6, abs=1e-6), p.name
        if p.integer:
            assert read[p.name] == p.value, p.name
    assert read["SCN_LEVEL"] == float(sc.episode.level)

    assert got["offboard_start"] == "COMMAND_DENIED", got["offboard_start"]
    assert any("mode OFFBOARD refused: offboard control is off" in t for t in got["texts"]), got[
        "texts"
    ]

    msgs = _tlog(tlog)  # what the vehicle sent: MAVSDK read one of them, exactly
    pos, att, vel = got["position"], got["attitude"], got["velocity"]
    gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1]
    assert any(
        m.lat == round(pos.latitude_deg * 1e7)
        and m.lon == round(pos.longitude_deg * 1e7)
        and m.alt == round(pos.absolute_altitude_m * 1e3)
        and m.relative_alt == round(pos.relative_altitude_m * 1e3)
        for m in gpi
    )
    assert any(
        (m.vx, m.vy, m.vz)
        == (round(vel.north_m_s * 100), round(vel.east_m_s * 100), round(vel.down_m_s * 100))
        for m in gpi
    )
    atts = [m for m in msgs if m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1]
    assert any(
        abs(math.degrees(m.roll) - att.roll_deg) < 1e-3
        and abs(math.degrees(m.pitch) - att.pitch_deg) < 1e-3
        and abs(math.degrees(m.yaw) - att.yaw_deg) < 1e-3
        for m in atts
    )


def _script() -> Any:
    spec = importlib.util.spec_from_file_location("offboard_pursuit_mavsdk", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def test_mavsdk_flies_evaluate_offboard_to_a_capture(tmp_path: Path) -> None:
    """``scripts/examples/offboard_pursuit_mavsdk.py`` (MAVSDK) against ``evaluate --offboard
    --speed 20``: arm accepted, offboard.start() accepted (the heartbeat says OFFBOARD),
    every setpoint MAVSDK's velocity mask, flown to a capture; OFFB_TIMEOUT in wall clock
    keeps the 20 Hz peer in control at 20 times real time."""
    mod = _script()
    port = _free_port()
    tlog = tmp_path / "offboard.tlog"
    run = _start(
        [
            "evaluate",
            "--offboard",
            "--episodes",
            "1",
            "--speed",
            "20",
            "--seed",
            "3",
            "--mavlink",
            f"udpout:127.0.0.1:{port}",
            "--tlog",
            str(tlog),
            "--json",
        ],
        tmp_path,
    )
    try:
        seen = asyncio.run(mod.fly(f"udpin://127.0.0.1:{port}", 1, CONNECT_TIMEOUT_S))
    finally:
        out, err = _finish(run)
    assert run.returncode == 0, (out, err)
    assert seen.offboard_started and seen.setpoints > 100, seen
    assert len(seen.ends) == 1 and "captured True" in seen.ends[0], seen.ends
    result = json.loads(out)
    assert result["capture_rate"] == 1.0, result

    msgs = _tlog(tlog)
    acks = {(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"}
    mav = mavutil().mavlink
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED) in acks
    assert (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED) in acks
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert {mavutil().mode_string_v10(m) for m in beats} == {"OFFBOARD"}
    masks = {m.type_mask for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"}
    assert masks == {VELOCITY_MASK}, masks
    assert "no setpoint for" not in err, err  # never timed out while the peer sent
