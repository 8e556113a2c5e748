"""The paper's experiment (``fdm-explorer reproduce``): SAC trained at each difficulty level
with several seeds, evaluated on held-out episodes beside the random policy and the
guidance baselines, and written up as one Markdown report with its figures.

For each level ``L`` and seed ``s`` (``0 .. seeds - 1``), :func:`fdm_explorer.learning.train.train`
trains the base configuration with ``level=L, seed=s`` and the level's budget into
``OUT/level<L>/seed<s>/`` (a normal run directory). The run's ``best_model.zip`` (chosen
on the validation episodes) then flies ``episodes`` held-out test episodes of
``test_seed``; every policy of :data:`fdm_explorer.policies.baselines.BASELINES` flies the same
episodes once per level. Training episodes fly seeds >= 2**32, validation 2**31 + s, test
seeds are < 2**31: no reported number comes from an episode used for training or model
selection.

``OUT`` holds:

- ``report.md``: command, versions, date, wall time; per level the table of SAC (mean ±
  standard deviation [min, max] over seeds) beside the baselines, the training table and
  a comparison with the paper and the baselines, written from the numbers;
- ``results.json``: everything in the report (the report is :func:`report_markdown` of it);
- ``mar_curves.png``, ``bha_curves.png``: MAR and BHA of the training episodes in blocks
  of 40, every level, mean over seeds with the min-max band (the paper's Figs. 6, 7);
- ``level<L>/seed<first>/figures/``: :func:`fdm_explorer.reports.figures.plot_run` of the first
  seed of each level (trajectories, Fig. 8; map view, Fig. 1).

After each level the report and ``results.json`` are rewritten (marked partial until the
last level is done), so an interrupted experiment keeps what it finished.

Budgets (environment steps per run): :data:`DEFAULT_STEPS` finishes four levels x three
seeds in about half an hour on a 2-core CPU (:meth:`Plan.estimate_s`), one run after the
other; ``jobs=2`` trains two runs side by side, one torch thread each, in about half that.
``paper_scale`` trains :data:`PAPER_EPISODES` episodes' worth of steps per level, as the
paper did.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import LEVELS
from fdm_explorer.learning.train import MAX_STEPS, TrainConfig, config_from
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
#: Most held-out test episodes per policy and level.
MAX_EPISODES = 100_000
#: Test seeds are below the validation seeds (``EVAL_SEED_OFFSET + seed`` = 2**31 + s).
MAX_TEST_SEED = 2**31 - 1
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

#: Test metrics of the tables: key, label, kind (see :func:`fmt`).
TEST_METRICS = (("capture_rate", "capture rate", "rate"),
                ("tracking_success_rate", "tracking success", "rate"),
                ("hold_ratio", "hold ratio", "ratio"),
                ("time_to_capture_s", "time to capture [s]", "time"),
                ("mean_distance_m", "mean distance [m]", "distance"),
                ("mar", "MAR", "ratio"),
                ("bha_mean", "BHA", "ratio"))
#: Training figures of a run: key, label, kind.
RUN_METRICS = (("timesteps", "env steps", "count"),
               ("episodes", "training episodes", "count"),
               ("train_s", "training wall [s]", "wall"),
               ("test_s", "test wall [s]", "time"),
               ("best_validation_tracking", "best validation tracking success", "rate"))
#: +1: higher is better, -1: lower is better (BHA: lower is more toward the target). Hold
#: ratio and time to capture count only captured episodes (a policy that captures once,
#: early, would "win"): they are compared seed by seed but not ranked.
BETTER = {"capture_rate": 1, "tracking_success_rate": 1, "hold_ratio": 1,
          "time_to_capture_s": -1, "mean_distance_m": -1, "mar": 1, "bha_mean": -1}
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
        threads = 1 if self.jobs > 1 and self.base.torch_threads == 0 else \
            self.base.torch_threads
        return self.base.replace(level=level, seed=seed, steps=self.steps[level],
                                 torch_threads=threads)

    @property
    def total_steps(self) -> int:
        """Environment steps of all runs (each rounded up to whole batch steps)."""
        return sum(self.config(lv, 0).total_steps for lv in self.levels) * len(self.seeds)

    def estimate_s(self) -> float:
        """Wall-clock estimate [s] from the throughputs of the default settings on a 2-core
        CPU (:data:`TRAIN_STEPS_PER_S` and the evaluation rates); other settings (larger
        networks, more gradient steps, JSBSim) take longer."""
        test = sum(self.episodes * self.max_steps[lv] for lv in self.levels)
        runs = (self.total_steps / TRAIN_STEPS_PER_S + len(self.seeds) * test
                / SAC_EVAL_STEPS_PER_S + len(self.seeds) * len(self.levels) * RUN_OVERHEAD_S)
        return runs / self.jobs + _n_baselines() * test / BASELINE_STEPS_PER_S

    def to_dict(self) -> dict[str, Any]:
        default = TrainConfig()
        base = self.base.to_dict()
        changed = {k: v for k, v in base.items() if k not in PER_RUN_SETTINGS
                   and v != default.to_dict()[k]}
        return {"levels": list(self.levels), "seeds": list(self.seeds), "budget": self.budget,
                "steps": {str(k): self.config(k, 0).total_steps for k in self.levels},
                "total_steps": self.total_steps, "episodes": self.episodes,
                "test_seed": self.test_seed, "jobs": self.jobs,
                "estimate_s": self.estimate_s(),
                "config": {k: v for k, v in base.items() if k not in PER_RUN_SETTINGS},
                "changed": changed}


def _n_baselines() -> int:
    from fdm_explorer.policies.baselines import BASELINES

    return len(BASELINES)


def _int_ok(value: Any, lo: int, hi: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi


def make_plan(base: TrainConfig | None = None, *, levels: Sequence[int] = (1, 2, 3, 4),
              seeds: int = 3, steps: int | None = None, paper_scale: bool = False,
              episodes: int = 1000, test_seed: int = 0, jobs: int = 1) -> Plan:
    """Check the experiment's settings (one-line ``ValueError`` for the first bad one) and
    fix the budget: ``steps`` for every level, else ``paper_scale`` (``PAPER_EPISODES`` x
    the level's steps per episode), else :data:`DEFAULT_STEPS`. ``base``'s level, seed
    and steps are replaced per run; it may not set ``cycle_s`` (each level flies its own).
    ``jobs`` runs train side by side (at most one per CPU core)."""
    from fdm_explorer.evaluation.runner import resolve

    base = base or config_from()
    allowed = [int(k) for k in LEVELS]
    levels = list(levels)
    bad = [lv for lv in levels if not _int_ok(lv, min(allowed), max(allowed))]
    if not levels or bad or len(set(levels)) != len(levels):
        raise ValueError(f"levels {' '.join(map(str, levels)) or '(none)'}: give one or more "
                         f"of {', '.join(LEVELS)}, each once")
    if not _int_ok(seeds, 1, MAX_SEEDS):
        raise ValueError(f"seeds {seeds!r} must be an integer in [1, {MAX_SEEDS}]")
    if steps is not None and paper_scale:
        raise ValueError("steps and paper_scale both set the budget: give one of them")
    if steps is not None and not _int_ok(steps, 1, MAX_STEPS):
        raise ValueError(f"steps {steps!r} must be an integer in [1, {MAX_STEPS:,}]")
    if not _int_ok(episodes, 1, MAX_EPISODES):
        raise ValueError(f"episodes {episodes!r} must be an integer in [1, {MAX_EPISODES:,}]")
    if not _int_ok(test_seed, 0, MAX_TEST_SEED):
        raise ValueError(f"test seed {test_seed!r} must be an integer in [0, {MAX_TEST_SEED}] "
                         "(below the validation seeds 2**31 + seed)")
    cores = os.cpu_count() or 1
    if not _int_ok(jobs, 1, cores):
        raise ValueError(f"jobs {jobs!r} must be an integer in [1, {cores}] (one run per CPU "
                         "core at most)")
    if base.cycle_s is not None:
        raise ValueError(f"training setting cycle_s = {base.cycle_s!r}: reproduce flies each "
                         "level's own operating cycle; leave cycle_s unset")
    if base.eval_seed is not None and base.eval_seed == test_seed:
        raise ValueError(f"training setting eval_seed = {base.eval_seed} is the test seed: "
                         "model selection and the reported test would fly the same episodes")
    tau, max_steps = {}, {}
    for lv in levels:
        sc, _ = resolve(base.dynamics, lv, base.target, None, base.aircraft, base.scenario,
                        base.boundary)
        tau[lv], max_steps[lv] = sc.episode.cycle_s, sc.episode.max_steps
    if steps is not None:
        per, budget = {lv: steps for lv in levels}, "steps"
    elif paper_scale:
        per, budget = {lv: PAPER_EPISODES * max_steps[lv] for lv in levels}, "paper-scale"
    else:
        per, budget = {lv: DEFAULT_STEPS[lv] for lv in levels}, "default"
    too_many = [lv for lv in levels if per[lv] > MAX_STEPS]
    if too_many:
        raise ValueError(f"level {too_many[0]}: {per[too_many[0]]:,} steps per run, more than "
                         f"a run may take ({MAX_STEPS:,})")
    return Plan(base=base, levels=tuple(levels), seeds=tuple(range(seeds)), steps=per,
                budget=budget, episodes=episodes, test_seed=test_seed, tau_s=tau,
                max_steps=max_steps, jobs=jobs)


def default_out_dir(root: Path = Path("runs")) -> Path:
    """``runs/reproduce``, or ``runs/reproduce-2``, ``-3``... when that one holds files."""
    path, k = root / "reproduce", 1
    while path.exists() and (not path.is_dir() or any(path.iterdir())):
        k += 1
        path = root / f"reproduce-{k}"
    return path


def run_header(command: Sequence[str] | None) -> dict[str, Any]:
    """The first keys of a study's ``results.json``: the command line, when, the package
    versions and the machine."""
    return {"command": shlex.join(command) if command else None,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "versions": _versions(),
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform()}}


def check_out_dir(out_dir: str | Path) -> Path:
    """The output folder must not exist yet or be empty (one-line ``ValueError``)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out-dir {str(out)!r} is a file, not a directory")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"--out-dir {str(out)!r} is not empty: name a new or empty folder "
                         "(its runs and report would be mixed with these)")
    return out


# --------------------------------------------------------------------------- running


def _evaluate(plan: Plan, level: int, name: str, policy: Any = None) -> dict[str, Any]:
    from fdm_explorer.evaluation.runner import evaluate

    b = plan.base
    t0 = time.perf_counter()
    s = evaluate(name, dynamics=b.dynamics, level=level, target=b.target,
                 episodes=plan.episodes, seed=plan.test_seed, scenario=b.scenario,
                 aircraft=b.aircraft, boundary=b.boundary, policy=policy)
    s.pop("mar_blocks", None)
    s["wall_s"] = time.perf_counter() - t0
    return s


def _versions() -> dict[str, str]:
    from fdm_explorer.learning.train import versions

    return versions()


def reproduce(plan: Plan, out_dir: str | Path, *, progress: bool = False,
              command: Sequence[str] | None = None,
              log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run ``plan`` into ``out_dir`` (new or empty) and write its report; returns the
    results (what ``results.json`` holds). ``log`` gets one line per finished run.

    With ``plan.jobs`` > 1 the runs train in that many worker processes (no progress
    bars); the report is written as soon as all runs of the next level are done. A
    failing run or Ctrl-C stops the runs in progress (their run directories keep their
    last checkpoints)."""
    out = check_out_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict[str, Any] = {
        **run_header(command),
        "plan": plan.to_dict(),
        "paper": {"level": PAPER_LEVEL, "success_rate": PAPER_SUCCESS_RATE,
                  "episodes": PAPER_EPISODES},
        "mar_block_episodes": MAR_BLOCK_EPISODES,
        "complete": False, "levels": [],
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
            results["levels"].append(_level_entry(plan, lv, out, [runs[(lv, sd)] for sd
                                                                   in plan.seeds],
                                                   _baselines(plan, lv)))
            results["complete"] = len(results["levels"]) == len(plan.levels)
            results["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            results["wall_s"] = time.perf_counter() - t0
            results["paper_comparison"] = paper_comparison(results)
            results["figures"] = _curve_figures(results, out)
            write_outputs(results, out)

    if plan.jobs == 1:
        for level, seed in tasks:
            finished(level, _run(plan, level, seed, out, progress, command))
        return results
    import multiprocessing

    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the figures flown here share the cores with the workers
    # spawn: fresh workers (torch's and numba's threads do not survive a fork); they ignore
    # Ctrl-C, which stops them here (terminate), as does a failing run
    pool = multiprocessing.get_context("spawn").Pool(plan.jobs, initializer=_ignore_sigint)
    try:
        args = [(plan, level, seed, out, False, command) for level, seed in tasks]
        for level, run in pool.imap_unordered(_run_task, args):
            finished(level, run)
        pool.close()
    finally:
        pool.terminate()
        pool.join()
        torch.set_num_threads(threads)
    return results


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_task(args: tuple[Any, ...]) -> tuple[int, dict[str, Any]]:
    """:func:`_run` in a worker process: ``(level, run)``."""
    return args[1], _run(*args)


def _baselines(plan: Plan, level: int) -> dict[str, dict[str, Any]]:
    from fdm_explorer.policies.baselines import BASELINES

    return {name: _evaluate(plan, level, name) for name in BASELINES}


def _run(plan: Plan, level: int, seed: int, out: Path, progress: bool,
         command: Sequence[str] | None) -> dict[str, Any]:
    from fdm_explorer.learning.train import train
    from fdm_explorer.policies.agents import AgentPolicy, load_agent

    run_dir = out / f"level{level}" / f"seed{seed}"
    t0 = time.perf_counter()
    summary = train(plan.config(level, seed), run_dir, progress=progress,
                    command=list(command) if command else None)
    train_s = time.perf_counter() - t0
    test = _evaluate(plan, level, "sac",
                     policy=AgentPolicy(load_agent(run_dir / "best_model.zip")))
    best = summary["best"]
    return {"seed": seed, "run_dir": run_dir.relative_to(out).as_posix(),
            "timesteps": summary["timesteps"], "episodes": summary["episodes"],
            "gradient_steps": summary["gradient_steps"], "train_s": train_s,
            "train_wall_s": summary["train_wall_s"], "eval_wall_s": summary["eval_wall_s"],
            "test_s": test["wall_s"], "stopped_early": summary["stopped_early"],
            "best": best,
            "best_validation_tracking": None if best is None else best["tracking_success_rate"],
            "test": test}


def _run_line(level: int, run: dict[str, Any], done: int, total: int) -> str:
    best = run["best"]
    val = ("no validation (eval_every 0)" if best is None else
           f"best validation tracking success {best['tracking_success_rate']:.1%} at "
           f"{best['timesteps']:,} steps")
    return (f"[{done}/{total}] level {level} seed {run['seed']}: {run['timesteps']:,} steps, "
            f"{run['episodes']} episodes, {run['train_s']:.0f} s; {val}; test tracking success "
            f"{run['test']['tracking_success_rate']:.1%}")


def stats(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sample standard deviation (None for one value), min, max and count of the
    values that are not None; ``values`` as given."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0,
                "values": list(values)}
    return {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=1)) if len(v) > 1 else None,
            "min": min(v), "max": max(v), "n": len(v), "values": list(values)}


def _level_entry(plan: Plan, level: int, out: Path, runs: list[dict[str, Any]],
                 baselines: dict[str, dict[str, Any]]) -> dict[str, Any]:
    sac = {key: stats([r["test"][key] for r in runs]) for key, _, _ in TEST_METRICS}
    sac.update({key: stats([r[key] for r in runs]) for key, _, _ in RUN_METRICS})
    entry = {"level": level, "tau_s": plan.tau_s[level], "max_steps": plan.max_steps[level],
             "steps": plan.config(level, 0).total_steps, "seeds": list(plan.seeds),
             "runs": runs, "sac": sac, "baselines": baselines,
             "comparisons": comparisons(sac, baselines, runs),
             "curves": seed_curves([out / r["run_dir"] for r in runs]),
             "figures": _run_figures(plan, level, out, runs)}
    entry["best"] = best_per_metric(entry)
    return entry


def comparisons(sac: dict[str, Any], baselines: dict[str, dict[str, Any]],
                runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """SAC's mean against each baseline for every test metric: the difference (SAC minus
    baseline), whether SAC is better (by :data:`BETTER`) and on how many seeds."""
    out = []
    for name, b in baselines.items():
        for key, _, _ in TEST_METRICS:
            mean, ref = sac[key]["mean"], b.get(key)
            if mean is None or ref is None:
                continue
            per_seed = [r["test"][key] for r in runs if r["test"][key] is not None]
            out.append({"baseline": name, "metric": key, "sac": mean, "value": ref,
                        "difference": mean - ref,
                        "seeds_better": sum(BETTER[key] * (v - ref) > 0 for v in per_seed),
                        "seeds": len(per_seed)})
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
        out.append({"metric": key, "best": [n for n, v in known.items() if v == value],
                    "value": value, "sac": sac,
                    "difference": None if sac is None else sac - value})
    return out


def paper_comparison(results: dict[str, Any]) -> dict[str, Any] | None:
    """SAC's capture rate (the paper's "success", SPEC §7) and tracking success at the
    paper's level against its 92.92 %; None if that level was not run (yet)."""
    entry = next((e for e in results["levels"] if e["level"] == PAPER_LEVEL), None)
    if entry is None:
        return None
    out: dict[str, Any] = {"level": PAPER_LEVEL, "reference": PAPER_SUCCESS_RATE,
                           "episodes": entry["sac"]["episodes"]["mean"],
                           "timesteps": entry["sac"]["timesteps"]["mean"]}
    for key in ("capture_rate", "tracking_success_rate"):
        s = entry["sac"][key]
        out[key] = {"mean": s["mean"], "min": s["min"], "max": s["max"], "n": s["n"],
                    "difference": s["mean"] - PAPER_SUCCESS_RATE,
                    "seeds_at_or_above": sum(r["test"][key] >= PAPER_SUCCESS_RATE
                                             for r in entry["runs"])}
    return out


def _read_training_episodes(run_dir: Path) -> list[dict[str, Any]]:
    from fdm_explorer.reports.figures import read_episodes

    path = run_dir / "episodes.jsonl"
    if not path.is_file() or path.stat().st_size == 0:
        return []
    return read_episodes(run_dir)


def seed_curves(run_dirs: Sequence[Path]) -> dict[str, Any] | None:
    """MAR and BHA of the training episodes of runs (seeds) in blocks of
    :data:`MAR_BLOCK_EPISODES`, over the first ``n`` episodes of every run (``n`` the fewest
    any run finished; the last block may be shorter): at each block's last episode
    (``episode``, 1-based) the mean, min and max over runs. None if a run finished none."""
    from fdm_explorer.sim.metrics import mar_blocks

    eps = [_read_training_episodes(Path(d)) for d in run_dirs]
    n = min(len(e) for e in eps)
    if n == 0:
        return None
    ends = [min(i + MAR_BLOCK_EPISODES, n) for i in range(0, n, MAR_BLOCK_EPISODES)]
    curves: dict[str, Any] = {"episode": ends, "episodes_per_seed": n}
    for name, key in (("mar", "mean_reward"), ("bha", "bha_mean")):
        blocks = np.array([mar_blocks([e[key] for e in seed_eps[:n]]) for seed_eps in eps])
        curves[name] = {"mean": blocks.mean(axis=0).tolist(), "min": blocks.min(axis=0).tolist(),
                        "max": blocks.max(axis=0).tolist()}
    return curves


def _run_figures(plan: Plan, level: int, out: Path, runs: list[dict[str, Any]]) -> list[str]:
    """:func:`~fdm_explorer.reports.figures.plot_run` of the level's first seed (relative paths);
    none if that run finished no training episode (there is no curve to draw)."""
    from fdm_explorer.reports.figures import plot_run

    run_dir = out / runs[0]["run_dir"]
    if not _read_training_episodes(run_dir):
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
    for name, ylabel, ref in (("mar", "MAR (mean reward per step)", None),
                              ("bha", "BHA (mean behaviour angle / pi)", (0.5, "0.5: no "
                                                                          "preference"))):
        curves = [(f"level {e['level']} (tau {e['tau_s']:g} s, {len(e['runs'])} seeds)",
                   {"episode": e["curves"]["episode"], **e["curves"][name]}) for e in levels]
        path = plot_seed_bands(curves, out / f"{name}_curves.png", ylabel, reference=ref,
                               title=f"SAC training episodes, mean of {block}-episode blocks: "
                                     "mean over seeds, band min to max")
        figures[name] = path.relative_to(out).as_posix()
    return figures


# --------------------------------------------------------------------------- the report


def fmt(kind: str, value: float | None) -> str:
    """A value as the report writes it: ``rate`` in % (1 decimal), ``ratio`` 3 decimals,
    ``time`` 1 decimal, ``distance``/``count`` whole with thousands separators, ``wall``
    whole seconds; ``n/a`` for None."""
    if value is None:
        return "n/a"
    return {"rate": f"{100.0 * value:.1f} %", "ratio": f"{value:.3f}", "time": f"{value:.1f}",
            "distance": f"{value:,.0f}", "count": f"{value:,.0f}",
            "wall": f"{value:.0f}"}[kind]


def _spread(kind: str, s: dict[str, Any]) -> str:
    """``mean ± std [min, max]`` (rates: the spread in percentage points)."""
    if s["n"] == 0:
        return "n/a"
    if s["n"] == 1:
        return fmt(kind, s["mean"])
    unit = {"rate": 100.0}.get(kind, 1.0)
    digits = {"rate": 1, "ratio": 3, "time": 1}.get(kind, 0)
    def num(x: float) -> str:
        return f"{unit * x:,.{digits}f}"

    return f"{fmt(kind, s['mean'])} ± {num(s['std'])} [{num(s['min'])}, {num(s['max'])}]"


def _pp(diff: float) -> str:
    return f"{abs(100.0 * diff):.1f} pp"


def _relation(diff: float, kind: str) -> str:
    """'above'/'below'/'equal to' as the report's rounding shows the difference."""
    shown = round(100.0 * diff, 1) if kind == "rate" else round(diff, 3)
    return "above" if shown > 0 else "below" if shown < 0 else "equal to"


def _labels() -> dict[str, tuple[str, str]]:
    return {k: (label, kind) for k, label, kind in TEST_METRICS + RUN_METRICS}


def _level_section(e: dict[str, Any]) -> list[str]:
    lv, n = e["level"], len(e["runs"])
    lines = [f"## Level {lv} (tau {e['tau_s']:g} s, {e['max_steps']:,} steps per episode)", ""]
    head = [label for _, label, _ in TEST_METRICS] + ["env steps", "training wall [s]"]
    lines += ["| policy | " + " | ".join(head) + " |", "|---|" + "---:|" * len(head)]
    sac = e["sac"]
    cells = [_spread(kind, sac[key]) for key, _, kind in TEST_METRICS]
    cells += [_spread("count", sac["timesteps"]), _spread("wall", sac["train_s"])]
    lines.append(f"| SAC ({n} seed{'s' if n > 1 else ''}) | " + " | ".join(cells) + " |")
    for name, b in e["baselines"].items():
        cells = [fmt(kind, b.get(key)) for key, _, kind in TEST_METRICS] + ["-", "-"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    test = e["runs"][0]["test"]
    lines += ["", f"Held-out test: {test['episodes']:,} episodes of seed {test['seed']} per "
              "policy, the same episodes for every policy. SAC: mean ± standard deviation "
              "[min, max] over seeds (rates in %, their spread in percentage points); "
              "training wall: the whole training run, its validation included.", ""]
    head = [label for _, label, _ in RUN_METRICS] + ["test tracking success",
                                                      "test capture rate"]
    lines += ["| seed | " + " | ".join(head) + " |", "|---:|" + "---:|" * len(head)]
    for r in e["runs"]:
        cells = [fmt(kind, r[key]) for key, _, kind in RUN_METRICS]
        cells += [fmt("rate", r["test"]["tracking_success_rate"]),
                  fmt("rate", r["test"]["capture_rate"])]
        lines.append(f"| [{r['seed']}]({r['run_dir']}/) | " + " | ".join(cells) + " |")
    lines.append("")
    if e["figures"]:
        first = e["runs"][0]
        lines.append(f"Seed {first['seed']}'s model on the first test episodes: "
                     + ", ".join(f"[{Path(p).stem}]({p})" for p in e["figures"]))
        lines += [""] + [f"![{Path(p).stem}]({p})" for p in e["figures"]
                         if Path(p).stem in ("trajectories", "map")] + [""]
    else:
        lines += ["No figures of this level's runs: its first seed finished no training "
                  "episode.", ""]
    return lines


def _vs_baselines(e: dict[str, Any]) -> list[str]:
    labels = _labels()
    lines = []
    for key in ("tracking_success_rate", "capture_rate"):
        label, kind = labels[key]
        rows = [c for c in e["comparisons"] if c["metric"] == key]
        if not rows:
            continue
        parts = []
        for c in rows:
            rel = _relation(c["difference"], kind)
            gap = "" if rel == "equal to" else f"{_pp(c['difference'])} "
            parts.append(f"{gap}{rel} {c['baseline']} ({fmt(kind, c['value'])}; better on "
                         f"{c['seeds_better']} of {c['seeds']} seeds)")
        lines.append(f"  - SAC's {label}, {fmt(kind, rows[0]['sac'])}, is " + ", ".join(parts)
                     + ".")
    return lines


def _comparison_section(results: dict[str, Any]) -> list[str]:
    labels = _labels()
    lines = ["## Comparison (written from the numbers above)", "", "### With the paper", ""]
    pc = results["paper_comparison"]
    paper = results["paper"]
    ref = f"{100.0 * paper['success_rate']:.2f} %"  # as the paper prints it
    if pc is None:
        lines.append(f"Level {paper['level']}, the paper's, was not run: no comparison with "
                     f"its {ref}.")
    else:
        text = (f"The paper reports a success rate above {ref} at level {pc['level']} after "
                f"{paper['episodes']:,} training episodes. Here SAC trained "
                f"{fmt('count', pc['timesteps'])} env steps "
                f"({fmt('count', pc['episodes'])} training episodes, mean over seeds) per "
                "seed at that level.")
        for key, what in (("capture_rate", "capture rate (the paper's \"success\": the "
                                           "target reached within the capture distance)"),
                          ("tracking_success_rate", "stricter tracking success (captured, "
                                                    "and still in track at the end and for "
                                                    "the required share of the time since)")):
            s = pc[key]
            rng = (f" (mean of {s['n']} seeds, range {fmt('rate', s['min'])} to "
                   f"{fmt('rate', s['max'])})" if s["n"] > 1 else "")
            rel = _relation(s["difference"], "rate")
            gap = "" if rel == "equal to" else f"{_pp(s['difference'])} "
            text += (f" Its {what} is {fmt('rate', s['mean'])}{rng}, {gap}{rel} {ref}; "
                     f"{s['seeds_at_or_above']} of {s['n']} seeds reach {ref}.")
        lines.append(text)
    lines += ["", "### With the baselines", ""]
    for e in results["levels"]:
        lines.append(f"- Level {e['level']} (tau {e['tau_s']:g} s):")
        lines += _vs_baselines(e)
    lines += ["", "Best policy per metric (SAC by its mean over seeds; lower is better for "
              "the mean distance and BHA, higher for the others):", "",
              "| level | metric | best | its value | SAC | SAC - best |",
              "|---:|---|---|---:|---:|---:|"]
    for e in results["levels"]:
        for b in e["best"]:
            label, kind = labels[b["metric"]]
            diff = b["difference"]
            d = "n/a" if diff is None else (f"{100.0 * diff:+.1f} pp" if kind == "rate"
                                            else f"{diff:+.3f}" if kind == "ratio"
                                            else f"{diff:+,.1f}" if kind == "time"
                                            else f"{diff:+,.0f}")
            lines.append(f"| {e['level']} | {label} | {', '.join(b['best'])} | "
                         f"{fmt(kind, b['value'])} "
                         f"| {fmt(kind, b['sac'])} | {d} |")
    wins: dict[str, list[str]] = {}
    for e in results["levels"]:
        b = next((b for b in e["best"] if b["metric"] == "tracking_success_rate"), None)
        if b is not None:
            wins.setdefault(" and ".join(b["best"]), []).append(str(e["level"]))
    if wins:
        lines += ["", "Highest tracking success: " + "; ".join(
            f"{who} at level{'s' if len(lv) > 1 else ''} {', '.join(lv)}"
            for who, lv in wins.items()) + "."]
    return lines + [""]


def report_markdown(results: dict[str, Any]) -> str:
    """The report of ``results`` (what :func:`reproduce` returns / ``results.json``)."""
    plan = results["plan"]
    v = results["versions"]
    m = results["machine"]
    done = [e["level"] for e in results["levels"]]
    lines = ["# SAC on the Explorer tracking task: the paper's experiment", ""]
    if results["command"]:
        lines += ["```", results["command"], "```", ""]
    lines += [f"Started {results['created']}, finished {results.get('finished', '-')}; "
              f"wall time {results.get('wall_s', 0.0):,.0f} s on {m['cpus']} CPUs "
              f"({m['platform']}); estimated beforehand {plan['estimate_s']:,.0f} s.", "",
              "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".", ""]
    if not results["complete"]:
        lines += [f"**Partial report: level{'s' if len(done) > 1 else ''} "
                  f"{', '.join(map(str, done))} of {', '.join(map(str, plan['levels']))} "
                  "done.**", ""]
    budget = {"default": "the default budget", "paper-scale": "the paper's budget "
              f"({results['paper']['episodes']:,} episodes' worth of steps per level)",
              "steps": "--steps"}[plan["budget"]]
    changed = ", ".join(f"{k} {json.dumps(val)}" for k, val in plan["changed"].items())
    lines += [f"Setup: at each level, {len(plan['seeds'])} SAC runs (seeds "
              f"{', '.join(map(str, plan['seeds']))}) of "
              + ", ".join(f"{plan['steps'][str(lv)]:,} (level {lv})" for lv in plan["levels"])
              + f" env steps ({budget}), {plan['total_steps']:,} in all; the project's "
              "training settings" + (f" except {changed}" if changed else "")
              + " (each run's config.toml has them all)"
              + (f"; {plan['jobs']} runs at a time, one torch thread each" if plan["jobs"] > 1
                 else "")
              + ". Each run keeps its best model on "
              "the validation episodes, which then flies the held-out test episodes that "
              "every baseline flies too.", ""]
    lines += ["## Summary", "", "| level | tau [s] | SAC tracking success | SAC capture rate "
              "| best baseline (tracking success) |", "|---:|---:|---:|---:|---|"]
    for e in results["levels"]:
        name, b = max(e["baselines"].items(), key=lambda kv: kv[1]["tracking_success_rate"])
        lines.append(f"| {e['level']} | {e['tau_s']:g} | "
                     f"{_spread('rate', e['sac']['tracking_success_rate'])} | "
                     f"{_spread('rate', e['sac']['capture_rate'])} | {name} "
                     f"({fmt('rate', b['tracking_success_rate'])}) |")
    lines.append("")
    figs = results.get("figures") or {}
    if figs:
        block = results["mar_block_episodes"]
        lines += [f"Training curves (mean of {block}-episode blocks, every level; line: mean "
                  "over seeds, band: min to max), as the paper's MAR and BHA figures:", ""]
        lines += [f"![{name}]({path})" for name, path in figs.items()] + [""]
    for e in results["levels"]:
        lines += _level_section(e)
    lines += _comparison_section(results)
    lines += ["All numbers above are in [results.json](results.json); each run directory "
              "holds its configuration, training log, evaluations, models and TensorBoard "
              "events.", ""]
    return "\n".join(lines)


def write_results(results: dict[str, Any], report: str, out: Path) -> None:
    """``results.json`` (``results``) and ``report.md`` (``report``) into ``out``, each
    replaced atomically."""
    from fdm_explorer.files import atomic_write_text, dumps

    for name, text in (("results.json", dumps(results, indent=1)), ("report.md", report)):
        atomic_write_text(out / name, text + ("\n" if not text.endswith("\n") else ""))


def write_outputs(results: dict[str, Any], out: Path) -> None:
    """``results.json`` and ``report.md`` into ``out`` (each replaced atomically)."""
    write_results(results, report_markdown(results), out)


def describe(plan: Plan) -> str:
    """One line: what the plan runs and its estimated wall time (for the CLI)."""
    est = plan.estimate_s()
    per = ", ".join(f"level {lv} {plan.config(lv, 0).total_steps:,}" for lv in plan.levels)
    return (f"levels {' '.join(map(str, plan.levels))} x {len(plan.seeds)} seeds, "
            f"{plan.total_steps:,} env steps of training ({plan.budget} budget per run: {per}), "
            f"{plan.episodes:,} test episodes per policy"
            + (f", {plan.jobs} runs at a time" if plan.jobs > 1 else "")
            + f"; estimated {_duration(est)} "
            f"(training at ~{TRAIN_STEPS_PER_S:,.0f} env steps/s and evaluations as measured "
            "with the default settings on a 2-core CPU)")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"

