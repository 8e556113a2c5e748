"""The ground-tool flags on the command line: a live run flies what a batched run flies,
Tacview recordings of demo/evaluate/replay parse, and the summary names what was made."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from fdm_explorer.cli import main  # noqa: E402
from fdm_explorer.ground.acmi import read_acmi  # noqa: E402

SHORT = 'name = "short"\n[episode]\nduration_s = 8.0\n[target]\nmodel = "straight"\n'


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def _json(argv, capsys) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_a_live_run_flies_the_batched_run_s_episodes(short, tmp_path, capsys):
    """With a deterministic target, ``evaluate --acmi`` (episodes one at a time, paced at
    max) gives the metrics of the batched evaluation, and the recording holds every
    episode."""
    base = [
        "evaluate",
        "--policy",
        "pursuit",
        "--scenario",
        str(short),
        "--episodes",
        "3",
        "--json",
    ]
    batched = _json(base, capsys)
    acmi = tmp_path / "run.acmi"
    live = _json(base + ["--acmi", str(acmi)], capsys)
    drop = {"wall_s", "workers"}
    assert {k: v for k, v in live.items() if k not in drop} == {
        k: v for k, v in batched.items() if k not in drop
    }
    rec = read_acmi(acmi)
    assert len(rec["objects"]) == 6  # a UCAV and a target per episode
    ucavs = [o for o in rec["objects"].values() if o.props.get("Color") == "Blue"]
    assert len(ucavs) == 3 and all(o.removed_s is not None for o in ucavs)
    # 8 s at 10 Hz, both ends
    assert all(len(o.states) == 81 for o in ucavs)


def test_demo_with_mavlink_and_acmi(short, tmp_path, capsys):
    tlog, acmi = tmp_path / "d.tlog", tmp_path / "d.acmi"
    rc = main(
        [
            "demo",
            "--scenario",
            str(short),
            "--episodes",
            "1",
            "--speed",
            "max",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--tlog",
            str(tlog),
            "--acmi",
            str(acmi),
            "--figure",
            str(tmp_path / "d.png"),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert f"tlog: {tlog}" in out and f"tacview recording: {acmi}" in out
    assert tlog.stat().st_size > 1000
    assert read_acmi(acmi)["objects"]


def test_replay_to_acmi_follows_the_log(short, tmp_path, capsys):
    """A tlog replayed into Tacview: the UCAV's positions are the logged ones."""
    from fdm_explorer.ground.mavlink import mavutil

    tlog, acmi = tmp_path / "e.tlog", tmp_path / "e.acmi"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "pn",
                "--scenario",
                str(short),
                "--episodes",
                "1",
                "--mavlink",
                "udpout:127.0.0.1:9",
                "--speed",
                "max",
                "--tlog",
                str(tlog),
            ]
        )
        == 0
    )
    assert main(["replay", str(tlog), "--acmi", str(acmi)]) == 0
    capsys.readouterr()
    log = mavutil().mavlink_connection(str(tlog))
    gpi = []
    while (m := log.recv_msg()) is not None:
        if m.get_type() == "GLOBAL_POSITION_INT":
            gpi.append((m.time_boot_ms / 1000, m.lon / 1e7, m.lat / 1e7, m.alt / 1000))
    rec = read_acmi(acmi)
    (ucav,) = [o for o in rec["objects"].values() if o.props.get("Color") == "Blue"]
    logged = {round(t, 3): (lon, lat, alt) for t, lon, lat, alt in gpi}
    assert len(ucav.states) >= 80
    for t, lon, lat, alt, *_ in ucav.states:
        want = logged[round(t, 3)]
        assert (lon, lat) == pytest.approx(want[:2], abs=2e-7)
        assert alt == pytest.approx(want[2], abs=0.01)


def test_jsbsim_and_a_trained_agent_stream_too(tmp_path, capsys):
    """The F-16 on JSBSim flown by the shipped agent, streamed: ATTITUDE is the FDM's
    (a body pitch other than the flight path) and the episode's metrics are printed."""
    pytest.importorskip("jsbsim")
    from fdm_explorer.ground.mavlink import mavutil
    from fdm_explorer.policies.agents import shipped_agent_path

    sc = tmp_path / "f16short.toml"
    f16 = Path(__file__).resolve().parents[1] / "fdm_explorer" / "scenarios" / "explorer-f16.toml"
    assert "[episode]" not in f16.read_text()
    sc.write_text(f16.read_text() + "\n[episode]\nduration_s = 4.0\n")
    tlog = tmp_path / "j.tlog"
    rc = main(
        [
            "evaluate",
            "--model",
            str(shipped_agent_path("jsbsim", 3)),
            "--dynamics",
            "jsbsim",
            "--scenario",
            str(sc),
            "--episodes",
            "1",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--speed",
            "max",
            "--tlog",
            str(tlog),
            "--json",
        ]
    )
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["dynamics"] == "jsbsim" and s["episodes"] == 1
    log = mavutil().mavlink_connection(str(tlog))
    att, gpi = [], []
    while (m := log.recv_msg()) is not None:
        if m.get_type() == "ATTITUDE":
            att.append(m)
        elif m.get_type() == "GLOBAL_POSITION_INT":
            gpi.append(m)
    assert len(att) == 81 and len(gpi) == 41
    g = gpi[-1]
    gamma = np.arctan2(-g.vz, np.hypot(g.vx, g.vy))
    assert abs(att[-1].pitch - gamma) > 1e-3


def test_a_refused_tcp_link_keeps_stdout_clean(capsys):
    """``--mavlink tcp:`` to a closed port: exit 2 with one line on stderr; pymavlink's
    retry lines go to stderr too, so ``--json`` output is never mixed with them."""
    import socket

    with socket.socket() as s:  # a port that was free a moment ago: nothing listens on it
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "pursuit",
                "--episodes",
                "1",
                "--json",
                "--mavlink",
                f"tcp:127.0.0.1:{port}",
            ]
        )
        == 2
    )
    out = capsys.readouterr()
    assert out.out == ""
    assert "cannot open it" in out.err
