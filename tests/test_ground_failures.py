"""The ground tools when something goes wrong: a damaged tlog is refused before anything
streams (naming the damaged span), a full disk under ``--acmi``/``--tlog``/``replay
--acmi`` names the file and leaves no partial recording, a refused TCP ``--mavlink`` is
one line."""

from __future__ import annotations

import math
import os
import re
import stat
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from cli_runner import run_cli  # noqa: E402

from fdm_explorer.config import load_scenario  # noqa: E402
from fdm_explorer.evaluation.runner import resolve, run_episodes  # noqa: E402
from fdm_explorer.ground.live import LiveStream  # noqa: E402
from fdm_explorer.ground.mavlink.vehicle import Vehicle  # noqa: E402
from fdm_explorer.policies.baselines import make_baseline  # noqa: E402

SHORT = 'name = "short"\n[episode]\nduration_s = 4.0\n'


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


def full_device(tmp_path: Path) -> Path:
    """A stand-in for ``/dev/full`` made in ``tmp_path`` (a character device whose writes
    fail with ENOSPC); skipped where device nodes cannot be made (not root)."""
    path = tmp_path / "full.out"
    try:
        os.mknod(path, stat.S_IFCHR | 0o600, os.makedev(1, 7))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc})")
    return path


# ------------------------------------------------------------- 12. a damaged tlog


@pytest.mark.parametrize("outputs", [["--acmi", "{out}"], ["--mavlink", "udpout:127.0.0.1:9"]])
def test_a_damaged_tlog_is_refused_before_anything_streams(recorded, tmp_path, outputs):
    data = bytearray(recorded.read_bytes())
    rng = np.random.default_rng(0)
    for i in rng.choice(np.arange(200, len(data)), size=2000, replace=False):
        data[i] ^= 0xFF
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "out.acmi"
    argv = [
        "replay",
        str(damaged),
        "--speed",
        "max",
        *[str(out) if a == "{out}" else a for a in outputs],
    ]
    rc, stdout, err = run_cli(argv)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "is damaged" in err and "between" in err
    assert stdout == "" and not out.exists()


def test_a_log_cut_mid_frame_still_replays(recorded, tmp_path):
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(recorded.read_bytes()[:-5])  # a run killed while writing
    rc, out, err = run_cli(["replay", str(cut), "--acmi", str(tmp_path / "o.acmi")])
    assert rc == 0, err and (tmp_path / "o.acmi").stat().st_size > 0


def test_time_going_back_is_refused(recorded, tmp_path):
    """Every frame sound, but two records swapped: the stamps go back."""
    from fdm_explorer.ground.mavlink.tlog import TlogWriter, read_tlog

    frames = [(us, msg.get_msgbuf()) for us, msg in read_tlog(recorded)]
    frames[40], frames[41] = frames[41], frames[40]
    frames[300] = (frames[300][0] - 10_000_000, frames[300][1])
    swapped = tmp_path / "swapped.tlog"
    with TlogWriter(swapped) as w:
        for us, frame in frames:
            w.write(us, frame)
    rc, _, err = run_cli(["replay", str(swapped), "--acmi", str(tmp_path / "o.acmi")])
    assert rc == 2 and "time going back" in err and not (tmp_path / "o.acmi").exists(), err


def test_one_frame_failing_its_crc_is_refused_naming_where(recorded, tmp_path):
    """Stamps in order, one frame's payload byte flipped: its CRC fails, the log is refused
    naming the byte offset."""
    from fdm_explorer.ground.mavlink.tlog import read_tlog

    frames = [msg.get_msgbuf() for _, msg in read_tlog(recorded)]
    at = sum(8 + len(f) for f in frames[:100]) + 8 + 12  # inside frame 100's payload
    data = bytearray(recorded.read_bytes())
    data[at] ^= 0x01
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(bytes(data))
    rc, _, err = run_cli(["replay", str(bad), "--acmi", str(tmp_path / "o.acmi")])
    assert rc == 2 and "failing their CRC" in err and "time going back" not in err, err
    span = re.search(r"between bytes ([\d,]+) and ([\d,]+)", err)
    offsets = [int(g.replace(",", "")) for g in span.groups()]
    assert all(at - 300 < o < at + 300 for o in offsets), (at, err)
    assert not (tmp_path / "o.acmi").exists()


# ------------------------------------------------------------- 11. a full disk


def test_replay_acmi_on_a_full_disk_names_the_file(recorded, tmp_path):
    full = full_device(tmp_path)
    rc, _, err = run_cli(["replay", str(recorded), "--acmi", str(full)])
    assert rc == 1 and str(full) in err and "No space left" in err, err
    assert len(err.strip().splitlines()) == 1
    assert stat.S_ISCHR(os.stat(full).st_mode)  # written through, still the device


@pytest.mark.parametrize("flag", ["--acmi", "--tlog"])
def test_evaluate_recordings_on_a_full_disk_name_the_file(flag, tmp_path):
    full = full_device(tmp_path)
    sc = tmp_path / "short.toml"
    sc.write_text(SHORT)
    link = ["--mavlink", "udpout:127.0.0.1:9"] if flag == "--tlog" else []
    rc, _, err = run_cli(
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            "--scenario",
            str(sc),
            "--speed",
            "max",
            *link,
            flag,
            str(full),
        ]
    )
    assert rc == 1 and str(full) in err and "No space left" in err, err
    assert stat.S_ISCHR(os.stat(full).st_mode)


def test_json_out_on_a_full_device_is_written_through_and_named(tmp_path):
    """The issue's ``--json-out /dev/full``: the device stays a device, exit 1 naming it."""
    full = full_device(tmp_path)
    sc = tmp_path / "short.toml"
    sc.write_text(SHORT)
    rc, _, err = run_cli(
        [
            "compare-dynamics",
            "--policies",
            "pursuit",
            "--episodes",
            "1",
            "--scenario",
            str(sc),
            "--workers",
            "1",
            "--json-out",
            str(full),
            "--figure",
            str(tmp_path / "f.png"),
        ]
    )
    assert rc == 1 and str(full) in err and "No space left" in err, err
    assert stat.S_ISCHR(os.stat(full).st_mode)


def test_a_partial_acmi_is_removed_when_the_run_fails(tmp_path, monkeypatch):
    import fdm_explorer.ground.live as live

    def fail(*a, **k):
        raise OSError(5, "Input/output error")

    out = tmp_path / "o.acmi"
    monkeypatch.setattr(live.LiveStream, "end_episode", fail)
    sc = tmp_path / "short.toml"
    sc.write_text(SHORT)
    rc, _, err = run_cli(
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            "--scenario",
            str(sc),
            "--acmi",
            str(out),
        ]
    )
    assert rc == 1 and not out.exists(), err


# ------------------------------------------------------------- 11. a refused TCP link


def test_a_refused_tcp_link_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        rc, out, err = run_cli(
            [
                "evaluate",
                "--policy",
                "pursuit",
                "--episodes",
                "1",
                "--mavlink",
                f"tcp:127.0.0.1:{port}",
            ]
        )
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Connection refused" in err, err
