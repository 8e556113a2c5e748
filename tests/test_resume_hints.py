"""A stopped training says how to go on, and that command works (each hint is run here):
a new total given on resume is the run's; a run stopped before its first checkpoint trains
again from step 0; a damaged run record, configuration or episode log is refused in one
line naming the file, and left as it was."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest
from cli_runner import run_cli

pytest.importorskip("stable_baselines3")

from fdm_explorer.cli.train import Terminated  # noqa: E402
from fdm_explorer.learning import callbacks  # noqa: E402

#: A tiny run: level 1 episodes of 40 steps, 4 envs, 2 x 16 networks, a checkpoint every
#: 400 steps, no held-out evaluation (with --scenario SHORT).
SHORT = 'name = "short"\n[episode]\nduration_s = 40.0\n'
FLAGS = [
    "--level",
    "1",
    "--n-envs",
    "4",
    "--eval-every",
    "0",
    "--checkpoint-every",
    "400",
    "--no-progress",
    "--hyperparams",
    "net_arch=[16,16]",
    "batch_size=32",
    "learning_starts=200",
    "buffer_size=20000",
    "log_every=200",
]


@pytest.fixture(scope="module")
def flags(tmp_path_factory) -> list[str]:
    path = tmp_path_factory.mktemp("sc") / "short.toml"
    path.write_text(SHORT)
    return [*FLAGS, "--scenario", str(path)]


def stop_at(monkeypatch, step: int) -> None:
    """SIGTERM (as :class:`Terminated`) once the training reaches ``step``."""
    real = callbacks.TrainingClock._on_step

    def stop(self):
        if self.model.num_timesteps >= step:
            raise Terminated
        return real(self)

    monkeypatch.setattr(callbacks.TrainingClock, "_on_step", stop)


def run_hint(err: str) -> tuple[int, str, str]:
    """Run the command the stderr line ``err`` ends with (after ``with: ``)."""
    line = err.strip().splitlines()[-1]
    assert " with: fdm-explorer " in line, err
    return run_cli(shlex.split(line.split(" with: ", 1)[1])[1:])


def timesteps(run_dir: Path) -> int:
    return json.loads((run_dir / "run.json").read_text())["result"]["timesteps"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory, flags) -> Path:
    """A finished run of 400 steps (one checkpoint)."""
    run_dir = tmp_path_factory.mktemp("fin") / "r"
    rc, _, err = run_cli(["train", "--steps", "400", *flags, "--run-dir", str(run_dir)])
    assert rc == 0, err
    return run_dir


def copy_of(run_dir: Path, tmp_path: Path) -> Path:
    out = tmp_path / "r"
    shutil.copytree(run_dir, out)
    return out


def test_a_new_total_on_resume_is_the_runs(finished, tmp_path, monkeypatch):
    """The issue's case: ``--resume R --steps N``, SIGTERM, then the printed hint (no
    ``--steps``) goes on to N."""
    run_dir = copy_of(finished, tmp_path)
    stop_at(monkeypatch, 600)
    rc, _, err = run_cli(["train", "--resume", str(run_dir), "--steps", "800"])
    assert rc == 143 and "continue the training from step 400" in err, err
    monkeypatch.undo()
    rc, _, err = run_hint(err)
    assert rc == 0, err
    assert timesteps(run_dir) == 800
    assert "steps = 800" in (run_dir / "config.toml").read_text()


def test_a_run_stopped_before_its_first_checkpoint_goes_on(tmp_path, monkeypatch, flags):
    run_dir = tmp_path / "r"
    stop_at(monkeypatch, 200)
    rc, _, err = run_cli(["train", "--steps", "400", *flags, "--run-dir", str(run_dir)])
    assert rc == 143 and "before the first checkpoint" in err, err
    monkeypatch.undo()
    rc, _, err = run_hint(err)
    assert rc == 0, err
    assert timesteps(run_dir) == 400
    history = json.loads((run_dir / "run.json").read_text())
    assert history["command"][:2] == ["fdm-explorer", "train"]  # the first command kept
    assert [r["from_step"] for r in history["resumes"]] == [0]


@pytest.mark.parametrize(
    ("name", "damage", "needle"),
    [
        ("run.json", lambda t: t[: len(t) // 2], "run.json"),
        ("config.toml", lambda t: t + "\n= not toml\n", "config.toml"),
        ("episodes.jsonl", lambda t: t[: len(t) - 20], "episodes.jsonl"),
    ],
)
def test_a_damaged_run_file_is_refused_and_kept(finished, tmp_path, name, damage, needle):
    run_dir = copy_of(finished, tmp_path)
    path = run_dir / name
    assert path.stat().st_size > 40
    path.write_text(damage(path.read_text()))
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file() and p.name != ".lock"}
    rc, _, err = run_cli(["train", "--resume", str(run_dir), "--steps", "800"])
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err and "--config" not in err, err
    after = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before  # nothing replaced, nothing written


def test_plot_into_a_folder_that_cannot_be_made_is_bad_input(finished, tmp_path):
    """``plot --out-dir`` that cannot be written: exit 2 (as ``train`` and ``sweep``),
    before anything flies."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, out, err = run_cli(["plot", str(finished), "--out-dir", str(blocker / "figs")])
    assert rc == 2 and out == "" and "--out-dir" in err, err
    assert len(err.strip().splitlines()) == 1
