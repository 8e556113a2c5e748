"""A sweep survives its failures (local Ray of 2 CPUs, no dashboard): a trial's worker
process killed (SIGKILL) mid-training is retried and resumes from its last checkpoint; a
trial that raises bad input is recorded with its error and marked failed, not retried,
while the others finish; Ctrl-C and SIGTERM stop the sweep with the command that
continues it, and that command finishes it; a second sweep on a folder in use is refused
naming the first; a trial asking for more CPUs than a cluster has is refused before any
runs."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")
pytest.importorskip("rliable")
pytest.importorskip("stable_baselines3")

from cli_runner import run_cli  # noqa: E402
from ray_head import ENV, ray_head  # noqa: E402

SWEEP = """\
name = "faults"
[axes]
seed = [0, 1]
init_model = ["", "{bad}"]
[train]
level = 1
n_envs = 4
net_arch = [16, 16]
batch_size = 32
learning_starts = 200
buffer_size = 4000
log_every = 200
eval_every = 1000
eval_episodes = 2
checkpoint_every = 200
[budget]
steps = {steps}
[test]
episodes = 4
"""


def lines(path: Path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_text().splitlines()] if path.is_file() else []


def kill_after_checkpoint(out: Path, tid: str, killed: dict, timeout: float = 240.0) -> None:
    """SIGKILL the worker process of trial ``tid`` (the pid its attempt recorded) once the
    trial has a checkpoint and is still training."""
    rd, rec = out / "trials" / tid, out / "records" / f"{tid}.attempts.jsonl"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        starts = [a for a in lines(rec) if "pid" in a]
        if (
            starts
            and (rd / "checkpoints" / "latest").exists()
            and not (out / "records" / f"{tid}.json").exists()
        ):
            os.kill(starts[-1]["pid"], signal.SIGKILL)
            killed["pid"] = starts[-1]["pid"]
            return
        time.sleep(0.05)


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_resumes_and_a_failing_trial_is_recorded(
    tmp_path, monkeypatch
):
    """A bad init_model is refused before Ray starts (test_sweep_guard.py); here the
    driver's checks are skipped, so that it fails at run time: a ValueError, recorded and
    not retried (no retry changes bad input), while the killed worker is retried."""
    monkeypatch.setattr("fdm_explorer.sweeps.checks.check_config", lambda cfg: None)
    (tmp_path / "bad.zip").write_text("not a model")
    sweep = tmp_path / "faults.toml"
    sweep.write_text(SWEEP.format(bad=tmp_path / "bad.zip", steps=2400))
    out = tmp_path / "out"
    killed: dict = {}
    victim = "init_model=none-seed0"
    watcher = threading.Thread(target=kill_after_checkpoint, args=(out, victim, killed))
    watcher.start()
    rc, stdout, stderr = run_cli(
        [
            "sweep",
            str(sweep),
            "--out-dir",
            str(out),
            "--cpus",
            "2",
            "--no-dashboard",
            "--no-progress",
            "--retries",
            "1",
        ]
    )
    watcher.join()
    assert "pid" in killed, "the trial finished before it could be killed"
    assert rc == 1, stderr  # two trials failed
    with (out / "results.csv").open(newline="") as fh:
        rows = {r["trial"]: r for r in csv.DictReader(fh)}
    good = rows[victim]
    assert good["status"] == "ok" and good["attempts"] == "2" and good["retries"] == "1"
    assert int(good["resumed_from_step"]) >= 200 and good["timesteps"] == "2400"
    starts = [a for a in lines(out / "records" / f"{victim}.attempts.jsonl")]
    assert [a.get("found") for a in starts if "pid" in a] == ["new", "resume"]
    assert starts[0]["pid"] == killed["pid"] != starts[-1]["pid"]
    assert any("error" in a and "Worker" in a["error"] for a in starts), starts
    run = json.loads((out / "trials" / victim / "run.json").read_text())
    assert run["resumes"][0]["from_step"] == int(good["resumed_from_step"])
    other = rows["init_model=none-seed1"]
    assert other["status"] == "ok" and other["attempts"] == "1"
    bads = [r for r in rows.values() if r["init_model"]]
    assert len(bads) == 2
    for bad in bads:
        assert bad["status"] == "failed" and bad["attempts"] == "1" and bad["retries"] == "0"
        assert "bad.zip" in bad["error"] and "\n" not in bad["error"]
    assert stderr.count("(a validation error: not retried)") == 2, stderr
    assert "2 failed" in stdout and (out / "report.md").is_file()
    assert "failed:" in (out / "report.md").read_text()


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_prints_the_command_that_continues(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        SWEEP.replace('init_model = ["", "{bad}"]\n', "").format(steps=1200)
        + 'on = [{name = "own", target = "random"}, {name = "weave", '
        'target = "weave"}]\n'
    )
    out = tmp_path / "out"
    args = [
        "sweep",
        str(sweep),
        "--out-dir",
        str(out),
        "--cpus",
        "2",
        "--no-dashboard",
        "--no-progress",
    ]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    # (preexec: Ctrl-C as a terminal gives it; a suite run as a background job of a
    # non-interactive shell starts its children with SIGINT ignored, and the sweep then
    # never sees the Ctrl-C and finishes: seen in a fresh-clone CI run)
    proc = subprocess.Popen(
        [sys.executable, "-m", "fdm_explorer.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        end = time.monotonic() + 240
        while (
            time.monotonic() < end
            and not (out / "trials" / "seed0" / "checkpoints" / "latest").exists()
        ):
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("fdm-explorer: interrupted:") and "continue with: " in last
    command = last.split("continue with: ", 1)[1]
    assert command.startswith("fdm-explorer sweep ") and f"--out-dir {out}" in command
    rc, stdout, stderr = run_cli(command.split()[1:] + ["--no-dashboard", "--no-progress"])
    assert rc == 0, stderr
    with (out / "results.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    # each trial flew both test tasks ([test] on), one row each
    assert [(r["trial"], r["test"], r["status"]) for r in rows] == [
        ("seed0", "own", "ok"),
        ("seed0", "weave", "ok"),
        ("seed1", "own", "ok"),
        ("seed1", "weave", "ok"),
    ]
    assert [r["task"] for r in rows] == ["on own", "on weave"] * 2
    assert any(r["resumed_from_step"] for r in rows)  # continued from a checkpoint
    report = (out / "report.md").read_text()
    assert "| sac | on weave | 2 |" in report and "| sac | all | 4 |" in report


@pytest.mark.slow
def test_a_ray_client_address_runs_the_sweep_through_the_client_server(tmp_path):
    """``--address ray://HOST:PORT`` (Ray Client, e.g. from outside a cluster): the trials
    run on the cluster behind the client server, the results and report come back here."""
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.replace('init_model = ["", "{bad}"]\n', "").format(steps=200))
    out = tmp_path / "out"
    with ray_head(client=True) as head:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "fdm_explorer.cli",
                "sweep",
                str(sweep),
                "--out-dir",
                str(out),
                "--no-progress",
                "--address",
                head.address,
            ],
            env=ENV,
            capture_output=True,
            text=True,
            timeout=400,
        )
        assert proc.returncode == 0, proc.stderr
        assert "2 trained or evaluated now" in proc.stdout
        rows = list(csv.DictReader((out / "results.csv").open()))
        assert sorted(r["seed"] for r in rows) == ["0", "1"]
        assert all(r["status"] == "ok" and r["host"] for r in rows), rows
        assert "INFO" not in proc.stderr, proc.stderr  # no Ray Client chatter on stderr
        assert (out / "report.md").is_file()
        assert head.process.poll() is None  # the cluster is still up


@pytest.mark.slow
def test_address_joins_a_running_cluster_and_leaves_it_running(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.replace('init_model = ["", "{bad}"]\n', "").format(steps=200))
    with ray_head() as head:
        out = tmp_path / "out"
        args = ["sweep", str(sweep), "--out-dir", str(out), "--no-progress"]
        rc, _, err = run_cli([*args, "--address", head.address, "--cpus", "2"])
        assert rc == 2 and "--cpus sizes a local Ray" in err
        rc, stdout, err = run_cli([*args, "--address", head.address])
        assert rc == 0, err
        assert "2 trained or evaluated now" in stdout
        assert head.process.poll() is None  # the cluster is still up: the sweep only joined it
        import ray

        ray.init(address=head.address, log_to_driver=False)  # and still answers
        assert ray.cluster_resources().get("CPU") == 2
        ray.shutdown()


@pytest.mark.slow
def test_reproduce_on_a_cluster_survives_a_killed_worker(tmp_path):
    """``reproduce --address``: the runs are Ray tasks; the worker of one is SIGKILLed
    after its first checkpoint, the run is retried, resumes, and the report is complete."""
    (tmp_path / "short.toml").write_text('name = "short"\n[episode]\nduration_s = 20.0\n')
    out = tmp_path / "rep"
    run_dir = out / "level1" / "seed0"
    killed: dict = {}

    def kill() -> None:
        end = time.monotonic() + 240
        while time.monotonic() < end and "pid" not in killed:
            lock = run_dir / ".lock"
            if (run_dir / "checkpoints" / "latest").exists() and lock.is_file():
                words = lock.read_text().split()  # "pid N since ...": the training process
                if len(words) > 1 and not (run_dir / "final_model.zip").exists():
                    os.kill(int(words[1]), signal.SIGKILL)
                    killed["pid"] = int(words[1])
            time.sleep(0.05)

    with ray_head() as head:
        watcher = threading.Thread(target=kill)
        watcher.start()
        rc, stdout, err = run_cli(
            [
                "reproduce",
                "--levels",
                "1",
                "--seeds",
                "2",
                "--steps",
                "2400",
                "--episodes",
                "4",
                "--out-dir",
                str(out),
                "--address",
                head.address,
                "--no-progress",
                "--hyperparams",
                f"scenario={tmp_path / 'short.toml'}",
                "n_envs=4",
                "net_arch=[16,16]",
                "batch_size=32",
                "learning_starts=200",
                "buffer_size=4000",
                "log_every=200",
                "eval_every=1200",
                "eval_episodes=2",
                "checkpoint_every=200",
            ]
        )
        watcher.join()
    assert "pid" in killed, "the run finished before it could be killed"
    assert rc == 0, err
    assert "level 1 seed 0: attempt 1 failed (WorkerCrashedError" in err and "retrying" in err
    results = json.loads((out / "results.json").read_text())
    assert results["complete"] and [r["timesteps"] for r in results["levels"][0]["runs"]] == [
        2400,
        2400,
    ]
    run = json.loads((run_dir / "run.json").read_text())
    assert run["resumes"][0]["from_step"] >= 200
    assert "level 1" in (out / "report.md").read_text()


@pytest.mark.slow
def test_sigterm_stops_like_ctrl_c_and_a_second_sweep_is_refused_meanwhile(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.replace('init_model = ["", "{bad}"]\n', "").format(steps=1200))
    out = tmp_path / "out"
    args = [
        "sweep",
        str(sweep),
        "--out-dir",
        str(out),
        "--cpus",
        "2",
        "--no-dashboard",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "fdm_explorer.cli", *args],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 240
        while (
            time.monotonic() < end
            and not (out / "trials" / "seed0" / "checkpoints" / "latest").exists()
        ):
            time.sleep(0.05)
        rc, _, err = run_cli(args)  # the same sweep again while the first runs
        assert rc == 2 and err.count("\n") == 1, err
        assert f"is in use by another sweep (fdm-explorer sweep, pid {proc.pid} on " in err
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("fdm-explorer: terminated (SIGTERM):") and "continue with: " in last
    assert "Traceback" not in err, err
    command = last.split("continue with: ", 1)[1]
    rc, stdout, stderr = run_cli(command.split()[1:] + ["--no-dashboard", "--no-progress"])
    assert rc == 0, stderr
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [(r["trial"], r["status"]) for r in rows] == [("seed0", "ok"), ("seed1", "ok")]
    assert any(r["resumed_from_step"] for r in rows)


@pytest.mark.slow
def test_a_trial_asking_more_cpus_than_the_cluster_is_refused_before_any_runs(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        SWEEP.replace('init_model = ["", "{bad}"]\n', "").format(steps=200)
        + "[resources]\ncpus = 3\n"
    )
    out = tmp_path / "out"
    with ray_head() as head:
        t0 = time.monotonic()
        rc, _, err = run_cli(
            ["sweep", str(sweep), "--out-dir", str(out), "--no-progress", "--address", head.address]
        )
        waited = time.monotonic() - t0
        assert head.process.poll() is None
    assert rc == 2 and err.count("\n") == 1, err
    assert (
        f"ask for 3 CPUs each ([resources] cpus, or a linked axis value's cpus), more "
        f"than the cluster at {head.address}'s 2" in err
    )
    assert not out.exists(), waited
