"""Ship the JSBSim agent ``data/agents/sac-jsbsim-level3.zip`` from a training run and
write its held-out evaluation beside every guidance baseline.

The run is a ``fdm-explorer train --dynamics jsbsim --scenario explorer-f16 ...`` run
directory (the command that made the shipped one is in ``docs/f16-task.md``). This
script copies its ``best_model.zip`` (picked by the run's ``select_on`` on its own
*validation* episodes, never the test episodes) to ``data/agents/sac-jsbsim-level3.zip``
and flies it and every baseline on ``--episodes`` held-out test episodes (seed ``--seed``)
of the ``explorer-f16`` scenario on JSBSim, all on the same initial states.
``data/agents/sac-jsbsim-level3.json`` holds the training summary, those evaluations and
the first test episodes one by one (the tests fly them again); ``data/agents/REPORT.md``
is rewritten with every shipped agent's tables.

Usage: ``python scripts/make_jsbsim_agent.py --run runs/f16-ft [--episodes 1000]
[--workers 2]``; ``--check`` flies the shipped agent again on all its report's test
episodes and compares every figure (the tests fly the first few). Each policy's
evaluation is kept in ``--cache`` (a JSON file, reused when
its episodes, seed, scenario and target match, and for the agent its sha256):
``--only pursuit,pn`` fills it with some policies first (e.g. while the run still trains).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from fdm_explorer import F16_ID
from fdm_explorer.evaluation.runner import resolve, run_episodes
from fdm_explorer.experiments.common import EvalSpec, evaluate_spec, now_iso, termination_share
from fdm_explorer.files import write_json
from fdm_explorer.learning.finetune import file_sha256
from fdm_explorer.policies.agents import load_policy
from fdm_explorer.policies.baselines import BASELINES
from fdm_explorer.portable import relative_paths
from fdm_explorer.reports.paired import compare
from fdm_explorer.reports.regenerate import JSBSIM_CODE, digest
from fdm_explorer.studies.make_agents import paired_against_best, write_report

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = "explorer-f16"
AGENT = "sac-jsbsim-level3"
#: Test episodes whose metrics the report keeps one by one (the tests fly them again).
FIRST_EPISODES = 8
FIRST_KEYS = (
    "captured",
    "termination",
    "steps",
    "hold_ratio",
    "mean_distance_m",
    "final_distance_m",
    "nz_max_abs",
)


def _spec(name: str, agent: Path | None, episodes: int, seed: int, workers: int | None) -> EvalSpec:
    """One policy (a baseline, or the agent's zip) on held-out JSBSim episodes of the task."""
    return EvalSpec(
        name,
        dynamics="jsbsim",
        level=3,
        episodes=episodes,
        seed=seed,
        scenario=SCENARIO,
        model=None if agent is None else str(agent),
        workers=workers,
    )


def _evaluate(name: str, agent: Path | None, args: argparse.Namespace) -> dict:
    """One policy on the held-out JSBSim episodes (its ``per_episode`` kept, for the paired
    test), printed as it ends."""
    spec = replace(_spec(name, agent, args.episodes, args.seed, args.workers), keep_episodes=True)
    s = evaluate_spec(spec)
    s["wall_s"] = round(s["wall_s"], 1)
    oob = termination_share(s, "out_of_bounds")
    print(
        f"{name}: tracking success {s['tracking_success_rate']:.1%}, capture "
        f"{s['capture_rate']:.1%}, out of bounds {oob:.1%}, worst |nz| "
        f"{s['nz_max_abs']:.2f} g ({s['wall_s']:.0f} s)",
        flush=True,
    )
    return s


#: The figures of a report row that a re-flight must reproduce exactly.
CHECK_KEYS = (
    "episodes",
    "capture_rate",
    "tracking_success_rate",
    "hold_ratio",
    "mean_distance_m",
    "final_distance_m",
    "mar",
    "bha_mean",
    "nz_max_abs",
    "terminations",
)


def check(out: Path, workers: int | None) -> int:
    """The shipped agent flown again on its report's test episodes: 0 when every figure of
    :data:`CHECK_KEYS` is the report's, else 1 (the differences printed)."""
    rep = json.loads((out / f"{AGENT}.json").read_text())
    row = next(iter(rep["evaluations"].values()))[-1]
    t0 = time.perf_counter()
    s = evaluate_spec(
        _spec(AGENT, out / f"{AGENT}.zip", rep["test_episodes"], rep["test_seed"], workers)
    )
    bad = [f"{k}: report {row[k]!r}, flown {s[k]!r}" for k in CHECK_KEYS if s[k] != row[k]]
    print(
        f"{AGENT} on {rep['test_episodes']} JSBSim test episodes of seed "
        f"{rep['test_seed']} ({time.perf_counter() - t0:.0f} s): "
        + ("every figure as reported" if not bad else "DIFFERS: " + "; ".join(bad))
    )
    return 1 if bad else 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", default=None, help="the training run directory")
    ap.add_argument(
        "--pipeline",
        default=None,
        help="the pipeline record (pipeline.json of python -m fdm_explorer.experiments."
        "pipeline) whose last stage is --run: its stages go in the report's 'pipeline'",
    )
    ap.add_argument(
        "--check",
        action="store_true",
        help="fly the shipped agent again on its report's test episodes and "
        "compare every figure of its row (exit 1 on a difference)",
    )
    ap.add_argument(
        "--refly",
        action="store_true",
        help="fly the shipped agent and every baseline again (nothing trained; "
        "the report's training record kept, a 'reflown' entry added)",
    )
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="held-out test seed")
    ap.add_argument(
        "--workers", type=int, default=None, help="evaluation processes (default: all cores)"
    )
    ap.add_argument("--out", default=str(ROOT / "data" / "agents"))
    ap.add_argument(
        "--cache",
        default=str(ROOT / "runs" / "jsbsim-evaluations.json"),
        help="the policies' evaluations, reused when they match",
    )
    ap.add_argument(
        "--only",
        default=None,
        help="evaluate these comma-separated policies (baselines, or 'agent' "
        "for the run's best model) into --cache and stop",
    )
    return ap


def cache_key(args: argparse.Namespace) -> dict[str, Any]:
    """What a cached evaluation must match to be reused: the test episodes, the task, and
    the sha256 of the package code that flies them (a change to it flies everything again)."""
    sc, _ = resolve("jsbsim", level=3, scenario=SCENARIO)
    return {
        "episodes": args.episodes,
        "seed": args.seed,
        "scenario": SCENARIO,
        "target": sc.target.model,
        "code_sha256": digest(JSBSIM_CODE),
    }


def fill_cache(args: argparse.Namespace, model: Path | None) -> tuple[dict[str, Any], str]:
    """Every wanted policy's evaluation in ``--cache`` (flown unless a row of the same
    episodes, code and, for the agent, model sha256 is there; the cache rewritten after
    each): the cache and the agent's row key."""
    key = cache_key(args)
    cache = Path(args.cache)
    cached = json.loads(cache.read_text()) if cache.is_file() else {}
    if cached.get("key") != key:
        cached = {"key": key, "rows": {}}
    agent_key = "" if model is None else f"agent:{file_sha256(model)}"
    wanted = args.only.split(",") if args.only else [*BASELINES, "agent"]
    for name in wanted:
        if name != "agent" and name not in BASELINES:
            raise SystemExit(
                f"--only: unknown policy {name!r} (baselines: {', '.join(BASELINES)}, or agent)"
            )
        row_key = agent_key if name == "agent" else name
        if row_key not in cached["rows"]:
            cached["rows"][row_key] = _evaluate(
                AGENT if name == "agent" else name, model if name == "agent" else None, args
            )
            cache.parent.mkdir(parents=True, exist_ok=True)
            write_json(cache, cached)
    return cached, agent_key


def test_rows(args: argparse.Namespace, model: Path, agent: Path) -> tuple[list, dict, dict]:
    """Every baseline's test row and the agent's (last, flown from ``model``, named by the
    shipped ``agent``), without wall times; the agent against the best law, paired; and
    against each guidance law by name."""
    cached, agent_key = fill_cache(args, model)
    rows = [dict(cached["rows"][name]) for name in BASELINES]
    rows.append(dict(cached["rows"][agent_key], policy=AGENT, model=str(agent.relative_to(ROOT))))
    for r in rows:
        r.pop("wall_s", None)
        r["per_episode"] = list(r["per_episode"])
    laws = {
        r["policy"]: compare(rows[-1]["per_episode"], r["per_episode"], AGENT, r["policy"])
        for r in rows[:-1]
        if r["policy"] not in ("random", "uniform")
    }
    paired = paired_against_best(rows)
    return rows, paired, laws


def agent_report(
    args: argparse.Namespace, run: Path, agent: Path, rows: list[dict[str, Any]]
) -> dict[str, Any]:
    """The shipped agent's report (``sac-jsbsim-level3.json``): the run's training summary
    and validation history, every policy's test row (``rows``, the agent's last) and the
    first test episodes one by one."""
    run_json = json.loads((run / "run.json").read_text())
    history = json.loads((run / "evaluations.json").read_text())
    validation = {
        "seed": history["seed"],
        "episodes": history["episodes"],
        "history": [
            {
                k: e[k]
                for k in (
                    "timesteps",
                    "tracking_success_rate",
                    "capture_rate",
                    "hold_ratio",
                    "mar",
                    "mean_distance_m",
                    "terminations",
                )
            }
            for e in history["history"]
        ],
    }
    # the first test episodes one by one, for tests/test_shipped_agents.py to fly again
    sc, prof = resolve("jsbsim", level=3, scenario=SCENARIO)
    eps, _ = run_episodes(
        load_policy(agent, name="sac"), sc, prof, "jsbsim", FIRST_EPISODES, args.seed
    )
    result = run_json.get("result", {})
    return relative_paths(
        {  # the checkout's paths relative to it: no machine's folders
            "agent": agent.name,
            "env_id": F16_ID,
            "command": shlex.join(["python", "scripts/make_jsbsim_agent.py", *sys.argv[1:]]),
            "created": now_iso(),
            "run": str(run),
            "train_command": run_json.get("command"),
            "init_model": run_json.get("init_model"),
            "train_config": (run / "config.toml").read_text(),
            "config": {
                "dynamics": "jsbsim",
                "level": 3,
                "scenario": SCENARIO,
                "target": sc.target.model,
            },
            "best_model": json.loads((run / "best_model.json").read_text()),
            "validation": validation,
            "training": {
                "timesteps": result.get("timesteps"),
                "gradient_steps": result.get("gradient_steps"),
                "train_s": result.get("train_wall_s"),
                "validation_s": result.get("eval_wall_s"),
            },
            "training_process_wall_s": (result.get("train_wall_s") or 0.0)
            + (result.get("eval_wall_s") or 0.0),
            "test_episodes": args.episodes,
            "test_seed": args.seed,
            "evaluations": {sc.target.model: rows},
            "first_episodes": [{k: e[k] for k in FIRST_KEYS} for e in eps],
        },
        ROOT,
    )


def main() -> int:
    args = _parser().parse_args()
    if args.check:
        return check(Path(args.out), args.workers)
    if args.refly:
        return refly(args)
    if args.only and "agent" not in args.only.split(","):
        fill_cache(args, None)  # baselines only: no run needed
        return 0
    if args.run is None:
        raise SystemExit("--run RUN_DIR is needed (or --check, --refly, --only LAWS)")
    run = Path(args.run)
    model = run / "best_model.zip"
    if not model.is_file():
        raise SystemExit(f"{model}: no such file (is {run} a training run directory?)")
    pipeline = None
    if args.pipeline is not None:
        try:
            pipeline = json.loads(Path(args.pipeline).read_text())["stages"]
        except (OSError, ValueError, KeyError) as exc:
            raise SystemExit(f"--pipeline {args.pipeline}: not a pipeline record ({exc})") from None
    if args.only:
        fill_cache(args, model)
        return 0
    out = Path(args.out)
    agent = out / f"{AGENT}.zip"
    rows, paired, laws = test_rows(args, model, agent)
    shutil.copyfile(model, agent)
    report = agent_report(args, run, agent, rows)
    report["paired"] = {report["config"]["target"]: paired}
    report["paired_laws"] = {report["config"]["target"]: laws}
    if pipeline is not None:
        report["pipeline"] = pipeline
    write_json(out / f"{AGENT}.json", report)
    write_report(out)
    sac = rows[-1]
    print(
        f"shipped {agent}: on {args.episodes} JSBSim test episodes tracking success "
        f"{sac['tracking_success_rate']:.1%}, capture {sac['capture_rate']:.1%}, out of "
        f"bounds {termination_share(sac, 'out_of_bounds'):.1%}"
    )
    return 0


def refly(args: argparse.Namespace) -> int:
    """The shipped agent and every baseline flown again on the test episodes (rows of
    ``--cache`` flown by the same code reused); the report's training record kept;
    ``paired``: the agent against the best law, episode by episode."""
    out = Path(args.out)
    agent = out / f"{AGENT}.zip"
    path = agent.with_suffix(".json")
    report = json.loads(path.read_text())
    rows, paired, laws = test_rows(args, agent, agent)
    sc, prof = resolve("jsbsim", level=3, scenario=SCENARIO)
    report["paired"] = {sc.target.model: paired}
    report["paired_laws"] = {sc.target.model: laws}
    report["evaluations"] = {sc.target.model: rows}
    eps, _ = run_episodes(
        load_policy(agent, name="sac"), sc, prof, "jsbsim", FIRST_EPISODES, args.seed
    )
    report["first_episodes"] = [{k: e[k] for k in FIRST_KEYS} for e in eps]
    report["test_episodes"], report["test_seed"] = args.episodes, args.seed
    report.setdefault("reflown", []).append(
        {
            "command": shlex.join(["python", "scripts/make_jsbsim_agent.py", *sys.argv[1:]]),
            "date": now_iso(),
        }
    )
    write_json(path, report)
    write_report(out)
    sac = rows[-1]
    print(
        f"{agent.name} flown again on {args.episodes} JSBSim test episodes: tracking "
        f"success {sac['tracking_success_rate']:.1%}, capture {sac['capture_rate']:.1%}"
    )
    return 0
