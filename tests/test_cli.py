"""The ``fdm-explorer`` command line: evaluate --json, argument errors, demo figure."""

from __future__ import annotations

import json

import pytest

from fdm_explorer.cli import main
from fdm_explorer.policies import BASELINES

JSON_KEYS = ("capture_rate", "tracking_success_rate", "hold_ratio", "mean_distance_m", "mar",
             "bha_mean", "episodes")


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error:" in line]


def test_evaluate_json(capsys):
    """``evaluate --json`` prints exactly one JSON object with the reported figures."""
    assert main(["evaluate", "--policy", "pursuit", "--episodes", "20", "--json"]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    s = json.loads(out)
    assert isinstance(s, dict) and all(k in s for k in JSON_KEYS)
    assert s["episodes"] == 20 and s["policy"] == "pursuit" and s["level"] == 3
    assert 0.0 <= s["capture_rate"] <= 1.0 and 0.0 <= s["bha_mean"] <= 1.0


def test_evaluate_json_follows_arguments(capsys):
    assert main(["evaluate", "--policy", "random", "--episodes", "3", "--level", "1",
                 "--target", "weave", "--seed", "9", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["episodes"], s["level"], s["tau_s"], s["target"], s["seed"]) == (
        3, 1, 1.0, "weave", 9)


def test_evaluate_table(capsys):
    assert main(["evaluate", "--policy", "pn", "--episodes", "2", "--level", "1"]) == 0
    out = capsys.readouterr().out
    assert "capture rate" in out and "MAR" in out and "pn" in out


@pytest.mark.parametrize("argv, words", [
    (["evaluate", "--policy", "pursuit", "--episodes", "0"], ["--episodes", ">= 1"]),
    (["evaluate", "--policy", "pursuit", "--level", "9"], ["level", "[1, 4]"]),
    (["evaluate", "--policy", "pursuit", "--tau", "-1"], ["tau_s", "[0, 60]"]),
    (["evaluate", "--policy", "pursuit", "--aircraft", "concorde"], ["concorde", "paper-ucav"]),
    (["evaluate", "--policy", "pursuit", "--scenario", "moon"], ["moon", "explorer"]),
])
def test_bad_values_exit_2_one_line(argv, words, capsys):
    """Bad values: exit code 2, one line on stderr naming the problem, nothing on stdout."""
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fdm-explorer: error: ")
    assert all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize("argv, words", [
    (["evaluate", "--policy", "greedy"], ["--policy", "greedy"]),
    (["evaluate"], ["--policy"]),
    (["evaluate", "--policy", "pursuit", "--target", "zigzag"], ["--target", "zigzag"]),
    (["evaluate", "--policy", "pursuit", "--episodes", "many"], ["--episodes", "many"]),
    (["fly"], ["fly"]),
])
def test_bad_arguments_exit_2(argv, words, capsys):
    """Unparseable arguments: exit code 2 with a single error line (after the usage)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    errs = error_lines(capsys.readouterr().err)
    assert len(errs) == 1 and all(w in errs[0] for w in words), errs


def test_demo_writes_figure(tmp_path, capsys):
    """``demo`` writes its trajectory figure to the path it prints."""
    path = tmp_path / "figs" / "demo.png"
    assert main(["demo", "--episodes", "2", "--level", "1", "--out", str(path)]) == 0
    out = capsys.readouterr().out
    printed = [line.split(":", 1)[1].strip() for line in out.splitlines()
               if line.startswith("trajectory figure:")]
    assert printed == [str(path)]
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "capture rate" in out


def test_baselines_json(capsys):
    assert main(["baselines", "--episodes", "2", "--level", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [s["policy"] for s in out] == list(BASELINES)
