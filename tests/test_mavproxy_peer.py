"""A real ground station against the simulation: MAVProxy from PyPI (SPEC §9).

MAVProxy runs headless (without its ftp module, so parameters come by PARAM_REQUEST_LIST;
one test loads it: FTP is NAKed, the parameters come at once) and
listens on a free UDP port; the vehicle sends to it. What MAVProxy printed and its own
telemetry log are the evidence. The tests skip only where MAVProxy is not installed.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mavproxy_peer import (
    MODULE_FAILED,
    MODULES,
    FakeVehicle,
    GroundStation,
    free_udp_port,
    mavproxy_script,
)

from fdm_explorer.cli import DEMO_SCENARIO
from fdm_explorer.config import load_aircraft, load_scenario
from fdm_explorer.ground.mavlink.vehicle import OFFBOARD_TIMEOUT_S, vehicle_params

#: A real MAVProxy process per test: ``make test`` leaves these out.
pytestmark = pytest.mark.slow

#: How long MAVProxy may take to start (imports, modules) and to fetch parameters [s].
START_TIMEOUT_S = 30.0
FETCH_TIMEOUT_S = 15.0
#: Longest the demo may run [s]: the baseline's episode, then the agent's streamed one
#: (400 s of simulated time at 20 times real time: 20 s), each after its start-up.
DEMO_TIMEOUT_S = 90.0
#: MAV_TYPE_FIXED_WING (HEARTBEAT.type).
FIXED_WING = 1
#: Positions must lie within the map, widened by this factor: WGS-84 against the map's
#: spherical Earth, and the target, which may leave the map.
MAP_MARGIN = 1.1
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def mavproxy() -> Path:
    """mavproxy.py of the interpreter running the tests (skips where not installed)."""
    script, why = mavproxy_script()
    if script is None:
        pytest.skip(why)
    return script


def _worktree_env() -> dict[str, str]:
    """The environment of a console script that must run this checkout's code."""
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=str(ROOT) + (os.pathsep + path if path else ""))


def _default_sigint() -> None:
    """In the child: Ctrl-C at its default (see tests/test_cli.py)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _by_type(messages: list, kind: str, sysid: int = 1, compid: int = 1) -> list:
    return [
        m
        for m in messages
        if m.get_type() == kind and m.get_srcSystem() == sysid and m.get_srcComponent() == compid
    ]


def _saved_params(gcs: GroundStation) -> dict[str, float]:
    """The parameters MAVProxy saved after a complete fetch (its mav.parm)."""
    lines = gcs.params_file.read_text().splitlines()
    return {name: float(value) for name, value in (line.split() for line in lines if line)}


def test_mavproxy_against_a_fake_vehicle(mavproxy: Path, tmp_path: Path) -> None:
    """The ground-station side alone: MAVProxy detects a minimal vehicle, fetches its two
    parameters by PARAM_REQUEST_LIST and logs what it received."""
    port = free_udp_port()
    with GroundStation(mavproxy, port, tmp_path / "gcs") as gcs:
        assert gcs.wait_for("Waiting for heartbeat", START_TIMEOUT_S), gcs.output
        with FakeVehicle(port, lat_deg=47.0, lon_deg=8.5) as fake:
            fetched = gcs.wait_for(f"Received {len(fake.PARAMS)} parameters", FETCH_TIMEOUT_S)
    out = gcs.output
    assert fetched, out
    assert "Detected vehicle 1:1" in out
    assert MODULE_FAILED not in out, out
    assert "PARAM_REQUEST_LIST" in fake.received
    assert _saved_params(gcs) == fake.PARAMS
    messages = gcs.tlog_messages()
    assert {m.type for m in _by_type(messages, "HEARTBEAT")} == {FIXED_WING}
    pos = _by_type(messages, "GLOBAL_POSITION_INT")
    assert pos and all((m.lat, m.lon) == (470_000_000, 85_000_000) for m in pos)
    assert _by_type(messages, "PARAM_VALUE")


def test_mavproxy_against_the_demo(mavproxy: Path, tmp_path: Path) -> None:
    """``fdm-explorer demo --mavlink`` with MAVProxy as its ground station: MAVProxy detects
    vehicle 1:1, fetches every parameter, and its own tlog holds the vehicle's telemetry
    at the scenario's place on Earth."""
    sc = load_scenario(DEMO_SCENARIO["kinematic"])  # what demo flies by default
    speed = 20.0
    params = vehicle_params(
        sc,
        load_aircraft(sc.aircraft),
        "kinematic",
        speed=speed,
        offboard_timeout_s=OFFBOARD_TIMEOUT_S,
    )
    port = free_udp_port()
    with GroundStation(mavproxy, port, tmp_path / "gcs") as gcs:
        assert gcs.wait_for("Waiting for heartbeat", START_TIMEOUT_S), gcs.output
        demo = subprocess.Popen(
            [
                str(Path(sys.executable).parent / "fdm-explorer"),
                "demo",
                "--episodes",
                "1",
                "--speed",
                str(speed),
                "--mavlink",
                f"udpout:127.0.0.1:{port}",
                "--figure",
                str(tmp_path / "demo.png"),
            ],
            cwd=tmp_path,
            env=_worktree_env(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_default_sigint,
        )
        try:
            out, err = demo.communicate(timeout=DEMO_TIMEOUT_S)
        finally:
            if demo.poll() is None:
                demo.kill()
                demo.communicate()
        gcs.stop()
    log = gcs.output
    assert demo.returncode == 0, (out, err)
    assert "Detected vehicle 1:1" in log, log
    assert MODULE_FAILED not in log and "Traceback" not in log, log
    assert f"Received {len(params)} parameters" in log, log
    saved = _saved_params(gcs)
    assert sorted(saved) == sorted(p.name for p in params)
    for p in params:  # values travel as float32
        assert saved[p.name] == pytest.approx(p.value, rel=1e-6, abs=1e-6), p.name

    messages = gcs.tlog_messages()
    kinds = {m.get_type() for m in messages}
    assert "PARAM_REQUEST_LIST" in kinds and "FILE_TRANSFER_PROTOCOL" not in kinds  # no ftp
    types = {m.type for m in _by_type(messages, "HEARTBEAT")}
    assert types == {FIXED_WING}, types  # MAV_TYPE of every heartbeat from 1:1
    o, half_m = sc.origin, sc.map.half_width_m * MAP_MARGIN
    dlat = math.degrees(half_m / sc.map.earth_radius_m)
    dlon = dlat / math.cos(math.radians(o.lat_deg))
    for kind in ("GLOBAL_POSITION_INT", "ADSB_VEHICLE"):  # the UCAV, the target
        fixes = _by_type(messages, kind)
        assert fixes, kind
        off = [
            (m.lat, m.lon)
            for m in fixes
            if abs(m.lat * 1e-7 - o.lat_deg) > dlat or abs(m.lon * 1e-7 - o.lon_deg) > dlon
        ]
        assert not off, (kind, len(off), off[:3])
        assert len({(m.lat, m.lon) for m in fixes}) > 1, kind  # it flies
    for kind in ("ATTITUDE", "VFR_HUD"):
        assert _by_type(messages, kind), kind


def test_mavproxy_with_ftp_has_the_parameters_at_once(mavproxy: Path, tmp_path: Path) -> None:
    """MAVProxy with its ftp module loaded (parameters by FTP first) against ``demo
    --speed 20``: every FTP request is NAKed, so the full parameter list is there within
    3 s of detecting the vehicle; no "fence breach" (the geofence is present and healthy);
    under 1 % of the vehicle's frames lost (sequence gaps in MAVProxy's own tlog)."""
    sc = load_scenario(DEMO_SCENARIO["kinematic"])
    n_params = len(
        vehicle_params(
            sc,
            load_aircraft(sc.aircraft),
            "kinematic",
            speed=20.0,
            offboard_timeout_s=OFFBOARD_TIMEOUT_S,
        )
    )
    port = free_udp_port()
    with GroundStation(
        mavproxy, port, tmp_path / "gcs", modules=MODULES + ",ftp", commands="set flushlogs 1"
    ) as gcs:
        assert gcs.wait_for("Waiting for heartbeat", START_TIMEOUT_S), gcs.output
        demo = subprocess.Popen(
            [
                str(Path(sys.executable).parent / "fdm-explorer"),
                "demo",
                "--episodes",
                "1",
                "--speed",
                "20",
                "--mavlink",
                f"udpout:127.0.0.1:{port}",
                "--figure",
                str(tmp_path / "demo.png"),
            ],
            cwd=tmp_path,
            env=_worktree_env(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_default_sigint,
        )
        try:
            assert gcs.wait_for("Detected vehicle 1:1", START_TIMEOUT_S), gcs.output
            detected = time.monotonic()
            assert gcs.wait_for(f"Received {n_params} parameters", FETCH_TIMEOUT_S), gcs.output
            fetch_s = time.monotonic() - detected
            out, err = demo.communicate(timeout=DEMO_TIMEOUT_S)
        finally:
            if demo.poll() is None:
                demo.kill()
                demo.communicate()
        gcs.stop()
    log = gcs.output
    assert demo.returncode == 0, (out, err)
    assert fetch_s < 3.0, (fetch_s, log)
    assert "fence breach" not in log and "FTP: request timed out" not in log, log
    assert "Mode MISSION" in log, log  # PX4's custom mode, named (not ArduPlane's table)
    messages = gcs.tlog_messages()
    assert _by_type(messages, "FILE_TRANSFER_PROTOCOL"), "no FTP answer"  # the NAKs
    seqs = [m.get_seq() for m in messages if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]
    lost = sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:], strict=False))
    assert lost < 0.01 * (lost + len(seqs)), (lost, len(seqs))
