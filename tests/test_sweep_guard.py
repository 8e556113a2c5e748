"""``sweep`` and ``report`` never destroy what they were given and never wait without
saying why (issue 30), without starting Ray (``init_ray`` is replaced by one that fails
the test): the sweep folder's lock, trial folders emptied only under their lock,
``results.csv`` checked against the plan before a report is written, finished trials
whose files are gone or damaged run again, CPUs asked for checked against the Ray's,
``--address`` parsed and reached before anything is written, every trial's
configuration checked before Ray starts and a validation error never retried, and a
SIGTERM handler that survives ``ray.init``."""

from __future__ import annotations

import signal
import socket
from pathlib import Path

import pytest
from cli_runner import run_cli  # noqa: E402
from test_sweep import GOOD, parse  # noqa: E402

from fdm_explorer.sweeps import execute, grid
from fdm_explorer.sweeps import trial as tr


@pytest.fixture
def no_ray(monkeypatch):
    """Starting or joining Ray fails the test."""

    def refuse(*args, **kwargs):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(execute, "init_ray", refuse)


def sweep_file(tmp_path: Path, text: str = GOOD) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def one_line(err: str) -> str:
    assert err.count("\n") == 1, err
    return err


# ------------------------------------------------------------------ 3: the folder's lock


def test_a_second_sweep_on_a_locked_folder_is_exit_2_naming_the_holder(tmp_path, no_ray):
    from fdm_explorer.sweeps.folder import SweepLock

    out = tmp_path / "o"
    lock = SweepLock(out)  # another sweep (this process: a second open file's flock)
    try:
        rc, stdout, err = run_cli(["sweep", str(sweep_file(tmp_path)), "--out-dir", str(out)])
    finally:
        lock.release()
    assert rc == 2 and stdout == ""
    assert "is in use by another sweep (fdm-explorer sweep, pid " in one_line(err)
    assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing written


def test_a_refused_sweep_leaves_no_folder_and_a_free_lock(tmp_path, no_ray):
    """Refused after its lock was taken (here: a folder of another sweep, and Ray's CPUs):
    what the lock made is removed, an existing folder is as it was."""
    from fdm_explorer.sweeps.folder import SweepLock
    from fdm_explorer.sweeps.table import prepare_out

    out = tmp_path / "new" / "o"
    big = GOOD.replace("[test]", "[resources]\ncpus = 64\n[test]")
    rc, _, err = run_cli(
        ["sweep", str(sweep_file(tmp_path, big)), "--out-dir", str(out), "--cpus", "2"]
    )
    assert rc == 2 and not (tmp_path / "new").exists(), err
    prepare_out(out, parse(GOOD), {})
    before = sorted(p.name for p in out.iterdir())
    other = GOOD.replace("episodes = 8", "episodes = 9")
    rc, _, err = run_cli(["sweep", str(sweep_file(tmp_path, other)), "--out-dir", str(out)])
    assert rc == 2 and "[test] episodes: 8 before, 9 now" in one_line(err)
    assert sorted(p.name for p in out.iterdir()) == before
    SweepLock(out).release()  # free again


def test_a_trial_folder_is_emptied_only_holding_its_lock(tmp_path):
    from fdm_explorer.learning.train import lock_run_dir

    rd = tmp_path / "trials" / "level1-seed0"
    (rd / "tb").mkdir(parents=True)
    (rd / "episodes.jsonl").write_text("{}\n")
    held = lock_run_dir(rd)  # a training in it
    try:
        with pytest.raises(ValueError, match="is in use by another training"):
            tr.clear_run_dir(rd)
        assert (rd / "episodes.jsonl").is_file() and (rd / "tb").is_dir()
    finally:
        held.close()
    tr.clear_run_dir(rd)
    assert [p.name for p in rd.iterdir()] == [".lock"]


# ------------------------------------------------------------------ 4: report's checks


def finished_folder(out: Path) -> None:
    """A sweep folder of GOOD with every task finished (records written by hand)."""
    from fdm_explorer.files import write_json
    from fdm_explorer.sweeps.table import prepare_out, write_table

    s = parse(GOOD)
    prepare_out(out, s, {})
    (out / "records").mkdir()
    for i, spec in enumerate(grid.specs(s)):
        track = 0.2 + 0.1 * i
        row = {
            **tr.base_row(spec, spec.get("policy", "sac"), spec["tests"][0]),
            "status": "ok",
            "attempts": 1,
            "host": "h",
            "wall_s": 1.0,
            "tracking_success_rate": track,
            "capture_rate": track / 2,
            "mar": -track,
        }
        write_json(
            tr.record_path(out, spec["id"]), {"status": "ok", "trial": spec["id"], "rows": [row]}
        )
    write_table(out, s)


def _drop_column(text: str, name: str) -> str:
    lines = [ln.split(",") for ln in text.splitlines()]
    k = lines[0].index(name)
    return "\n".join(",".join(c for j, c in enumerate(ln) if j != k) for ln in lines) + "\n"


def _set_cell(text: str, row: int, name: str, value: str) -> str:
    lines = [ln.split(",") for ln in text.splitlines()]
    lines[row][lines[0].index(name)] = value
    return "\n".join(",".join(ln) for ln in lines) + "\n"


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda t: "", r"results.csv is empty \(no header row\)"),
        (lambda t: t.splitlines()[0] + "\n", r"results.csv has no row for trial 'level1-seed0'"),
        (
            lambda t: _drop_column(t, "tracking_success_rate"),
            r"results.csv: header row: column 'tracking_success_rate' is missing",
        ),
        (
            lambda t: t + t.splitlines()[-1] + "\n",
            r"results.csv: row 7 \(line 8\): trial 'baseline-pursuit-speed-level2' appears again "
            r"\(row 6\)",
        ),
        (
            lambda t: t[: len(t) - len(t.splitlines()[-1]) // 2 - 1],
            r"results.csv: row 6 \(line 7\) has \d+ of \d+ columns \(a truncated or damaged file\)",
        ),
        (
            lambda t: _set_cell(t, 2, "mar", "abc"),
            r"row 2 \(line 3\), column 'mar': 'abc' is not a "
            "number",
        ),
        (
            lambda t: _set_cell(t, 3, "capture_rate", "inf"),
            r"row 3 \(line 4\), column 'capture_rate': inf is not finite",
        ),
        (
            lambda t: _set_cell(t, 1, "method", "sac (lr=1)"),
            r"row 1 \(line 2\), column 'method': 'sac \(lr=1\)', the plan's 'sac'",
        ),
        (lambda t: _set_cell(t, 2, "status", "done"), r"row 2 \(line 3\), column 'status': 'done'"),
    ],
)
def test_report_refuses_a_damaged_results_csv_naming_file_row_column(tmp_path, damage, message):
    pytest.importorskip("rliable")
    finished_folder(tmp_path)
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 0, err
    report = (tmp_path / "report.md").read_bytes()
    figures = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.png")}
    results = tmp_path / "results.csv"
    results.write_text(damage(results.read_text()))
    rc, stdout, err = run_cli(["report", str(tmp_path)])
    assert rc == 2 and stdout == "", err
    assert str(results) in one_line(err)
    assert __import__("re").search(message, err), err
    assert "the report is left as it was" in err
    assert (tmp_path / "report.md").read_bytes() == report
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.png")} == figures


def test_report_refuses_a_cell_that_is_not_utf8(tmp_path):
    pytest.importorskip("rliable")
    finished_folder(tmp_path)
    results = tmp_path / "results.csv"
    data = results.read_bytes().replace(b",h,", b",h\xff\xfe,", 1)
    results.write_bytes(data)
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 2 and "results.csv: row 1 (line 2), column 'host': not UTF-8" in one_line(err)
    assert not (tmp_path / "report.md").exists()


def test_a_missing_metric_is_reported_as_missing_not_refused(tmp_path):
    """An empty cell marks a metric missing: the report is written, the run left out."""
    pytest.importorskip("rliable")
    finished_folder(tmp_path)
    results = tmp_path / "results.csv"
    results.write_text(_set_cell(results.read_text(), 1, "mar", ""))
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 0, err
    assert "| sac | level 1 | 1 |" in (tmp_path / "report.md").read_text()  # MAR: one seed


# ------------------------------------------------------------------ 5: damaged trials


def trained_folder(out: Path) -> tuple[Path, dict]:
    """GOOD's folder with trial level1-seed0 finished: its run directory's files (by hand)
    and a record with their sha256, as a worker writes it."""
    from fdm_explorer.sweeps.table import prepare_out

    s = parse(GOOD)
    prepare_out(out, s, {})
    spec = grid.specs(s)[0]
    rd = tr.run_dir(out, spec["id"])
    rd.mkdir(parents=True)
    (out / "records").mkdir()
    (rd / "best_model.zip").write_bytes(b"a model")
    (rd / "evaluations.json").write_text(
        '{"history": [{"timesteps": 200, "tracking_success_rate": 0.5}]}'
    )
    row = {
        **tr.base_row(spec, "sac", spec["tests"][0]),
        "status": "ok",
        "attempts": 1,
        "host": "h",
        "model": "best_model.zip",
        "tracking_success_rate": 0.5,
        "capture_rate": 0.25,
        "mar": -0.5,
    }
    rec = tr._record(out, spec["id"], [row], 1.0, rd)
    return rd, rec


@pytest.mark.parametrize(
    "damage, why",
    [
        (lambda rd: __import__("shutil").rmtree(rd), "best_model.zip is missing"),
        (lambda rd: (rd / "best_model.zip").write_bytes(b"a mode1"), "best_model.zip is damaged"),
        (lambda rd: (rd / "evaluations.json").write_text("garbage"), "evaluations.json is damaged"),
    ],
)
def test_a_rerun_runs_a_finished_trial_with_missing_or_damaged_files_again(
    tmp_path, monkeypatch, damage, why
):
    rd, rec = trained_folder(tmp_path)
    assert tr.damaged(tmp_path, rec) is None
    damage(rd)
    notes: list[str] = []
    ran: list[str] = []

    class FakeRay:
        def shutdown(self):
            pass

    monkeypatch.setattr(execute, "_connect", lambda todo, *a: FakeRay())
    monkeypatch.setattr(execute, "_drive", lambda ray, todo, *a: ran.extend(s["id"] for s in todo))
    s = parse(GOOD)
    execute.run_sweep(s, tmp_path, note=notes.append)
    assert ran == [x["id"] for x in grid.specs(s)]  # the damaged one, and the 5 not run yet
    assert len(notes) == 1 and notes[0].startswith("1 finished trial(s) run again")
    assert "level1-seed0 (" in notes[0] and why in notes[0]
    assert tr.finished(tmp_path, "level1-seed0") is None  # its record gone: it runs again
    assert not rd.exists()
    if "missing" not in why:  # set aside, not deleted
        assert (tmp_path / "set-aside" / "level1-seed0.1" / "best_model.zip").is_file()


def test_report_says_which_learning_curves_it_leaves_out(tmp_path):
    pytest.importorskip("rliable")
    rd, _ = trained_folder(tmp_path)
    from fdm_explorer.sweeps.table import write_table

    write_table(tmp_path, parse(GOOD))
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 0 and err == "", err
    (rd / "evaluations.json").write_text("garbage")
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 0
    assert (
        "warning: report: learning curves leave out 1 finished trial(s): level1-seed0 ("
        in one_line(err)
        and "evaluations.json is damaged" in err
    )
    assert (
        "learning curves leave out 1 finished trial(s): level1-seed0"
        in (tmp_path / "report.md").read_text()
    )


# ------------------------------------------------------------------ 7: CPUs


def test_a_trial_asking_more_cpus_than_the_local_ray_is_refused_before_it(tmp_path, no_ray):
    text = GOOD.replace("[test]", "[resources]\ncpus = 3\n[test]")
    out = tmp_path / "o"
    rc, _, err = run_cli(
        ["sweep", str(sweep_file(tmp_path, text)), "--out-dir", str(out), "--cpus", "2"]
    )
    assert rc == 2 and not out.exists()
    assert (
        "4 task(s) (level1-seed0, level1-seed1, level2-seed0 and 1 more) ask for 3 CPUs each"
        in one_line(err)
        and "more than the local Ray (--cpus)'s 2" in err
    )


def test_on_a_cluster_that_may_grow_waiting_trials_are_said_once(tmp_path, monkeypatch):
    from fdm_explorer.sweeps import cluster

    monkeypatch.setenv("HOME", str(tmp_path))
    assert not cluster.may_grow()
    (tmp_path / "ray_bootstrap_config.yaml").write_text("cluster_name: x\n")
    assert cluster.may_grow()
    specs = grid.specs(parse(GOOD.replace("[test]", "[resources]\ncpus = 8\n[test]")))
    said: list[str] = []
    cluster.check_cpus(specs, 4, "the cluster at h:1", said.append, grows=True)
    assert said == [
        "4 task(s) (level1-seed0, level1-seed1, level2-seed0 and 1 more) ask for "
        "up to 8 CPUs each, more than the cluster at h:1's 4 now: they wait until "
        "the cluster grows (its autoscaler)"
    ]
    with pytest.raises(ValueError, match="they would wait forever"):
        cluster.check_cpus(specs, 4, "the cluster at h:1", said.append, grows=False)
    cluster.check_cpus(specs, 8, "the cluster at h:1", said.append, grows=False)
    assert len(said) == 1


# ------------------------------------------------------------------ 8: --address


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again: connections are refused


@pytest.mark.parametrize(
    "address, message",
    [
        ("not an address", "'not an address' is no Ray address"),
        ("127.0.0.1:99999", "is no Ray address"),
        ("127.0.0.1", "is no Ray address"),
        (
            "127.0.0.1:{port}",
            "--address 127.0.0.1:{port}: cannot reach a Ray cluster at "
            "127.0.0.1:{port} within 10 s",
        ),
        ("ray://127.0.0.1:{port}", "--address ray://127.0.0.1:{port}: cannot reach"),
    ],
)
def test_a_bad_address_is_one_line_exit_2_and_nothing_written(tmp_path, no_ray, address, message):
    port = closed_port()
    out = tmp_path / "o"
    rc, stdout, err = run_cli(
        [
            "sweep",
            str(sweep_file(tmp_path)),
            "--out-dir",
            str(out),
            "--address",
            address.format(port=port),
        ]
    )
    assert rc == 2 and stdout == "" and message.format(port=port) in one_line(err)
    assert not out.exists()


def test_reach_waits_at_most_its_stated_timeout(monkeypatch):
    from fdm_explorer.sweeps import cluster

    assert cluster.CONNECT_TIMEOUT_S <= 15
    asked = {}

    def silent(target, timeout):
        asked["timeout"] = timeout
        raise TimeoutError

    monkeypatch.setattr(cluster.socket, "create_connection", silent)
    with pytest.raises(ValueError, match=r"within 10 s \(no answer\); nothing was written"):
        cluster.reach("10.0.0.1:6379")
    assert asked["timeout"] == cluster.CONNECT_TIMEOUT_S
    assert "must answer within 10 s" in " ".join(run_cli(["sweep", "--help"])[1].split())


# ------------------------------------------------------------------ 9: SIGTERM and ray.init


def test_init_ray_keeps_the_sweeps_sigterm_handler():
    """ray.init installs its own SIGTERM handler (sys.exit): the sweep's comes back."""

    def ours(signum, frame):
        pass

    class FakeRay:
        def init(self, **kwargs):
            signal.signal(signal.SIGTERM, lambda s, f: None)  # as ray.init does

        def cluster_resources(self):
            return {"CPU": 2.0}

    old = signal.signal(signal.SIGTERM, ours)
    try:
        assert execute.init_ray(FakeRay(), None, 2, False) == (True, 2)
        assert signal.getsignal(signal.SIGTERM) is ours
    finally:
        signal.signal(signal.SIGTERM, old)


def test_a_local_sweep_starts_its_own_ray_beside_others(monkeypatch):
    """No ``--address``: a Ray of its own, even where ``RAY_ADDRESS`` names another (as
    Ray resolves the address ``ray.init`` is given; ``None`` there means start one)."""
    from ray._private.services import canonicalize_bootstrap_address

    joined = []

    class FakeRay:
        def init(self, **kwargs):
            joined.append(canonicalize_bootstrap_address(kwargs.get("address")))

        def cluster_resources(self):
            return {"CPU": 2.0}

    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:6379")
    assert execute.init_ray(FakeRay(), None, 2, False) == (True, 2)
    assert joined == [None]


# ------------------------------------------------------------------ 10: checked before Ray


@pytest.mark.parametrize(
    "axis, message",
    [
        ('init_model = ["/nonexistent.zip"]', "model file '/nonexistent.zip' does not exist"),
        ("cycle_s = [0.4001]", "does not divide the agent step tau = 0.4001 s"),
    ],
)
def test_a_value_train_refuses_is_exit_2_before_ray_and_before_writing(
    tmp_path, no_ray, axis, message
):
    text = GOOD.replace("level = [1, 2]", f"level = [1]\n{axis}")
    if "cycle_s" in axis:
        text = text.replace(
            "n_envs = 4",
            'n_envs = 4\ndynamics = "jsbsim"\nscenario = "explorer-f16"\naircraft = "f16"',
        )
    out = tmp_path / "o"
    rc, _, err = run_cli(["sweep", str(sweep_file(tmp_path, text)), "--out-dir", str(out)])
    assert rc == 2 and not out.exists(), err
    assert f"sweep file {tmp_path / 's.toml'}: trial level1-" in one_line(err)
    assert message in err


class RayTaskError(Exception):
    """Ray's wrapper of a task's exception (its ``cause``)."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.cause = cause


@pytest.mark.parametrize(
    "cause, retried", [(ValueError("bad input"), False), (RuntimeError("flaky"), True)]
)
def test_a_validation_error_is_not_retried(tmp_path, cause, retried):
    """Through the one driver (an in-process stand-in for Ray): a trial's ValueError is
    final on its first attempt, another error is retried."""
    from test_sweep_driver import FakeRay

    spec = grid.specs(parse(GOOD))[0]
    tally = execute.Tally(total=1)
    lines: list[str | None] = []

    def trial(spec: dict, out: str) -> dict:
        raise cause

    ray = FakeRay(wrap=RayTaskError)
    execute.drive(
        ray,
        trial,
        {spec["id"]: (spec, str(tmp_path))},
        retries=2,
        done=lambda k, r: None,
        failed=lambda k, exc, n, final: execute._failure_line(spec, exc, n, final, tmp_path, tally),
        view=lambda n, line: lines.append(line),
    )
    assert len(ray.calls) == (3 if retried else 1) and tally.failed == 1
    assert tally.retried == (2 if retried else 0)
    if not retried:
        assert lines[-1].endswith(
            "failed after 1 attempt(s): ValueError: bad input (a validation error: not retried)"
        )
        assert tr.attempts(tmp_path, spec["id"])[-1]["error"] == "ValueError: bad input"
    else:
        assert f"{spec['id']}: attempt 1 failed (RuntimeError: flaky); retrying" in lines
        assert lines[-1].endswith("failed after 3 attempt(s): RuntimeError: flaky")


def test_a_slow_join_is_said_once_it_takes_longer_than_the_stated_timeout(tmp_path, monkeypatch):
    """An address that answers TCP but is no Ray GCS keeps ``ray.init`` waiting (over
    100 s seen with Ray 2.61): past the stated timeout one line says so."""
    import time

    from fdm_explorer.sweeps import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 0.05)
    monkeypatch.setattr(execute, "reach", lambda address: address)
    monkeypatch.setattr(execute, "init_ray", lambda *a: time.sleep(0.5) or (False, 2))
    monkeypatch.setattr(execute, "require", lambda module: None)
    said: list[str] = []
    specs = grid.specs(parse(GOOD))
    execute._connect(specs, "127.0.0.1:6379", None, False, execute.Tally(total=6), said.append)
    assert said == [
        "still joining the Ray cluster at 127.0.0.1:6379 after 0.05 s (it "
        "answered, but is it a Ray cluster's GCS port? Ray itself waits minutes; "
        "Ctrl-C stops it)"
    ]
    said.clear()
    monkeypatch.setattr(execute, "init_ray", lambda *a: (False, 2))
    execute._connect(specs, "127.0.0.1:6379", None, False, execute.Tally(total=6), said.append)
    time.sleep(0.2)
    assert said == []  # joined in time: nothing said
