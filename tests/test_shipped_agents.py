"""The agents in ``data/agents/``: loadable, at the issue's bar, and as their reports say."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from fdm_explorer.evaluation.runner import evaluate, resolve, run_episodes  # noqa: E402
from fdm_explorer.policies.agents import AGENTS_DIR, AgentPolicy, load_agent  # noqa: E402
from fdm_explorer.policies.baselines import BASELINES  # noqa: E402
from fdm_explorer.sim.task import OBS_SIZES  # noqa: E402

LEVELS = (1, 2, 3, 4)


def agent(level: int) -> Path:
    return AGENTS_DIR / f"sac-kinematic-level{level}.zip"


@pytest.mark.parametrize("level", LEVELS)
def test_every_level_ships_a_small_agent_with_its_report(level):
    path = agent(level)
    assert path.is_file(), path
    assert path.stat().st_size < 2_000_000  # no replay buffer inside
    report = json.loads(path.with_suffix(".json").read_text())
    assert report["agent"] == path.name and report["config"]["level"] == level
    # trained by make_agents (a script of scripts/ until it moved into the package)
    assert report["command"].startswith(
        ("python -m fdm_explorer.studies.make_agents", "python scripts/make_agents.py")
    )
    model = load_agent(path)
    assert model.observation_space.shape == (12,)


@pytest.fixture(scope="module")
def level3():
    """The level-3 agent on the 1000 held-out test episodes of its report."""
    path = agent(3)
    report = json.loads(path.with_suffix(".json").read_text())
    got = evaluate(
        path.stem,
        level=3,
        target="random",
        episodes=report["test_episodes"],
        seed=report["test_seed"],
        policy=AgentPolicy(load_agent(path)),
    )
    return report, got


def test_level3_agent_meets_the_bar(level3):
    """Issue 7: capture >= 0.99 and tracking success >= 0.97 on 1000 held-out episodes."""
    _, got = level3
    assert got["episodes"] == 1000 and got["seed"] == 0
    assert got["capture_rate"] >= 0.99
    assert got["tracking_success_rate"] >= 0.97


def test_level3_report_is_what_the_agent_flies(level3):
    report, got = level3
    (rec,) = [s for s in report["evaluations"]["random"] if s["policy"] == got["policy"]]
    for key in ("capture_rate", "tracking_success_rate", "hold_ratio", "face_share"):
        assert got[key] == pytest.approx(rec[key], abs=0.003), key
    assert got["mar"] == pytest.approx(rec["mar"], abs=0.005)


# --------------------------------------------------------------------------- JSBSim agent

JSBSIM_AGENT = AGENTS_DIR / "sac-jsbsim-level3.zip"


def test_the_jsbsim_agent_ships_with_its_report():
    """A small zip that takes the F-16 task's 19 observations, and a report with every
    baseline beside it on the same held-out JSBSim episodes."""
    assert JSBSIM_AGENT.is_file() and JSBSIM_AGENT.stat().st_size < 2_000_000
    assert AgentPolicy(load_agent(JSBSIM_AGENT)).obs_size == OBS_SIZES["aircraft"]
    rep = json.loads(JSBSIM_AGENT.with_suffix(".json").read_text())
    assert rep["config"]["target"] == "random-aircraft"  # the F-16 task's own target
    rows = rep["evaluations"]["random-aircraft"]
    assert [r["policy"] for r in rows] == [*BASELINES, JSBSIM_AGENT.stem]
    for r in rows:
        assert (
            r["dynamics"],
            r["scenario"],
            r["level"],
            r["episodes"],
            r["seed"],
            r["target"],
        ) == (
            "jsbsim",
            "explorer-f16",
            3,
            rep["test_episodes"],
            rep["test_seed"],
            "random-aircraft",
        )
    assert rep["test_episodes"] >= 1000
    # the clamp (n_f + 0.1 g) holds for every policy on the 1000 test episodes
    assert all(r["nz_max_abs"] <= 8.0 + 0.1 for r in rows), [r["nz_max_abs"] for r in rows]
    assert rep["paired"]["random-aircraft"]["a"] == JSBSIM_AGENT.stem


def test_the_jsbsim_agent_comes_from_nothing_through_its_recorded_pipeline():
    """Every stage of the pipeline that made it is recorded; the first takes no agent and
    each later one starts from the model the one before it kept."""
    rep = json.loads(JSBSIM_AGENT.with_suffix(".json").read_text())
    stages = rep["pipeline"]
    assert stages and all({"command", "init_model", "steps", "wall_s"} <= set(s) for s in stages)
    assert stages[0]["init_model"] is None and "--init-model" not in stages[0]["command"]
    for before, stage in zip(stages, stages[1:], strict=False):
        assert stage["init_model"]["path"].endswith(f"{before['run_dir']}/best_model.zip")
    assert rep["run"].endswith(stages[-1]["run_dir"])
    assert rep["init_model"] == stages[-1]["init_model"]


@pytest.mark.slow
def test_the_jsbsim_report_is_what_the_agent_flies():
    """The report's first test episodes, flown again: the same outcome, episode by episode
    (unless data/regenerate.json records the JSBSim report as deferred: older than the
    code, with the reason, until ``python -m fdm_explorer.reports.regenerate jsbsim-agent``
    flies it again; ``make check-data`` says so too)."""
    from fdm_explorer.reports.regenerate import load_manifest

    deferred = load_manifest()["steps"].get("jsbsim-agent", {}).get("deferred")
    if deferred:
        pytest.skip(f"data/agents/sac-jsbsim-level3.json is deferred: {deferred}")
    rep = json.loads(JSBSIM_AGENT.with_suffix(".json").read_text())
    first = rep["first_episodes"]
    sc, prof = resolve("jsbsim", level=3, scenario="explorer-f16")
    eps, _ = run_episodes(
        AgentPolicy(load_agent(JSBSIM_AGENT)), sc, prof, "jsbsim", len(first), rep["test_seed"]
    )
    for want, got in zip(first, eps, strict=True):
        assert (got["captured"], got["termination"], got["steps"]) == (
            want["captured"],
            want["termination"],
            want["steps"],
        )
        for key in ("hold_ratio", "mean_distance_m", "final_distance_m", "nz_max_abs"):
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-9), key


def test_demo_on_jsbsim_flies_the_shipped_jsbsim_agent(tmp_path, capsys):
    """``demo --dynamics jsbsim`` flies the JSBSim agent in its task (explorer-f16, its
    target) beside ``pursuit-bound``."""
    from fdm_explorer.cli import main

    figure = tmp_path / "demo.png"
    assert main(["demo", "--dynamics", "jsbsim", "--episodes", "1", "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "trained agent" in out and "sac-jsbsim-level3" in out and "explorer-f16" in out
    assert "beside the best guidance baseline, pursuit-bound" in out  # the fair one
    assert "target random-aircraft" in out
    assert figure.is_file()
