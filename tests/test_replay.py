"""``fdm-explorer replay``: a recorded episode streamed again, as it was recorded."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")

from gcs import Gcs  # noqa: E402

from fdm_explorer.cli import main  # noqa: E402
from fdm_explorer.config import load_scenario  # noqa: E402
from fdm_explorer.evaluation.runner import resolve, run_episodes  # noqa: E402
from fdm_explorer.ground.live import LiveStream  # noqa: E402
from fdm_explorer.ground.mavlink import mavutil  # noqa: E402
from fdm_explorer.ground.mavlink.replay import load_recording  # noqa: E402
from fdm_explorer.ground.mavlink.tlog import TlogWriter  # noqa: E402
from fdm_explorer.ground.mavlink.vehicle import Vehicle  # noqa: E402
from fdm_explorer.policies.baselines import make_baseline  # noqa: E402


def read(path: Path) -> list:
    log = mavutil().mavlink_connection(str(path))
    out = []
    while (m := log.recv_msg()) is not None:
        out.append(m)
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """Two 6 s episodes flown and logged (no listener)."""
    path = tmp_path_factory.mktemp("rec") / "run.tlog"
    sc = load_scenario("explorer").replace(episode={"duration_s": 6.0})
    sc, prof = resolve("kinematic", scenario=sc)
    v = Vehicle("udpout:127.0.0.1:9", sc, prof, "kinematic", tlog=path, on_log=lambda t: None)
    try:
        run_episodes(
            make_baseline("pursuit", sc, prof, seed=0),
            sc,
            prof,
            "kinematic",
            2,
            0,
            stream=LiveStream(sc, [v], speed=math.inf, poller=v.poll),
        )
    finally:
        v.close()
    return path


def fields(m) -> tuple:
    return tuple((k, getattr(m, k)) for k in m.get_fieldnames())


def test_replay_streams_the_recording_again(recorded, tmp_path, capsys):
    """The replayed telemetry (logged by the replaying vehicle) is the recorded telemetry,
    message for message and field for field, at the recorded simulated times."""
    out = tmp_path / "again.tlog"
    gcs = Gcs()
    try:
        rc = main(
            ["replay", str(recorded), "--mavlink", gcs.url, "--speed", "max", "--tlog", str(out)]
        )
        gcs.pump(0.2)
    finally:
        gcs.close()
    assert rc == 0
    text = capsys.readouterr().out
    assert "2 episodes" in text and "13.0 s recorded" in text  # 2 x 6 s + the 1 s gap
    kinds = {
        "GLOBAL_POSITION_INT",
        "ADSB_VEHICLE",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "VFR_HUD",
        "STATUSTEXT",
    }
    a = [m for m in read(recorded) if m.get_type() in kinds]
    b = [m for m in read(out) if m.get_type() in kinds]
    assert [fields(m) for m in b] == [fields(m) for m in a]
    ta = [m._timestamp - a[0]._timestamp for m in a]
    tb = [m._timestamp - b[0]._timestamp for m in b]
    assert tb == pytest.approx(ta, abs=1e-5)
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 1) for m in b)
    assert gcs.of("GLOBAL_POSITION_INT")  # it went out on the link too


def test_replay_paces_by_the_recorded_time(recorded, capsys):
    """``--speed 26``: the 13 s recording takes about half a second."""
    rc = main(["replay", str(recorded), "--mavlink", "udpout:127.0.0.1:9", "--speed", "26"])
    assert rc == 0
    line = capsys.readouterr().out.splitlines()[0]
    wall = float(line.split(" in ")[1].split()[0])
    assert 0.45 <= wall < 5.0, line  # never early; late only by the machine's load


def test_recording_and_its_home(recorded):
    rec = load_recording(recorded)
    o = load_scenario("explorer").origin
    assert (rec.origin.lat_deg, rec.origin.lon_deg) == pytest.approx((o.lat_deg, o.lon_deg))
    assert rec.duration_s == pytest.approx(13.0, abs=1e-3)
    assert rec.items[0][0] == 0.0


def test_a_log_without_the_vehicle_is_refused(tmp_path):
    path = tmp_path / "gcs.tlog"
    mod = mavutil().mavlink
    mav = mod.MAVLink(None, srcSystem=255, srcComponent=190)
    with TlogWriter(path) as w:
        msg = mod.MAVLink_heartbeat_message(mod.MAV_TYPE_GCS, 8, 0, 0, 4, 3)
        w.write(1_000_000, msg.pack(mav))
    with pytest.raises(ValueError, match="no GLOBAL_POSITION_INT from system 1"):
        load_recording(path)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="no MAVLink message"):
        load_recording(empty)
