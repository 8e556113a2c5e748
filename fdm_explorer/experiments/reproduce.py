"""The paper's experiment (``fdm-explorer reproduce``): SAC trained at each difficulty level
with several seeds, evaluated on held-out episodes beside the random policy and the
guidance baselines, and written up as one Markdown report with its figures.

Each level ``L`` and seed ``s`` trains into ``OUT/level<L>/seed<s>/`` (a normal run
directory); its ``best_model.zip`` and every baseline fly the same ``episodes`` test
episodes of ``test_seed`` (test seeds < 2**31, below validation and training seeds).
``OUT`` holds ``report.md`` (written from ``results.json``, :func:`report_markdown`),
``mar_curves.png``, ``bha_curves.png`` and the first seed's figures per level, rewritten
after each level (marked partial until the end). Budgets: :data:`DEFAULT_STEPS`, or
``paper_scale`` (:data:`PAPER_EPISODES` episodes per level); ``jobs=2`` trains on Ray."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdm_explorer.config import LEVELS
from fdm_explorer.experiments import on_ray
from fdm_explorer.experiments.curves import read_training_episodes, seed_curves
from fdm_explorer.experiments.reproduce_report import RUN_METRICS, TEST_METRICS, report_markdown
from fdm_explorer.files import (
    check_out_dir,
    now_iso,
    numbered_out_dir,
    run_header,
    write_results,
)
from fdm_explorer.learning.train import MAX_STEPS, TrainConfig, config_from
from fdm_explorer.protocol import (
    MAX_EPISODES,
    EvalSpec,
    check_eval_seed,
    check_int,
    check_test_seed,
    evaluate_spec,
    int_ok,
)
from fdm_explorer.protocol import MAX_TEST_SEED as MAX_TEST_SEED  # read by the CLI
from fdm_explorer.reports.summary import fmt as fmt  # read by the CLI
from fdm_explorer.reports.summary import stats
from fdm_explorer.sim.metrics import MAR_BLOCK_EPISODES

#: Environment steps per run, by level: 4 levels x 3 seeds in about 27 min on 2 cores.
DEFAULT_STEPS = {1: 150_000, 2: 200_000, 3: 300_000, 4: 500_000}
#: Training episodes per level in the paper (``paper_scale``: this x steps per episode).
PAPER_EPISODES = 10_000
#: The paper's level and its reported success rate there ("above 92.92 %").
PAPER_LEVEL, PAPER_SUCCESS_RATE = 3, 0.9292
#: Training settings reproduce sets per run (``level``, ``seed``, ``steps``) or leaves to
#: the level (``cycle_s``): a base configuration may not fix them.
PER_RUN_SETTINGS = ("level", "seed", "steps", "cycle_s")
#: Most seeds per level.
MAX_SEEDS = 100
#: Evaluation episodes flown for the per-run trajectory figures.
PLOT_EPISODES = 3
#: Throughputs of :meth:`Plan.estimate_s`, measured on the project's 2-core CPU, quiet,
#: with the default settings (rounded down): training incl. its periodic validation [env
#: steps/s] (level 3: 300 k steps in ~130 s; 60 k steps in 22 s), a SAC policy flying test
#: episodes (~1.5 M) and the baselines (~2.3 M) [agent steps/s], and the fixed cost of a
#: run (model set-up, loading, figures) [s]. A busy machine is much slower: torch's
#: threads then wait on each other (``--hyperparams torch_threads=1`` helps).
TRAIN_STEPS_PER_S = 2_200.0
SAC_EVAL_STEPS_PER_S = 1_000_000.0
BASELINE_STEPS_PER_S = 2_000_000.0
RUN_OVERHEAD_S = 5.0

#: +1: higher is better, -1: lower is better (BHA: lower is more toward the target). Hold
#: ratio and time to capture count only captured episodes (a policy that captures once,
#: early, would "win"): they are compared seed by seed but not ranked.
BETTER = {
    "capture_rate": 1,
    "tracking_success_rate": 1,
    "hold_ratio": 1,
    "time_to_capture_s": -1,
    "mean_distance_m": -1,
    "mar": 1,
    "bha_mean": -1,
}
RANKED = ("capture_rate", "tracking_success_rate", "mean_distance_m", "mar", "bha_mean")


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Plan:
    """What :func:`reproduce` runs: the base configuration, levels, seeds, steps per run
    (by level), the held-out test episodes, and each level's cycle and episode length."""

    base: TrainConfig
    levels: tuple[int, ...]
    seeds: tuple[int, ...]
    steps: dict[int, int]
    budget: str
    episodes: int
    test_seed: int
    tau_s: dict[int, float]
    max_steps: dict[int, int]
    jobs: int = 1

    def config(self, level: int, seed: int) -> TrainConfig:
        """The training configuration of one run; with ``jobs`` > 1 torch's default thread
        count becomes 1 per run (``torch_threads = 1``, in the run's config.toml): runs
        side by side on all cores with 1 thread each are each as fast as one run alone,
        while several torch thread pools sharing the cores are many times slower."""
        threads = 1 if self.jobs > 1 and self.base.torch_threads == 0 else self.base.torch_threads
        return self.base.replace(
            level=level, seed=seed, steps=self.steps[level], torch_threads=threads
        )

    @property
    def total_steps(self) -> int:
        """Environment steps of all runs (each rounded up to whole batch steps)."""
        return sum(self.config(lv, 0).total_steps for lv in self.levels) * len(self.seeds)

    def estimate_s(self) -> float:
        """Wall-clock estimate [s] from the throughputs of the default settings on a 2-core
        CPU (:data:`TRAIN_STEPS_PER_S` and the evaluation rates); other settings (larger
        networks, more gradient steps, JSBSim) take longer."""
        test = sum(self.episodes * self.max_steps[lv] for lv in self.levels)
        runs = (
            self.total_steps / TRAIN_STEPS_PER_S
            + len(self.seeds) * test / SAC_EVAL_STEPS_PER_S
            + len(self.seeds) * len(self.levels) * RUN_OVERHEAD_S
        )
        return runs / self.jobs + _n_baselines() * test / BASELINE_STEPS_PER_S

    def to_dict(self) -> dict[str, Any]:
        default = TrainConfig()
        base = self.base.to_dict()
        changed = {
            k: v for k, v in base.items() if k not in PER_RUN_SETTINGS and v != default.to_dict()[k]
        }
        return {
            "levels": list(self.levels),
            "seeds": list(self.seeds),
            "budget": self.budget,
            "steps": {str(k): self.config(k, 0).total_steps for k in self.levels},
            "total_steps": self.total_steps,
            "episodes": self.episodes,
            "test_seed": self.test_seed,
            "jobs": self.jobs,
            "estimate_s": self.estimate_s(),
            "config": {k: v for k, v in base.items() if k not in PER_RUN_SETTINGS},
            "changed": changed,
        }


def _n_baselines() -> int:
    from fdm_explorer.policies.baselines import BASELINES

    return len(BASELINES)


def make_plan(
    base: TrainConfig | None = None,
    *,
    levels: Sequence[int] = (1, 2, 3, 4),
    seeds: int = 3,
    steps: int | None = None,
    paper_scale: bool = False,
    episodes: int = 1000,
    test_seed: int = 0,
    jobs: int = 1,
) -> Plan:
    """Check the experiment's settings (one-line ``ValueError`` for the first bad one) and
    fix the budget: ``steps`` for every level, else ``paper_scale`` (``PAPER_EPISODES`` x
    the level's steps per episode), else :data:`DEFAULT_STEPS`. ``base``'s level, seed
    and steps are replaced per run; it may not set ``cycle_s`` (each level flies its own).
    ``jobs`` runs train side by side (at most one per CPU core)."""
    from fdm_explorer.evaluation.runner import resolve

    base = base or config_from()
    allowed = [int(k) for k in LEVELS]
    levels = list(levels)
    bad = [lv for lv in levels if not int_ok(lv, min(allowed), max(allowed))]
    if not levels or bad or len(set(levels)) != len(levels):
        raise ValueError(
            f"levels {' '.join(map(str, levels)) or '(none)'}: give one or more "
            f"of {', '.join(LEVELS)}, each once"
        )
    check_int("seeds", seeds, 1, MAX_SEEDS)
    if steps is not None and paper_scale:
        raise ValueError("steps and paper_scale both set the budget: give one of them")
    if steps is not None:
        check_int("steps", steps, 1, MAX_STEPS)
    check_int("episodes", episodes, 1, MAX_EPISODES)
    check_test_seed("test seed", test_seed)
    check_int(
        "jobs", jobs, 1, os.cpu_count() or 1, " (one run per CPU core at most)", thousands=False
    )
    if base.cycle_s is not None:
        raise ValueError(
            f"training setting cycle_s = {base.cycle_s!r}: reproduce flies each "
            "level's own operating cycle; leave cycle_s unset"
        )
    check_eval_seed(base.eval_seed, test_seed)
    tau, max_steps = {}, {}
    for lv in levels:
        sc, _ = resolve(
            base.dynamics, lv, base.target, None, base.aircraft, base.scenario, base.boundary
        )
        tau[lv], max_steps[lv] = sc.episode.cycle_s, sc.episode.max_steps
    if steps is not None:
        per, budget = {lv: steps for lv in levels}, "steps"
    elif paper_scale:
        per, budget = {lv: PAPER_EPISODES * max_steps[lv] for lv in levels}, "paper-scale"
    else:
        per, budget = {lv: DEFAULT_STEPS[lv] for lv in levels}, "default"
    too_many = [lv for lv in levels if per[lv] > MAX_STEPS]
    if too_many:
        raise ValueError(
            f"level {too_many[0]}: {per[too_many[0]]:,} steps per run, more than "
            f"a run may take ({MAX_STEPS:,})"
        )
    return Plan(
        base=base,
        levels=tuple(levels),
        seeds=tuple(range(seeds)),
        steps=per,
        budget=budget,
        episodes=episodes,
        test_seed=test_seed,
        tau_s=tau,
        max_steps=max_steps,
        jobs=jobs,
    )


def default_out_dir(root: Path = Path("runs")) -> Path:
    """``runs/reproduce``, or ``runs/reproduce-2``, ``-3``... when that one holds files."""
    return numbered_out_dir(root, "reproduce")


# --------------------------------------------------------------------------- running


def _evaluate(plan: Plan, level: int, name: str, policy: Any = None) -> dict[str, Any]:
    """One policy on the plan's held-out test episodes at ``level`` (timed, ``wall_s``)."""
    b = plan.base
    return evaluate_spec(
        EvalSpec(
            name,
            dynamics=b.dynamics,
            level=level,
            target=b.target,
            episodes=plan.episodes,
            seed=plan.test_seed,
            scenario=b.scenario,
            aircraft=b.aircraft,
            boundary=b.boundary,
            policy=policy,
        ),
        drop=("mar_blocks",),
    )


def reproduce(
    plan: Plan,
    out_dir: str | Path,
    *,
    progress: bool = False,
    command: Sequence[str] | None = None,
    log: Callable[[str], None] | None = None,
    address: str | None = None,
    retries: int = 2,
) -> dict[str, Any]:
    """Run ``plan`` into ``out_dir`` and write its report; returns the results (what
    ``results.json`` holds). ``log`` gets one line per finished run.

    With ``plan.jobs`` = 1 and no ``address`` the runs train here one after the other,
    into a new or empty ``out_dir``. With ``plan.jobs`` > 1 they are Ray tasks on a local
    Ray of that many CPUs (no progress bars), with ``address`` Ray tasks on that cluster
    (:func:`fdm_explorer.sweeps.execute.ray_map`): a failed or killed run is retried up to
    ``retries`` times, resuming from its last checkpoint, and ``out_dir`` may be the folder
    of an earlier run of the same plan, whose finished runs are kept
    (:mod:`fdm_explorer.experiments.on_ray`). The report is written as soon as all runs of
    the next level are done; a failing run or Ctrl-C stops the runs in progress (their run
    directories keep their last checkpoints)."""
    ray = address is not None or plan.jobs > 1
    out = on_ray.check_continue_dir(out_dir, plan.to_dict()) if ray else check_out_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict[str, Any] = {
        **run_header(command),
        "plan": plan.to_dict(),
        "paper": {
            "level": PAPER_LEVEL,
            "success_rate": PAPER_SUCCESS_RATE,
            "episodes": PAPER_EPISODES,
        },
        "mar_block_episodes": MAR_BLOCK_EPISODES,
        "complete": False,
        "levels": [],
    }
    tasks = [(level, seed) for level in plan.levels for seed in plan.seeds]
    runs: dict[tuple[int, int], dict[str, Any]] = {}

    def finished(level: int, run: dict[str, Any]) -> None:
        runs[(level, run["seed"])] = run
        if log is not None:
            log(_run_line(level, run, len(runs), len(tasks)))
        while len(results["levels"]) < len(plan.levels):  # levels complete, in order
            lv = plan.levels[len(results["levels"])]
            if any((lv, sd) not in runs for sd in plan.seeds):
                break
            results["levels"].append(
                _level_entry(
                    plan, lv, out, [runs[(lv, sd)] for sd in plan.seeds], _baselines(plan, lv)
                )
            )
            results["complete"] = len(results["levels"]) == len(plan.levels)
            results["finished"] = now_iso()
            results["wall_s"] = time.perf_counter() - t0
            results["paper_comparison"] = paper_comparison(results)
            results["figures"] = _curve_figures(results, out)
            write_outputs(results, out)

    if not ray:
        for level, seed in tasks:
            finished(level, _run(plan, level, seed, out, progress, command))
        return results
    _on_ray(plan, out, tasks, finished, address=address, retries=retries, command=command, log=log)
    return results


def _on_ray(
    plan: Plan,
    out: Path,
    tasks: list[tuple[int, int]],
    finished: Callable[[int, dict[str, Any]], None],
    *,
    address: str | None,
    retries: int,
    command: Sequence[str] | None,
    log: Callable[[str], None] | None,
) -> None:
    """The runs of ``tasks`` as Ray tasks, those an earlier command finished read back."""
    from fdm_explorer.policies.agents import set_torch_threads

    on_ray.start(out, plan.to_dict())
    todo = []
    for level, seed in tasks:
        run = on_ray.finished_run(out, f"level{level}/seed{seed}")
        if run is None:
            todo.append((level, seed))
        else:
            finished(level, run)
    if log is not None and len(todo) < len(tasks):
        log(f"{len(tasks) - len(todo)} of {len(tasks)} runs finished before: kept")
    if not todo:
        return
    threads = set_torch_threads(1)  # the figures flown here share the cores with the runs
    try:
        on_ray.run_tasks(
            _run_task_resumable,
            [(plan, level, seed, out, False, command) for level, seed in todo],
            [f"level {lv} seed {sd}" for lv, sd in todo],
            out=out,
            address=address,
            cpus=None if address else plan.jobs,
            retries=retries,
            done=lambda r: finished(*r),
            command=command,
            log=log,
        )
    finally:
        set_torch_threads(threads)


def _run_task_resumable(
    plan: Plan,
    level: int,
    seed: int,
    out: Path,
    progress: bool,
    command: Sequence[str] | None,
) -> tuple[int, dict[str, Any]]:
    """:func:`_run` as a Ray task, its training resumed from a checkpoint a killed attempt
    left (:func:`fdm_explorer.sweeps.trial.train_or_resume`): ``(level, run)``."""
    from fdm_explorer.sweeps.trial import train_or_resume

    return level, _run(plan, level, seed, out, progress, command, trainer=train_or_resume)


def _baselines(plan: Plan, level: int) -> dict[str, dict[str, Any]]:
    from fdm_explorer.policies.baselines import BASELINES

    return {name: _evaluate(plan, level, name) for name in BASELINES}


def _run(
    plan: Plan,
    level: int,
    seed: int,
    out: Path,
    progress: bool,
    command: Sequence[str] | None,
    trainer: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    from fdm_explorer.learning.train import train
    from fdm_explorer.policies.agents import load_policy

    train = trainer or train
    run_dir = out / f"level{level}" / f"seed{seed}"
    t0 = time.perf_counter()
    summary = train(
        plan.config(level, seed),
        run_dir,
        progress=progress,
        command=list(command) if command else None,
    )
    train_s = time.perf_counter() - t0
    test = _evaluate(plan, level, "sac", policy=load_policy(run_dir / "best_model.zip", name="sac"))
    best = summary["best"]
    return {
        "seed": seed,
        "run_dir": run_dir.relative_to(out).as_posix(),
        "timesteps": summary["timesteps"],
        "episodes": summary["episodes"],
        "gradient_steps": summary["gradient_steps"],
        "train_s": train_s,
        "train_wall_s": summary["train_wall_s"],
        "eval_wall_s": summary["eval_wall_s"],
        "test_s": test["wall_s"],
        "stopped_early": summary["stopped_early"],
        "best": best,
        "best_validation_tracking": None if best is None else best["tracking_success_rate"],
        "test": test,
    }


def _run_line(level: int, run: dict[str, Any], done: int, total: int) -> str:
    best = run["best"]
    val = (
        "no validation (eval_every 0)"
        if best is None
        else f"best validation tracking success {best['tracking_success_rate']:.1%} at "
        f"{best['timesteps']:,} steps"
    )
    return (
        f"[{done}/{total}] level {level} seed {run['seed']}: {run['timesteps']:,} steps, "
        f"{run['episodes']} episodes, {run['train_s']:.0f} s; {val}; test tracking success "
        f"{run['test']['tracking_success_rate']:.1%}"
    )


def _level_entry(
    plan: Plan,
    level: int,
    out: Path,
    runs: list[dict[str, Any]],
    baselines: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    sac = {key: stats([r["test"][key] for r in runs]) for key, _, _ in TEST_METRICS}
    sac.update({key: stats([r[key] for r in runs]) for key, _, _ in RUN_METRICS})
    entry = {
        "level": level,
        "tau_s": plan.tau_s[level],
        "max_steps": plan.max_steps[level],
        "steps": plan.config(level, 0).total_steps,
        "seeds": list(plan.seeds),
        "runs": runs,
        "sac": sac,
        "baselines": baselines,
        "comparisons": comparisons(sac, baselines, runs),
        "curves": seed_curves([out / r["run_dir"] for r in runs]),
        "figures": _run_figures(plan, level, out, runs),
    }
    entry["best"] = best_per_metric(entry)
    return entry


def comparisons(
    sac: dict[str, Any], baselines: dict[str, dict[str, Any]], runs: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """SAC's mean against each baseline for every test metric: the difference (SAC minus
    baseline), whether SAC is better (by :data:`BETTER`) and on how many seeds."""
    out = []
    for name, b in baselines.items():
        for key, _, _ in TEST_METRICS:
            mean, ref = sac[key]["mean"], b.get(key)
            if mean is None or ref is None:
                continue
            per_seed = [r["test"][key] for r in runs if r["test"][key] is not None]
            out.append(
                {
                    "baseline": name,
                    "metric": key,
                    "sac": mean,
                    "value": ref,
                    "difference": mean - ref,
                    "seeds_better": sum(BETTER[key] * (v - ref) > 0 for v in per_seed),
                    "seeds": len(per_seed),
                }
            )
    return out


def best_per_metric(entry: dict[str, Any]) -> list[dict[str, Any]]:
    """For each :data:`RANKED` metric, the policies with the best value at this level (SAC
    by its mean over seeds; all of them if tied) and SAC's difference to it."""
    out = []
    for key in RANKED:
        values = {"SAC": entry["sac"][key]["mean"]}
        values.update({n: b.get(key) for n, b in entry["baselines"].items()})
        known = {n: v for n, v in values.items() if v is not None}
        if not known:
            continue
        value = max(BETTER[key] * v for v in known.values()) * BETTER[key]
        sac = values["SAC"]
        out.append(
            {
                "metric": key,
                "best": [n for n, v in known.items() if v == value],
                "value": value,
                "sac": sac,
                "difference": None if sac is None else sac - value,
            }
        )
    return out


def paper_comparison(results: dict[str, Any]) -> dict[str, Any] | None:
    """SAC's capture rate (the paper's "success", SPEC §7) and tracking success at the
    paper's level against its 92.92 %; None if that level was not run (yet)."""
    entry = next((e for e in results["levels"] if e["level"] == PAPER_LEVEL), None)
    if entry is None:
        return None
    out: dict[str, Any] = {
        "level": PAPER_LEVEL,
        "reference": PAPER_SUCCESS_RATE,
        "episodes": entry["sac"]["episodes"]["mean"],
        "timesteps": entry["sac"]["timesteps"]["mean"],
    }
    for key in ("capture_rate", "tracking_success_rate"):
        s = entry["sac"][key]
        out[key] = {
            "mean": s["mean"],
            "min": s["min"],
            "max": s["max"],
            "n": s["n"],
            "difference": s["mean"] - PAPER_SUCCESS_RATE,
            "seeds_at_or_above": sum(r["test"][key] >= PAPER_SUCCESS_RATE for r in entry["runs"]),
        }
    return out


def _run_figures(plan: Plan, level: int, out: Path, runs: list[dict[str, Any]]) -> list[str]:
    """:func:`~fdm_explorer.reports.figures.plot_run` of the level's first seed (relative paths);
    none if that run finished no training episode (there is no curve to draw)."""
    from fdm_explorer.reports.figures import plot_run

    run_dir = out / runs[0]["run_dir"]
    if not read_training_episodes(run_dir):
        return []
    paths = plot_run(run_dir, episodes=min(PLOT_EPISODES, plan.episodes), seed=plan.test_seed)
    return [p.relative_to(out).as_posix() for p in paths]


def _curve_figures(results: dict[str, Any], out: Path) -> dict[str, str]:
    from fdm_explorer.reports.plots import plot_seed_bands

    levels = [e for e in results["levels"] if e["curves"] is not None]
    if not levels:
        return {}
    block = results["mar_block_episodes"]
    figures = {}
    for name, ylabel, ref in (
        ("mar", "MAR (mean reward per step)", None),
        ("bha", "BHA (mean behaviour angle / pi)", (0.5, "0.5: no preference")),
    ):
        curves = [
            (
                f"level {e['level']} (tau {e['tau_s']:g} s, {len(e['runs'])} seeds)",
                {"episode": e["curves"]["episode"], **e["curves"][name]},
            )
            for e in levels
        ]
        path = plot_seed_bands(
            curves,
            out / f"{name}_curves.png",
            ylabel,
            reference=ref,
            title=f"SAC training episodes, mean of {block}-episode blocks: "
            "mean over seeds, band min to max",
        )
        figures[name] = path.relative_to(out).as_posix()
    return figures


def write_outputs(results: dict[str, Any], out: Path) -> None:
    """``results.json`` and ``report.md`` into ``out`` (each replaced atomically)."""
    write_results(results, report_markdown(results), out)


def describe(plan: Plan) -> str:
    """One line: what the plan runs and its estimated wall time (for the CLI)."""
    est = plan.estimate_s()
    per = ", ".join(f"level {lv} {plan.config(lv, 0).total_steps:,}" for lv in plan.levels)
    return (
        f"levels {' '.join(map(str, plan.levels))} x {len(plan.seeds)} seeds, "
        f"{plan.total_steps:,} env steps of training ({plan.budget} budget per run: {per}), "
        f"{plan.episodes:,} test episodes per policy"
        + (f", {plan.jobs} runs at a time" if plan.jobs > 1 else "")
        + f"; estimated {_duration(est)} "
        f"(training at ~{TRAIN_STEPS_PER_S:,.0f} env steps/s and evaluations as measured "
        "with the default settings on a 2-core CPU)"
    )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
