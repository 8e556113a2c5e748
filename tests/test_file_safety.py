"""Nothing the user gave is destroyed: an output that is not a regular file (a FIFO, a
device, a directory) is written through or refused, never renamed over; no output may name
one of the command's inputs (symlinks and hard links included); a write that fails names
its file and leaves no temporary file behind."""

from __future__ import annotations

import errno
import os
import shutil
import stat
import threading
from pathlib import Path

import pytest
from cli_runner import run_cli

from fdm_explorer import files

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "data" / "agents" / "sac-kinematic-level3.zip"
SHORT = 'name = "short"\n[episode]\nduration_s = 4.0\n'


def fifo_reader(path: Path) -> tuple[threading.Thread, list[bytes]]:
    """A thread reading the FIFO ``path`` to its end (what a ``cat`` on it would get)."""
    got: list[bytes] = []

    def read() -> None:
        with open(path, "rb") as fh:
            got.append(fh.read())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t, got


@pytest.fixture
def no_rename_over(monkeypatch):
    """``os.replace`` that fails the test if asked to rename onto something that is not a
    regular file (what turned ``/dev/full`` into a JSON file)."""
    real = os.replace

    def guarded(src, dst, *a, **k):
        if os.path.exists(dst) and not stat.S_ISREG(os.stat(dst).st_mode):
            raise AssertionError(f"os.replace onto {dst}, which is not a regular file")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", guarded)


# ------------------------------------------------------------- 1. not regular files


def test_a_fifo_is_written_through_not_replaced(tmp_path, no_rename_over):
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    t, got = fifo_reader(fifo)
    files.write_json(fifo, {"a": 1})
    t.join(10)
    assert got == [b'{\n "a": 1\n}\n']
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # still the FIFO
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.fifo"]  # no temp file


def test_a_model_saved_onto_a_fifo_goes_through_it(tmp_path, no_rename_over):
    class Model:
        def save(self, path):
            Path(path).write_bytes(b"PK-model")

    fifo = tmp_path / "model.zip"
    os.mkfifo(fifo)
    t, got = fifo_reader(fifo)
    files.atomic_save_model(Model(), fifo)
    t.join(10)
    assert got == [b"PK-model"] and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_directory_is_refused_in_one_line_naming_it(tmp_path):
    folder = tmp_path / "results.json"
    folder.mkdir()
    (folder / "kept").write_text("x")
    with pytest.raises(OSError) as exc:
        files.write_json(folder, {"a": 1})
    assert str(folder) in str(exc.value) and "is a directory" in str(exc.value)
    assert "\n" not in str(exc.value)
    assert (folder / "kept").read_text() == "x" and sorted(os.listdir(tmp_path)) == ["results.json"]


def test_a_symlink_keeps_pointing_at_the_file_written(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    files.atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_a_full_disk_names_the_file_and_leaves_no_temp(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    out = tmp_path / "res.json"
    out.write_text("old")
    with pytest.raises(OSError) as exc:
        files.write_json(out, {"a": 1})
    assert exc.value.errno == errno.ENOSPC and str(out) in str(exc.value)
    assert out.read_text() == "old" and os.listdir(tmp_path) == ["res.json"]


def test_compare_dynamics_json_out_onto_a_fifo(tmp_path, no_rename_over):
    """The CLI end to end: ``--json-out`` naming a FIFO (``/dev/stdout``-like) gets the
    JSON written through it; the FIFO stays a FIFO."""
    fifo = tmp_path / "res.json"
    os.mkfifo(fifo)
    t, got = fifo_reader(fifo)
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
            str(fifo),
            "--figure",
            str(tmp_path / "f.png"),
        ]
    )
    t.join(10)
    assert rc == 0, err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and b'"policies"' in got[0]


# ------------------------------------------------------------- 2. outputs vs inputs


@pytest.fixture
def inputs(tmp_path) -> dict[str, Path]:
    """A model with its report beside it, a scenario, a profile, a signing key, a
    hyper-parameter file, and a hard link and a symlink to the model."""
    model = tmp_path / "m.zip"
    shutil.copy(MODEL, model)
    shutil.copy(MODEL.with_suffix(".json"), tmp_path / "m.json")
    (tmp_path / "s.toml").write_text(SHORT)
    shutil.copy(ROOT / "aircraft" / "paper-ucav.toml", tmp_path / "a.toml")
    (tmp_path / "key.hex").write_text("ab" * 32 + "\n")
    os.link(model, tmp_path / "hard.zip")
    (tmp_path / "soft.zip").symlink_to(model)
    return {**{p.name: p for p in tmp_path.iterdir()}, "shipped": MODEL.with_suffix(".json")}


LINK = ["--mavlink", "udpout:127.0.0.1:9", "--speed", "max"]
CASES = {  # the destroyed input, the command ({NAME}: that file of the fixture)
    "model as acmi": (
        "m.zip",
        ["evaluate", "--model", "{m.zip}", "--episodes", "1", "--acmi", "{m.zip}"],
    ),
    "model as tlog": (
        "m.zip",
        ["evaluate", "--model", "{m.zip}", "--episodes", "1", *LINK, "--tlog", "{m.zip}"],
    ),
    "demo model": ("m.zip", ["demo", "--model", "{m.zip}", "--episodes", "1", "--acmi", "{m.zip}"]),
    "model report": (
        "m.json",
        ["evaluate", "--model", "{m.zip}", "--episodes", "1", "--acmi", "{m.json}"],
    ),
    "signing key": (
        "key.hex",
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            *LINK,
            "--signing-key",
            "{key.hex}",
            "--tlog",
            "{key.hex}",
        ],
    ),
    "scenario": (
        "s.toml",
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            "--scenario",
            "{s.toml}",
            "--acmi",
            "{s.toml}",
        ],
    ),
    "scenario json-out": (
        "s.toml",
        ["compare-dynamics", "--episodes", "1", "--scenario", "{s.toml}", "--json-out", "{s.toml}"],
    ),
    "aircraft": (
        "a.toml",
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--episodes",
            "1",
            "--aircraft",
            "{a.toml}",
            "--acmi",
            "{a.toml}",
        ],
    ),
    "hard link": (
        "m.zip",
        ["evaluate", "--model", "{m.zip}", "--episodes", "1", "--acmi", "{hard.zip}"],
    ),
    "symlink": (
        "m.zip",
        ["evaluate", "--model", "{m.zip}", "--episodes", "1", "--acmi", "{soft.zip}"],
    ),
    "shipped agent": ("shipped", ["demo", "--episodes", "1", "--acmi", "{shipped}"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_no_output_may_name_an_input(case, inputs, tmp_path):
    victim, argv = CASES[case]
    argv = [str(inputs[a[1:-1]]) if a.startswith("{") else a for a in argv]
    victim_path = inputs[victim]
    before = victim_path.read_bytes()
    rc, out, err = run_cli(argv)
    assert rc == 2, err
    assert victim_path.read_bytes() == before
    assert len(err.strip().splitlines()) == 1 and "which this command reads" in err, err


def test_replay_refuses_its_log_as_an_output(tmp_path):
    log = tmp_path / "run.tlog"
    log.write_bytes(b"not a log yet")
    os.link(log, tmp_path / "same.acmi")
    rc, _, err = run_cli(["replay", str(log), "--acmi", str(tmp_path / "same.acmi")])
    assert rc == 2 and "PATH.tlog" in err and log.read_bytes() == b"not a log yet"


def test_two_outputs_that_are_one_file_by_a_hard_link(tmp_path):
    a = tmp_path / "a.png"
    a.write_bytes(b"kept")
    os.link(a, tmp_path / "b.png")
    rc, _, err = run_cli(
        [
            "compare-dynamics",
            "--episodes",
            "1",
            "--figure",
            str(a),
            "--json-out",
            str(tmp_path / "b.png"),
        ]
    )
    assert rc == 2 and "name the same file" in err and a.read_bytes() == b"kept", err
