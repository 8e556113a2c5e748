"""Train the SAC agents shipped in ``data/agents/`` and write their evaluation reports.

For each level: ``fdm-explorer train`` with the project's settings (``--steps`` per level
below, seed 0, random target, kinematic back end) into ``runs/agents/level<L>``; the run's
best model (chosen on its validation episodes) is copied to
``data/agents/sac-kinematic-level<L>.zip`` (an SB3 zip without replay buffer), then flown
on held-out TEST episodes (``--episodes`` from seed ``--seed``, never a training or
validation episode) beside every guidance baseline on the same episodes, for the random,
weave and evasive targets; ``data/agents/sac-kinematic-level<L>.json`` holds the training
summary and those evaluations, and ``data/agents/REPORT.md`` the tables.

Usage: ``python -m fdm_explorer.studies.make_agents [--levels 1 2 3 4] [--episodes 1000]``
(about 3 minutes of training per level on a quiet 2-core machine).
``--refly`` trains nothing: it flies the shipped ``data/agents/sac-kinematic-level<L>.zip``
again beside the baselines (after a change to the model they fly) and keeps its report's
training record (command, configuration, cost), adding a ``reflown`` entry with the
command and date. Each report's ``paired`` holds, per target, the agent against the best
guidance law on the same episodes (McNemar, paired bootstrap:
:mod:`fdm_explorer.reports.paired`). ``--report-only`` rewrites ``REPORT.md`` alone.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from fdm_explorer import ENV_ID
from fdm_explorer.experiments.common import EvalSpec, evaluate_spec, now_iso
from fdm_explorer.files import atomic_write_text, write_json
from fdm_explorer.learning import train as training
from fdm_explorer.policies.agents import load_policy
from fdm_explorer.policies.baselines import BASELINES
from fdm_explorer.reports.paired import compare, in_words
from fdm_explorer.reports.tables import metrics_table

ROOT = Path(__file__).resolve().parents[2]
#: Environment steps per level: ~1.5x what the level needed to first reach 0.95 held-out
#: tracking success in our runs (level 3: ~200 k), the best model kept.
STEPS = {1: 200_000, 2: 250_000, 3: 400_000, 4: 600_000}
TARGETS = ("random", "weave", "evasive")


def _shown(path: Path) -> str:
    """``path`` relative to the checkout where it is inside it (the shipped reports')."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def evaluate_all(
    model_path: Path, level: int, episodes: int, seed: int, target: str
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The agent and every baseline on the same held-out episodes (the report keeps no
    wall time), and the agent against the best guidance law episode by episode
    (:func:`fdm_explorer.reports.paired.compare`)."""
    agent = load_policy(model_path, name="sac")
    out = [
        evaluate_spec(
            EvalSpec(
                name, level=level, target=target, episodes=episodes, seed=seed, keep_episodes=True
            ),
            drop=("wall_s",),
        )
        for name in BASELINES
    ]
    sac = evaluate_spec(
        EvalSpec(
            model_path.stem,
            level=level,
            target=target,
            episodes=episodes,
            seed=seed,
            policy=agent,
            keep_episodes=True,
        ),
        drop=("wall_s",),
        model=_shown(model_path),
    )
    rows = [*out, sac]
    return rows, paired_against_best(rows)


def paired_against_best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The last row (the agent) against the guidance law (not ``random``/``uniform``) of
    the highest tracking success, on the same episodes; pops every ``per_episode``."""
    eps = [r.pop("per_episode") for r in rows]
    laws = [i for i, r in enumerate(rows[:-1]) if r["policy"] not in ("random", "uniform")]
    best = max(laws, key=lambda i: (rows[i]["tracking_success_rate"], rows[i]["mar"]))
    return compare(eps[-1], eps[best], rows[-1]["policy"], rows[best]["policy"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="first held-out test seed")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "agents"))
    ap.add_argument("--out", default=str(ROOT / "data" / "agents"))
    ap.add_argument(
        "--skip-training", action="store_true", help="re-evaluate the runs already in --runs"
    )
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="only write REPORT.md from the JSON reports in --out",
    )
    ap.add_argument(
        "--refly",
        action="store_true",
        help="fly the shipped agents in --out again, keeping their training "
        "record (nothing is trained; --runs is not read)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = shlex.join(["python", "-m", "fdm_explorer.studies.make_agents", *sys.argv[1:]])
    if args.report_only:
        write_report(out)
        return 0
    if args.refly:
        for level in args.levels:
            refly(out, level, args.episodes, args.seed, command)
        write_report(out)
        return 0
    for level in args.levels:
        run_dir = Path(args.runs) / f"level{level}"
        cfg = training.config_from(level=level, steps=STEPS[level], seed=0)
        t0 = time.perf_counter()
        if not args.skip_training:
            if run_dir.exists():
                shutil.rmtree(run_dir)
            result = training.train(
                cfg, run_dir, progress=sys.stderr.isatty(), command=command.split()
            )
        else:
            result = {"note": "re-evaluated"}
        wall = time.perf_counter() - t0
        agent = out / f"sac-kinematic-level{level}.zip"
        shutil.copyfile(run_dir / "best_model.zip", agent)
        best = json.loads((run_dir / "best_model.json").read_text())
        flown = {t: evaluate_all(agent, level, args.episodes, args.seed, t) for t in TARGETS}
        evals = {t: rows for t, (rows, _) in flown.items()}
        report = {
            "agent": agent.name,
            "env_id": ENV_ID,
            "command": command,
            "created": now_iso(),
            "config": cfg.to_dict(),
            "best_model": best,
            "training": {
                k: result.get(k)
                for k in ("timesteps", "episodes", "gradient_steps", "train_wall_s", "eval_wall_s")
            },
            "training_process_wall_s": round(wall, 1),
            "test_episodes": args.episodes,
            "test_seed": args.seed,
            "evaluations": evals,
            "paired": {t: pair for t, (_, pair) in flown.items()},
        }
        write_json(out / f"sac-kinematic-level{level}.json", report)
        sac = evals["random"][-1]
        print(
            f"level {level}: {agent.name} (best at {best['timesteps']:,} steps) on "
            f"{args.episodes} test episodes: capture {sac['capture_rate']:.1%}, tracking "
            f"success {sac['tracking_success_rate']:.1%}; training {wall:.0f} s",
            flush=True,
        )
    write_report(out)
    return 0


def refly(out: Path, level: int, episodes: int, seed: int, command: str) -> None:
    """The shipped agent of ``level`` flown again; its report's training record kept."""
    agent = out / f"sac-kinematic-level{level}.zip"
    path = agent.with_suffix(".json")
    if not agent.is_file() or not path.is_file():
        raise SystemExit(f"make_agents.py: --refly: {agent} or its report is missing")
    report = json.loads(path.read_text())
    flown = {t: evaluate_all(agent, level, episodes, seed, t) for t in TARGETS}
    report["evaluations"] = {t: rows for t, (rows, _) in flown.items()}
    report["paired"] = {t: pair for t, (_, pair) in flown.items()}
    report["test_episodes"], report["test_seed"] = episodes, seed
    report.setdefault("reflown", []).append({"command": command, "date": now_iso()})
    write_json(path, report)
    sac = report["evaluations"]["random"][-1]
    print(
        f"level {level}: {agent.name} flown again on {episodes} test episodes: capture "
        f"{sac['capture_rate']:.1%}, tracking success {sac['tracking_success_rate']:.1%}",
        flush=True,
    )


def write_report(out: Path) -> None:
    """``REPORT.md``: every shipped agent's tables, from the JSON files."""
    parts = [
        "# Shipped agents: held-out evaluation",
        "",
        "Written by `python -m fdm_explorer.studies.make_agents` "
        "(and `scripts/make_jsbsim_agent.py`) from "
        "the `sac-*-level*.json` files beside it; each section names the command that "
        "trained and evaluated its agent.",
        "",
    ]
    for path in sorted(out.glob("sac-*-level*.json")):
        rep = json.loads(path.read_text())
        tr = rep["training"]
        flown = "".join(
            f" Flown again by `{r['command']}` ({r['date'][:10]})." for r in rep.get("reflown", [])
        )
        parts += [
            f"## {rep['agent']}",
            "",
            f"Command: `{rep['command']}`.{flown}",
            "",
            f"Trained {tr.get('timesteps') or 0:,} env steps in "
            f"{rep['training_process_wall_s']:.0f} s (best model at "
            f"{rep['best_model']['timesteps']:,} steps, chosen on validation "
            f"episodes); {rep['test_episodes']} held-out test episodes from seed "
            f"{rep['test_seed']}, level {rep['config']['level']}.",
            "",
        ]
        for target, rows in rep["evaluations"].items():
            parts += [f"Target `{target}`:", "", metrics_table(rows, markdown=True), ""]
            if target in rep.get("paired", {}):
                parts += [f"Paired: {in_words(rep['paired'][target])}.", ""]
    atomic_write_text(out / "REPORT.md", "\n".join(parts))


if __name__ == "__main__":
    sys.exit(main())
