"""A real ground station against the simulation: MAVProxy from PyPI (SPEC §9).

MAVProxy runs headless (no ftp module, so parameters come by PARAM_REQUEST_LIST) and
listens on a free UDP port; the vehicle sends to it. What MAVProxy printed and its own
telemetry log are the evidence. The tests skip only where MAVProxy is not installed.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mavproxy_peer import MODULE_FAILED, FakeVehicle, GroundStation, free_udp_port, mavproxy_script

#: How long MAVProxy may take to start (imports, modules) and to fetch parameters [s].
START_TIMEOUT_S = 30.0
FETCH_TIMEOUT_S = 15.0


@pytest.fixture
def mavproxy() -> Path:
    """mavproxy.py of the interpreter running the tests (skips where not installed)."""
    script, why = mavproxy_script()
    if script is None:
        pytest.skip(why)
    return script


def _by_type(messages: list, kind: str, sysid: int = 1, compid: int = 1) -> list:
    return [m for m in messages if m.get_type() == kind
            and m.get_srcSystem() == sysid and m.get_srcComponent() == compid]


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
    assert {m.type for m in _by_type(messages, "HEARTBEAT")} == {1}  # MAV_TYPE_FIXED_WING
    pos = _by_type(messages, "GLOBAL_POSITION_INT")
    assert pos and all((m.lat, m.lon) == (470_000_000, 85_000_000) for m in pos)
    assert _by_type(messages, "PARAM_VALUE")
