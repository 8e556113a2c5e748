"""The ``fdm-explorer`` command line: outputs, one meaning per flag, help text, and bad
input of every kind ending in one line on stderr (through the real console script too)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jsbsim
import pytest

import fdm_explorer
from fdm_explorer import cli
from fdm_explorer.cli import main
from fdm_explorer.envs.parallel import WorkerError
from fdm_explorer.policies.baselines import BASELINES

ROOT = Path(__file__).resolve().parents[1]
JSON_KEYS = (
    "capture_rate",
    "tracking_success_rate",
    "hold_ratio",
    "mean_distance_m",
    "mar",
    "bha_mean",
    "episodes",
)
COMMANDS = (
    "demo",
    "evaluate",
    "baselines",
    "compare-dynamics",
    "replay",
    "plot",
    "train",
    "reproduce",
    "transfer",
    "sweep",
    "report",
)
SHORT = 'name = "short"\n[episode]\nduration_s = 8.0\n'  # 20 steps at level 3


def short_scenario(tmp_path: Path, text: str = SHORT) -> str:
    path = tmp_path / "short.toml"
    path.write_text(text)
    return str(path)


# ------------------------------------------------------------------ outputs


def test_evaluate_json(capsys):
    """``evaluate --json`` prints exactly one JSON object with the reported figures and
    what was flown (scenario, map rule)."""
    assert main(["evaluate", "--policy", "pursuit", "--episodes", "20", "--json"]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    s = json.loads(out)
    assert isinstance(s, dict) and all(k in s for k in JSON_KEYS)
    assert s["episodes"] == 20 and s["policy"] == "pursuit" and s["level"] == 3
    assert (s["scenario"], s["boundary"], s["dynamics"]) == ("explorer", "clip", "kinematic")
    assert 0.0 <= s["capture_rate"] <= 1.0 and 0.0 <= s["bha_mean"] <= 1.0


def test_evaluate_json_follows_arguments(capsys):
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "random",
                "--episodes",
                "3",
                "--level",
                "1",
                "--target",
                "weave",
                "--seed",
                "9",
                "--boundary",
                "terminate",
                "--json",
            ]
        )
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert (s["episodes"], s["level"], s["tau_s"], s["target"], s["seed"], s["boundary"]) == (
        3,
        1,
        1.0,
        "weave",
        9,
        "terminate",
    )


def test_options_left_out_are_the_scenarios(tmp_path, capsys):
    """--level, --target and --boundary left out take the scenario file's values."""
    path = short_scenario(
        tmp_path, SHORT + 'level = 2\n[target]\nmodel = "straight"\n[map]\nboundary = "terminate"\n'
    )
    assert (
        main(["evaluate", "--policy", "pn", "--episodes", "2", "--scenario", path, "--json"]) == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert (s["scenario"], s["level"], s["tau_s"], s["target"], s["boundary"]) == (
        "short",
        2,
        0.8,
        "straight",
        "terminate",
    )


def test_jsbsim_records_the_rule_it_flies(tmp_path, capsys):
    """JSBSim flies 'terminate' when the scenario says 'clip', and the summary says so."""
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "pursuit",
                "--dynamics",
                "jsbsim",
                "--episodes",
                "1",
                "--scenario",
                short_scenario(tmp_path),
                "--json",
            ]
        )
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert (s["dynamics"], s["aircraft"], s["boundary"]) == ("jsbsim", "f16", "terminate")


def test_evaluate_workers_keep_the_json(tmp_path, capsys):
    """``--workers`` changes nothing but the ``workers`` key: the same figures, every key
    (nz_max_abs, terminations...) kept."""
    args = [
        "evaluate",
        "--dynamics",
        "jsbsim",
        "--episodes",
        "16",
        "--scenario",
        short_scenario(tmp_path),
        "--json",
    ]
    got = {}
    for w in ("1", "2"):
        assert main([*args, "--policy", "random", "--workers", w]) == 0
        got[w] = json.loads(capsys.readouterr().out)
    assert (got["1"].pop("workers"), got["2"].pop("workers")) == (1, 2)
    got["1"].pop("wall_s"), got["2"].pop("wall_s")
    assert got["1"] == got["2"] and "nz_max_abs" in got["1"] and "terminations" in got["1"]


@pytest.mark.slow
def test_evaluate_workers_load_the_model_by_path(tmp_path, capsys):
    """A trained agent reaches the workers by its path (each loads torch: seconds)."""
    args = [
        "evaluate",
        "--dynamics",
        "jsbsim",
        "--episodes",
        "16",
        "--scenario",
        short_scenario(tmp_path),
        "--json",
    ]
    model = ROOT / "data" / "agents" / "sac-kinematic-level3.zip"  # spaces fit both
    runs = []
    for w in ("1", "2"):
        assert main([*args, "--model", str(model), "--workers", w]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    assert [r["workers"] for r in runs] == [1, 2] and runs[0]["model"] == str(model)
    for key in ("mar", "mean_distance_m", "terminations", "nz_max_abs"):
        assert runs[0][key] == runs[1][key], key


def test_evaluate_table(capsys):
    assert main(["evaluate", "--policy", "pn", "--episodes", "2", "--level", "1"]) == 0
    out = capsys.readouterr().out
    assert "capture rate" in out and "MAR" in out and "pn" in out
    assert "map rule clip" in out and "scenario explorer" in out


def test_demo_writes_figure(tmp_path, capsys):
    """``demo`` writes its trajectory figure to the path it prints."""
    path = tmp_path / "figs" / "demo.png"
    assert main(["demo", "--episodes", "2", "--level", "1", "--figure", str(path)]) == 0
    out = capsys.readouterr().out
    printed = [
        line.split(":", 1)[1].strip()
        for line in out.splitlines()
        if line.startswith("trajectory figure:")
    ]
    assert printed == [str(path)]
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "capture rate" in out


def test_baselines_json(capsys):
    assert main(["baselines", "--episodes", "2", "--level", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [s["policy"] for s in out] == list(BASELINES)
    assert {s["boundary"] for s in out} == {"clip"}


def test_compare_honours_scenario_and_records_rules(tmp_path, capsys):
    """compare-dynamics flies the given scenario (8 s episodes here) and records, in the
    JSON it prints and writes, the scenario and the map rule of each back end."""
    out = tmp_path / "res" / "cmp.json"
    fig = tmp_path / "cmp.png"
    assert (
        main(
            [
                "compare-dynamics",
                "--policies",
                "pursuit",
                "--episodes",
                "1",
                "--scenario",
                short_scenario(tmp_path),
                "--json-out",
                str(out),
                "--figure",
                str(fig),
                "--json",
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    assert written["scenario"] == "short" and written["boundary"] == "terminate"
    assert {d: b["boundary"] for d, b in written["backends"].items()} == {
        "kinematic": "terminate",
        "jsbsim": "terminate",
    }
    for dyn in ("kinematic", "jsbsim"):
        assert written["policies"]["pursuit"][dyn]["mean_length_s"] <= 8.0
    assert "--scenario" in written["command"] and fig.stat().st_size > 10_000


def test_version(capsys):
    """--version prints the package version, which is pyproject's."""
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"fdm-explorer {fdm_explorer.__version__}"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["version"] == fdm_explorer.__version__


# ------------------------------------------------------------------ help text


def subparsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.choices and "demo" in a.choices)
    return parser, sub.choices


def test_help_is_for_humans(capsys):
    """No reStructuredText markup in any --help; every option says its default."""
    parser, subs = subparsers()
    assert set(subs) == set(COMMANDS)
    for p in (parser, *subs.values()):
        text = p.format_help()
        assert "``" not in text and ":mod:" not in text and ":class:" not in text, p.prog
        for action in p._actions:
            if action.option_strings and action.dest not in ("help", "version"):
                assert action.help and ("default" in action.help or action.required), (
                    p.prog,
                    action.option_strings,
                )


def test_one_meaning_per_flag():
    """A flag name takes the same kind of value in every subcommand (``--json`` is always a
    switch; files are ``--figure`` / ``--json-out``)."""
    _, subs = subparsers()
    kinds: dict[str, set[str]] = {}
    for p in subs.values():
        for action in p._actions:
            for name in action.option_strings:
                kind = "switch" if action.nargs == 0 else "value"
                kinds.setdefault(name, set()).add(kind)
    assert all(len(k) == 1 for k in kinds.values()), kinds
    assert kinds["--json"] == {"switch"} and kinds["--json-out"] == {"value"}
    assert "--out" not in kinds
    for name in ("demo", "evaluate", "baselines", "compare-dynamics"):
        opts = {o for a in subs[name]._actions for o in a.option_strings}
        assert {
            "--scenario",
            "--level",
            "--tau",
            "--target",
            "--boundary",
            "--aircraft",
            "--episodes",
            "--seed",
        } <= opts, name


# ------------------------------------------------------------------ bad input

#: (argv, words the one error line must contain). ``{tmp}`` is a writable folder.
BAD_INPUT = {
    "unknown choice": (["evaluate", "--policy", "greedy"], ["--policy", "greedy"]),
    "missing option": (["evaluate"], ["--policy"]),
    "unknown command": (["fly"], ["fly"]),
    "unknown option": (["demo", "--out", "x.png"], ["unrecognized", "--out"]),
    "level choice": (["evaluate", "--policy", "pursuit", "--level", "9"], ["--level", "9"]),
    "not an integer": (
        ["evaluate", "--policy", "pn", "--episodes", "many"],
        ["--episodes", "many"],
    ),
    "episodes 0": (
        ["evaluate", "--policy", "pursuit", "--episodes", "0"],
        ["--episodes", "[1, 100,000]"],
    ),
    "episodes negative": (["baselines", "--episodes", "-5"], ["--episodes", "-5"]),
    "episodes huge": (["demo", "--episodes", "100000000"], ["--episodes", "[1, 100,000]"]),
    "jsbsim work": (
        ["evaluate", "--policy", "pn", "--dynamics", "jsbsim", "--episodes", "5000"],
        ["--episodes 5000", "5,000,000 agent steps", "2,000,000"],
    ),
    "compare work": (
        ["compare-dynamics", "--episodes", "2000"],
        ["--episodes 2000", "compare-dynamics", "1,000,000"],
    ),
    "seed negative": (["evaluate", "--policy", "pn", "--seed", "-1"], ["--seed", "-1"]),
    "seed huge": (["evaluate", "--policy", "pn", "--seed", str(2**40)], ["--seed"]),
    "tau zero": (["evaluate", "--policy", "pn", "--tau", "0"], ["--tau", "> 0"]),
    "tau nan": (["demo", "--tau", "nan"], ["--tau", "nan"]),
    "tau tiny": (
        ["evaluate", "--policy", "pn", "--tau", "1e-7"],
        ["duration_s", "tau_s = 1e-07", "1,000,000"],
    ),
    "tau large": (["evaluate", "--policy", "pn", "--tau", "61"], ["tau_s", "[0, 60]"]),
    "tau vs map": (["evaluate", "--policy", "pn", "--tau", "30"], ["v_max_mps", "tau = 30"]),
    "unknown aircraft": (
        ["evaluate", "--policy", "pn", "--aircraft", "concorde"],
        ["concorde", "paper-ucav"],
    ),
    "unknown scenario": (
        ["evaluate", "--policy", "pn", "--scenario", "moon"],
        ["moon", "explorer"],
    ),
    "scenario file": (["demo", "--scenario", "{tmp}/none.toml"], ["not found", "none.toml"]),
    "jsbsim clip": (
        ["evaluate", "--policy", "pn", "--dynamics", "jsbsim", "--boundary", "clip"],
        ["boundary 'clip'", "jsbsim"],
    ),
    "compare clip": (["compare-dynamics", "--boundary", "clip"], ["boundary 'clip'", "jsbsim"]),
    "no jsbsim part": (
        ["compare-dynamics", "--aircraft", "paper-ucav"],
        ["paper-ucav", "[jsbsim]"],
    ),
    "fdm rate": (["demo", "--dynamics", "jsbsim", "--tau", "0.33"], ["FDM rate", "0.33"]),
    "markdown and json": (["baselines", "--markdown", "--json"], ["--json", "--markdown"]),
    "figure policy": (
        ["compare-dynamics", "--policies", "pn", "--figure-policy", "random"],
        ["--figure-policy random", "--policies"],
    ),
    "policies twice": (["compare-dynamics", "--policies", "pn", "pn"], ["--policies", "once"]),
    "figure is json": (
        ["compare-dynamics", "--figure", "{tmp}/a.png", "--json-out", "{tmp}/a.png"],
        ["--figure", "--json-out", "same file"],
    ),
    "figure directory": (["demo", "--figure", "{tmp}"], ["--figure", "is a directory"]),
    "figure format": (["demo", "--figure", "{tmp}/track.xyz"], ["--figure", ".png"]),
    "figure under a file": (
        ["demo", "--figure", "{tmp}/file.txt/track.png"],
        ["--figure", "file.txt is not a directory"],
    ),
    "figure not writable": (
        ["demo", "--figure", "/sys/fdm-explorer-test.png"],
        ["--figure", "cannot be written"],
    ),
    "second output bad": (
        ["compare-dynamics", "--figure", "{tmp}/new/fig.png", "--json-out", "/sys/fdm/x.json"],
        ["--json-out", "cannot be written"],
    ),
    "json-out directory": (
        ["compare-dynamics", "--json-out", "{tmp}"],
        ["--json-out", "is a directory"],
    ),
    "json-out not writable": (
        ["compare-dynamics", "--json-out", "/sys/fdm/x.json"],
        ["--json-out", "cannot be written"],
    ),
    "workers 0": (
        ["evaluate", "--policy", "pn", "--dynamics", "jsbsim", "--workers", "0"],
        ["--workers", "0", "[1, 256]"],
    ),
    "workers word": (["baselines", "--workers", "all"], ["--workers", "'all'"]),
    "workers compare": (["compare-dynamics", "--workers", "999"], ["--workers", "999"]),
    "train workers > n_envs": (
        [
            "train",
            "--dynamics",
            "jsbsim",
            "--n-envs",
            "4",
            "--workers",
            "5",
            "--run-dir",
            "{tmp}/run",
        ],
        ["workers = 5", "n_envs 4"],
    ),
    "train workers 0": (["train", "--workers", "0", "--run-dir", "{tmp}/run"], ["--workers", "0"]),
    "mavlink url": (["demo", "--mavlink", "udp:nohost"], ["--mavlink", "SCHEME:HOST:PORT"]),
    "mavlink scheme": (
        ["evaluate", "--policy", "pn", "--mavlink", "http:x:80"],
        ["--mavlink", "udpout"],
    ),
    "mavlink host": (
        ["demo", "--mavlink", "udpout:no-such-host.invalid:14550"],
        ["--mavlink", "no-such-host.invalid", "cannot be resolved"],
    ),
    "mavlink bind": (
        ["demo", "--mavlink", "udpin:192.0.2.1:14550"],
        ["--mavlink", "cannot open it"],
    ),
    "speed zero": (
        ["demo", "--mavlink", "udpout:127.0.0.1:9", "--speed", "0"],
        ["--speed", "'0'", "'max'"],
    ),
    "speed word": (
        ["evaluate", "--policy", "pn", "--acmi", "{tmp}/a.acmi", "--speed", "fast"],
        ["--speed", "'fast'"],
    ),
    "speed alone": (["evaluate", "--policy", "pn", "--speed", "2"], ["--speed", "--mavlink"]),
    "tlog alone": (["demo", "--tlog", "{tmp}/a.tlog"], ["--tlog", "--mavlink"]),
    "tlog directory": (
        ["demo", "--mavlink", "udpout:127.0.0.1:9", "--tlog", "{tmp}"],
        ["--tlog", "is a directory"],
    ),
    "acmi not writable": (["demo", "--acmi", "/sys/fdm/x.acmi"], ["--acmi", "cannot be written"]),
    "offboard alone": (["evaluate", "--offboard"], ["--offboard", "--mavlink"]),
    "offboard timeout alone": (
        ["demo", "--offboard-timeout", "2"],
        ["--offboard-timeout", "--offboard"],
    ),
    "offboard timeout nan": (
        ["demo", "--mavlink", "udpout:127.0.0.1:9", "--offboard", "--offboard-timeout", "nan"],
        ["--offboard-timeout", "nan"],
    ),
    "live workers": (
        ["evaluate", "--policy", "pn", "--mavlink", "udpout:127.0.0.1:9", "--workers", "2"],
        ["--workers 2", "live"],
    ),
    "replay nothing": (["replay", "{tmp}/file.txt"], ["replay needs", "--mavlink", "--acmi"]),
    "replay missing": (
        ["replay", "{tmp}/none.tlog", "--acmi", "{tmp}/a.acmi"],
        ["none.tlog", "not found"],
    ),
    "replay not tlog": (
        ["replay", "{tmp}/file.txt", "--acmi", "{tmp}/a.acmi"],
        ["file.txt", ".tlog"],
    ),
    "replay tlog alone": (
        ["replay", "{tmp}/file.txt", "--acmi", "{tmp}/a.acmi", "--tlog", "{tmp}/b.tlog"],
        ["--tlog", "--mavlink"],
    ),
    "live model missing": (
        ["evaluate", "--model", "{tmp}/none.zip", "--mavlink", "udpout:127.0.0.1:9"],
        ["none.zip"],
    ),
    "tlog missing folder": (
        [
            "evaluate",
            "--policy",
            "pn",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--tlog",
            "{tmp}/no/a.tlog",
        ],
        ["--tlog", "no folder", "/no'"],
    ),
    "acmi missing folder": (["demo", "--acmi", "{tmp}/no/a.acmi"], ["--acmi", "no folder"]),
    "tlog is acmi": (
        [
            "evaluate",
            "--policy",
            "pn",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--tlog",
            "{tmp}/x",
            "--acmi",
            "{tmp}/x",
        ],
        ["--tlog and --acmi", "same file"],
    ),
    "acmi is figure": (
        ["demo", "--figure", "{tmp}/f.png", "--acmi", "{tmp}/f.png"],
        ["--acmi and --figure", "same file"],
    ),
    "train run-dir not writable": (
        ["train", "--run-dir", "/sys/fdm-explorer-test/run"],
        ["--run-dir", "cannot write there"],
    ),
    "train run-dir under a file": (
        ["train", "--run-dir", "{tmp}/file.txt/run"],
        ["--run-dir", "cannot write there"],
    ),
    "baselines model twice": (
        ["baselines", "--model", "{tmp}/a.zip", "--model", "{tmp}/b.zip"],
        ["--model", "given twice", "a.zip", "b.zip"],
    ),
    "evaluate model twice": (
        ["evaluate", "--model", "{tmp}/a.zip", "--model", "{tmp}/b.zip"],
        ["--model", "given twice"],
    ),
}
#: One case of each kind, run through the console script in a subprocess.
SUBPROCESS_CASES = (
    "unknown choice",
    "episodes 0",
    "jsbsim work",
    "seed negative",
    "tau tiny",
    "jsbsim clip",
    "markdown and json",
    "figure directory",
    "figure not writable",
    "workers 0",
    "train workers > n_envs",
)


def fill(argv: list[str], tmp: Path) -> list[str]:
    return [a.replace("{tmp}", str(tmp)) for a in argv]


@pytest.fixture
def tmp(tmp_path: Path) -> Path:
    (tmp_path / "file.txt").write_text("not a folder")
    return tmp_path


def assert_one_error_line(err: str, words: list[str]) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error: " in lines[0], err
    assert all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize("case", BAD_INPUT)
def test_bad_input_is_one_line(case, tmp, capsys, monkeypatch):
    """Every kind of bad input: exit status 2, one line on stderr naming the problem,
    nothing on stdout, and nothing flown or written (not even a folder)."""
    argv, words = BAD_INPUT[case]
    monkeypatch.chdir(tmp)

    def fly(*args, **kwargs):
        raise AssertionError("bad input must fail before anything flies")

    for module in ("fdm_explorer.evaluation.runner", "fdm_explorer.evaluation.compare"):
        monkeypatch.setattr(f"{module}.run_episodes", fly)
    if "/sys/" in " ".join(argv) and not Path("/sys").is_dir():
        pytest.skip("no /sys")
    try:
        rc = main(fill(argv, tmp))
    except SystemExit as exc:  # argparse
        rc = exc.code
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == ""
    assert_one_error_line(cap.err, words)
    assert sorted(p.name for p in tmp.iterdir()) == ["file.txt"]


@pytest.fixture(scope="module")
def console_runs(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """The subprocess cases, run concurrently through ``python -m fdm_explorer.cli``."""
    tmp = tmp_path_factory.mktemp("console")
    (tmp / "file.txt").write_text("not a folder")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    env.pop(cli.TRACEBACK_ENV, None)

    def run(case: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "fdm_explorer.cli", *fill(BAD_INPUT[case][0], tmp)],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp,
            timeout=120,
        )

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(SUBPROCESS_CASES, pool.map(run, SUBPROCESS_CASES), strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_console_script_bad_input(case, console_runs):
    """The same through the real console script: non-zero exit, no traceback, exactly one
    stderr line naming the problem."""
    if "/sys/" in " ".join(BAD_INPUT[case][0]) and not Path("/sys").is_dir():
        pytest.skip("no /sys")
    res = console_runs[case]
    assert res.returncode == 2 and res.stdout == ""
    assert_one_error_line(res.stderr, BAD_INPUT[case][1])


def test_console_script_interrupt(tmp_path):
    """Ctrl-C (SIGINT) during a run: one line on stderr, exit status 130."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "baselines",
            "--episodes",
            "100000",
            "--level",
            "4",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    _wait_until_running(proc)
    out, err = _interrupt(proc)
    assert proc.returncode == 130 and out == ""
    assert err.strip().splitlines() == ["fdm-explorer: interrupted"], err


def _wait_until_running(proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Until the child runs its command, however loaded the machine: it has mapped
    numba's LLVM, which only a command imports, after ``main()`` took over Ctrl-C (a
    fixed sleep raced the interpreter's start-up on a busy CPU: a Ctrl-C during the
    package's own import is Python's, not the CLI's)."""
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.time() + timeout_s
    while time.time() < deadline and proc.poll() is None:
        try:
            if "llvmlite" in maps.read_text():
                return
        except OSError:  # no /proc (not Linux): the old fixed wait
            time.sleep(1.5)
            return
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()


def _default_sigint() -> None:
    """In the child: Ctrl-C as a terminal gives it. A process started with SIGINT ignored
    (e.g. a background job of a non-interactive shell running the suite) passes that on,
    and Python then installs no KeyboardInterrupt handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(
    proc: subprocess.Popen, every_s: float = 30.0, timeout_s: float = 90.0
) -> tuple[str, str]:
    """Ctrl-C ``proc``, again every ``every_s`` while it runs, as a user would; its
    (stdout, stderr). (A Ctrl-C while workers start is held, not lost, since issue 17: the
    first one should do. Sent every 2 s, a second one landed in the exit of a process slow
    to end on a loaded machine, past the CLI's handler: killed by SIGINT, status -2; every
    10 s, once, beside a CI run and a sweep.)"""
    deadline = time.time() + timeout_s
    while True:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.communicate(timeout=every_s)
        except subprocess.TimeoutExpired:
            if time.time() > deadline:
                proc.kill()
                raise


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_console_script_interrupt_stops_the_workers(tmp_path):
    """Ctrl-C during a JSBSim evaluation with 2 workers: one line, status 130, and the
    worker processes are gone."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "evaluate",
            "--policy",
            "pn",
            "--dynamics",
            "jsbsim",
            "--episodes",
            "400",
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    deadline = time.time() + 120  # (however loaded the machine: no fixed wait)
    workers: list[int] = []
    while time.time() < deadline and len(workers) < 2:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
        workers = [
            c for c in _children(proc.pid) if "spawn_main" in _read(Path(f"/proc/{c}/cmdline"))
        ]
    assert len(workers) >= 2, "the workers did not start"
    t0 = time.time()
    out, err = _interrupt(proc)  # (a Ctrl-C while the workers still start is held)
    assert time.time() - t0 < 8.0  # the workers are stopped, not waited for
    assert proc.returncode == 130 and out == ""
    assert err.strip().splitlines() == ["fdm-explorer: interrupted"], err
    assert _gone(workers), "a worker outlived the interrupted command"


CTRL_C_IN_SPAWN = """
import os, signal, sys
from multiprocessing import process
real = process.BaseProcess.start
def start(self):
    # a terminal's Ctrl-C (the whole process group) while the second env worker starts
    if self.name == "fdm-explorer-env-1":
        os.killpg(0, signal.SIGINT)
    real(self)
    with open(os.environ["PIDS"], "a") as fh:
        fh.write(f"{self.pid}\\n")
process.BaseProcess.start = start
from fdm_explorer.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_ctrl_c_while_the_env_workers_start(tmp_path):
    """``train --dynamics jsbsim --workers 2``: a Ctrl-C to the process group, as a
    terminal sends it, while the second worker process starts (the first one still
    starting up) is not lost: one line, exit 130, no traceback, and both workers gone."""
    pids = tmp_path / "pids"
    env = {
        **os.environ,
        "PIDS": str(pids),
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            CTRL_C_IN_SPAWN,
            "train",
            "--dynamics",
            "jsbsim",
            "--workers",
            "2",
            "--n-envs",
            "2",
            "--steps",
            "100000",
            "--no-progress",
            "--run-dir",
            str(tmp_path / "r"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
        process_group=0,
    )
    try:
        out, err = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError("the Ctrl-C was lost: the training went on") from None
    assert proc.returncode == 130 and out == "", err
    (line,) = err.strip().splitlines()
    assert line in (
        "fdm-explorer: interrupted before anything was written: run the same command again",
        "fdm-explorer: interrupted before the first checkpoint: "
        f"train it again from step 0 with: fdm-explorer train --resume "
        f"{tmp_path / 'r'}",
    ), err
    workers = [int(x) for x in pids.read_text().split()]
    assert len(workers) == 2
    assert _gone(workers), "a worker outlived the interrupted command"


def _read(path: Path) -> str:
    """A /proc file's text ("" once the process is gone)."""
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def _gone(pids: list[int], timeout_s: float = 10.0) -> bool:
    """Whether every process of ``pids`` has ended (or is a zombie) within ``timeout_s``."""
    deadline = time.time() + timeout_s
    while True:
        alive = [
            p
            for p in pids
            if _read(Path(f"/proc/{p}/stat")).rsplit(")", 1)[-1].split()[:1] not in ([], ["Z"])
        ]
        if not alive or time.time() > deadline:
            return not alive
        time.sleep(0.05)


ERROR = "fdm-explorer: error: "


@pytest.mark.parametrize(
    "exc, rc, words",
    [
        (
            PermissionError(13, "Permission denied", "out/x.png"),
            1,
            [ERROR, "Permission denied", "x.png"],
        ),
        (OSError(28, "No space left on device"), 1, [ERROR, "No space left"]),
        (jsbsim.BaseError("FGTrim: model not loaded"), 1, [ERROR, "JSBSim", "model not loaded"]),
        (MemoryError(), 1, [ERROR, "out of memory", "--episodes"]),
        (
            WorkerError("evaluation worker 2 of 2 (episodes 8-15) failed: RuntimeError: x"),
            1,
            [ERROR, "evaluation worker 2 of 2", "failed: RuntimeError: x"],
        ),
        (KeyboardInterrupt(), 130, ["fdm-explorer: interrupted"]),
        (
            TypeError("unsupported operand"),
            1,
            [
                "fdm-explorer: internal error: TypeError",
                "unsupported operand",
                cli.TRACEBACK_ENV + "=1",
            ],
        ),
    ],
)
def test_failures_while_running_are_one_line(monkeypatch, capsys, exc, rc, words):
    """Errors raised while running (file system, JSBSim, memory, Ctrl-C, a bug) end in one
    line and a non-zero status, no traceback."""

    def boom(*args, **kwargs):
        raise exc

    monkeypatch.delenv(cli.TRACEBACK_ENV, raising=False)
    monkeypatch.setattr("fdm_explorer.evaluation.runner.evaluate", boom)
    assert main(["evaluate", "--policy", "pn", "--episodes", "1"]) == rc
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), cap.err
    assert cap.out == ""


def test_traceback_on_request(monkeypatch):
    """With FDM_EXPLORER_TRACEBACK=1 the exception propagates (full traceback)."""

    def boom(*args, **kwargs):
        raise TypeError("bug")

    monkeypatch.setenv(cli.TRACEBACK_ENV, "1")
    monkeypatch.setattr("fdm_explorer.evaluation.runner.evaluate", boom)
    with pytest.raises(TypeError, match="bug"):
        main(["evaluate", "--policy", "pn", "--episodes", "1"])
    with pytest.raises(ValueError, match="concorde"):
        main(["evaluate", "--policy", "pn", "--aircraft", "concorde"])


# ------------------------------------------------------------------ layout


def test_every_command_is_a_module_with_add_parser_and_run():
    """The command table: one module per subcommand, whose parser runs its ``run``."""
    _, subs = subparsers()
    runs = {sp.get_default("func") for sp in subs.values()}
    assert runs == {command.run for command in cli.COMMANDS}
    assert len(cli.COMMANDS) == len(COMMANDS) and all(
        callable(command.add_parser) for command in cli.COMMANDS
    )


def test_metrics_table_lays_out_one_column_per_summary():
    """``reports.tables.metrics_table``: a row per metric and the episodes, a column per
    summary (plain and Markdown), ``n/a`` where a figure is missing."""
    from fdm_explorer.reports.tables import ROWS, metrics_table

    a = {"policy": "a", "episodes": 3, "capture_rate": 0.5, "time_to_capture_s": None}
    b = {"policy": "bb", "episodes": 4, "capture_rate": 1.0}
    plain = metrics_table([a, b]).splitlines()
    assert len(plain) == len(ROWS) + 2 and plain[0].split() == ["a", "bb"]
    assert plain[1].split()[-2:] == ["50.0%", "100.0%"] and "n/a" in plain[4]
    md = metrics_table([a, b], markdown=True).splitlines()
    assert md[0] == "| metric | a | bb |" and md[1] == "|---|---:|---:|"
    assert md[-1] == "| episodes | 3 | 4 |" and len(md) == len(ROWS) + 3


def test_side_by_side_flies_what_evaluate_flies():
    """``evaluation.side_by_side`` (what demo flies): every policy on the same episodes,
    each summary what ``evaluate`` reports for a deterministic baseline on that seed."""
    from fdm_explorer.evaluation.runner import evaluate, resolve
    from fdm_explorer.evaluation.side_by_side import fly_side_by_side
    from fdm_explorer.policies.baselines import make_baseline

    sc, prof = resolve("kinematic", level=3)
    flown = [(name, make_baseline(name, sc, prof, seed=4)) for name in ("pursuit", "pn")]
    out = fly_side_by_side(flown, sc, prof, "kinematic", 12, 4)
    assert [s["policy"] for s, _ in out] == ["pursuit", "pn"]
    for (s, traj), (name, _) in zip(out, flown, strict=True):
        ref = evaluate(name, episodes=12, seed=4)
        assert {k: s[k] for k in JSON_KEYS} == {k: ref[k] for k in JSON_KEYS}
        assert (s["scenario"], s["level"], s["seed"], s["aircraft"]) == (
            ref["scenario"],
            ref["level"],
            4,
            ref["aircraft"],
        )
        assert traj.metrics["captured"] in (True, False)


SLOW_REFUSALS = {
    "plot a missing run": ["plot", "{tmp}/nothere"],
    "evaluate a missing model": ["evaluate", "--model", "{tmp}/missing.zip"],
    "evaluate a folder as model": ["evaluate", "--model", "{tmp}"],
    "baselines a missing model": ["baselines", "--model", "{tmp}/missing.zip"],
    "demo a missing model": ["demo", "--model", "{tmp}/missing.zip"],
    "demo a missing signing key": [
        "demo",
        "--mavlink",
        "udpout:127.0.0.1:9",
        "--signing-key",
        "{tmp}/no.key",
    ],
}


#: Runs each case (argv lists by name, JSON in argv[1]) through ``main`` in turn in this
#: fresh interpreter; prints, per case, its status, its stderr and whether torch and
#: matplotlib.pyplot were imported by then.
REFUSE_IN_TURN = """\
import contextlib, io, json, sys
from fdm_explorer.cli import main
got = {}
for case, argv in json.loads(sys.argv[1]).items():
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    got[case] = [rc, err.getvalue(), "torch" in sys.modules, "matplotlib.pyplot" in sys.modules]
print(json.dumps(got))
"""


@pytest.fixture(scope="module")
def refused_in_turn(tmp_path_factory) -> tuple[dict[str, list], str]:
    """The :data:`SLOW_REFUSALS` in one fresh interpreter, one after another (one start
    for all): ``({case: [status, stderr, torch imported, pyplot imported]}, the rest of
    its stderr)``. A case that imported torch shows it, and so do the cases after it."""
    tmp = tmp_path_factory.mktemp("refusals")
    cases = {c: [a.replace("{tmp}", str(tmp)) for a in v] for c, v in SLOW_REFUSALS.items()}
    done = subprocess.run(
        [sys.executable, "-c", REFUSE_IN_TURN, json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


@pytest.mark.parametrize("case", SLOW_REFUSALS)
def test_bad_input_that_needs_no_model_is_refused_before_torch(case, refused_in_turn):
    """A wrong path is refused (exit 2, one line) before torch or matplotlib is imported:
    at once, not after seconds of imports (issue 17, item 11)."""
    got, rest = refused_in_turn
    rc, err, torch_loaded, mpl_loaded = got[case]
    assert rc == 2 and len(err.strip().splitlines()) == 1 and rest == "", (err, rest)
    assert not torch_loaded and not mpl_loaded, case


def test_console_script_ignores_a_second_ctrl_c_once_interrupted(monkeypatch):
    """After an interrupted run (status 130) the console script ignores further Ctrl-Cs
    while the interpreter shuts down; any other status leaves Ctrl-C as it was."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        for status, ignored in ((cli.EXIT_INTERRUPTED, True), (0, False), (2, False)):
            signal.signal(signal.SIGINT, signal.default_int_handler)
            monkeypatch.setattr(cli, "main", lambda status=status: status)
            assert cli.console_main() == status
            assert (signal.getsignal(signal.SIGINT) is signal.SIG_IGN) is ignored, status
    finally:
        signal.signal(signal.SIGINT, previous)
