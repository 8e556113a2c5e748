"""Wall-clock to a trained agent: SB3's SAC defaults against the project's, in one run.

Trains from scratch, on the same seeds and the same held-out validation episodes, with

- ``sb3-defaults``: stable-baselines3's SAC defaults (one env, one gradient step per env
  step, 2 x 256, Adam 3e-4, 1e6 buffer; ``fdm_explorer/learning/hyperparams/sb3-defaults.toml``);
- ``project``: ``fdm_explorer.learning.train.TrainConfig()`` (32 envs batched by the native vector
  env, 2 gradient steps per batch step, 2 x 128, Adam 1e-3),

evaluating both every ``--eval-every`` env steps on ``--eval-episodes`` held-out episodes,
and stops each run when the held-out tracking-success rate first reaches ``--bar`` (or at
``--max-wall`` seconds of training). Prints for each: env-steps/s, gradient steps/s, the
training wall-clock (and this process's CPU time in it: the figure to compare on a shared
machine) and the env steps until the bar was first reached, and the ratio of the two.
Wall-clock counts training only (the evaluations are the measurement, not the method); it
is resolved to one evaluation interval.

Usage: ``python scripts/benchmarks/bench_train.py [--level 3] [--seeds 0] [--bar 0.95]
[--max-wall 1800] [--arms sb3-defaults project project-overlapped] [--json-out PATH]``.
``project-overlapped`` is ``project`` with ``collection = "overlapped"`` (issue 29: the same
env steps to the bar within the seeds' spread?). ``lean`` is ``project`` with ``sac_update =
"lean"`` (the same gradient steps, less work each); ``lean-utd32`` that with 1 gradient step
per batch step (update-to-data 1/32), ``lean-64envs`` with 64 envs per batch step,
``lean-64net`` with 2 x 64 networks, ``lean-bs128`` with 128-transition minibatches,
``lean-64net-bs128`` both, and ``fast`` the shipped hyper-parameter file of that recipe
(``fdm-explorer train --config fast``; issue 29 item 5: <= 0.5x project's wall-clock to the
bar). Arms run in the order given, each seed in
turn: ``--arms project lean-utd32 project lean-utd32`` alternates them under the same load,
and each ``lean*`` arm's wall-clock to the bar is printed against ``project``'s, by
alternation (the i-th run of one against the i-th of the other) and as means.
Aim (issue 7): the project's settings reach 0.95 at level 3 in under 5 minutes on a 2-core
machine, at least 2x sooner than SB3's defaults.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from fdm_explorer.learning import train as training


def shipped_changes(name: str) -> dict[str, Any]:
    """The settings a shipped hyper-parameter file (``--config NAME``) changes from the
    defaults, read as ``fdm-explorer train`` reads it."""
    cfg, base = training.load_config(name).to_dict(), training.TrainConfig().to_dict()
    return {k: v for k, v in cfg.items() if v != base[k]}


ARMS = {
    "sb3-defaults": training.SB3_DEFAULTS,
    "project": {},
    "project-overlapped": {"collection": "overlapped"},
    # issue 29 item 5: the kinematic learner at <= 0.5x project's wall-clock to the bar
    "lean": {"sac_update": "lean"},
    "lean-utd32": {"sac_update": "lean", "gradient_steps": 1},
    "lean-64envs": {"sac_update": "lean", "n_envs": 64},
    "lean-64net": {"sac_update": "lean", "net_arch": (64, 64)},
    "lean-bs128": {"sac_update": "lean", "batch_size": 128},
    "lean-64net-bs128": {"sac_update": "lean", "net_arch": (64, 64), "batch_size": 128},
    "lean-64net-utd32": {"sac_update": "lean", "net_arch": (64, 64), "gradient_steps": 1},
    "lean-64net-bs128-64envs": {
        "sac_update": "lean",
        "net_arch": (64, 64),
        "batch_size": 128,
        "n_envs": 64,
    },
    # the shipped hyper-parameter file (fdm-explorer train --config fast)
    "fast": shipped_changes("fast"),
}
#: The arms whose wall-clock to the bar is compared with ``project``'s (issue 29 item 5).
AGAINST_PROJECT = tuple(a for a in ARMS if a.startswith("lean") or a == "fast")
#: The arms run when --arms is not given (project-overlapped: issue 29's comparison).
DEFAULT_ARMS = ["sb3-defaults", "project"]


def run_arm(
    name: str, seed: int, args: argparse.Namespace, root: Path, run: int = 0
) -> dict[str, Any]:
    cfg = training.config_from(
        **ARMS[name],
        level=args.level,
        seed=seed,
        steps=args.max_steps,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        eval_seed=training.EVAL_SEED_OFFSET + 7_000 + seed,
        checkpoint_every=0,
        stop_tracking=args.bar,
        max_wall_s=args.max_wall,
        log_every=args.eval_every,
    )
    t0 = time.perf_counter()
    res = training.train(cfg, root / f"{name}-seed{seed}-{run}")  # (an arm may come twice)
    wall = time.perf_counter() - t0
    hit = next((e for e in res["evaluations"] if e["tracking_success_rate"] >= args.bar), None)
    best = max(res["evaluations"], key=lambda e: e["tracking_success_rate"])
    return {
        "arm": name,
        "seed": seed,
        "reached": hit is not None,
        "wall_to_bar_s": hit["train_wall_s"] if hit else None,
        "cpu_to_bar_s": hit.get("train_cpu_s") if hit else None,
        "steps_to_bar": hit["timesteps"] if hit else None,
        "env_steps_per_s": res["timesteps"] / res["train_wall_s"],
        "grad_steps_per_s": res["gradient_steps"] / res["train_wall_s"],
        "timesteps": res["timesteps"],
        "gradient_steps": res["gradient_steps"],
        "train_wall_s": res["train_wall_s"],
        "train_cpu_s": res.get("train_cpu_s"),
        "process_wall_s": wall,
        "best_tracking": best["tracking_success_rate"],
        "best_at_steps": best["timesteps"],
        "config": cfg.to_dict(),
    }


def _fmt_s(v: float | None, bound: float | None = None) -> str:
    if v is None:
        return f"> {bound:.0f} s (not reached)" if bound is not None else "n/a"
    return f"{v:.0f} s"


def against_project(rows: list[dict[str, Any]], arm: str) -> str:
    """``arm``'s wall-clock to the bar against ``project``'s: each pair of runs in the order
    they ran (the same seed, the same stretch of machine load), then the means."""
    mine = [r for r in rows if r["arm"] == arm]
    base = [r for r in rows if r["arm"] == "project"]
    pairs = []
    for m, b in zip(mine, base, strict=False):
        if m["wall_to_bar_s"] is None or b["wall_to_bar_s"] is None:
            pairs.append(f"seed {m['seed']}: not both reached")
        else:
            pairs.append(
                f"seed {m['seed']}: {m['wall_to_bar_s'] / b['wall_to_bar_s']:.2f}x "
                f"({m['wall_to_bar_s']:.0f} s / {b['wall_to_bar_s']:.0f} s; CPU "
                f"{m['cpu_to_bar_s'] / b['cpu_to_bar_s']:.2f}x; env steps "
                f"{m['steps_to_bar']:,} / {b['steps_to_bar']:,})"
            )
    walls = [r["wall_to_bar_s"] for r in mine + base]
    if None in walls or not mine or not base:
        per = (
            [r["train_cpu_s"] / r["timesteps"] for r in mine],
            [r["train_cpu_s"] / r["timesteps"] for r in base],
        )
        mean = (
            "means: not all reached; training CPU per env step "
            f"{1e3 * statistics.fmean(per[0]):.3f} / {1e3 * statistics.fmean(per[1]):.3f} ms = "
            f"{statistics.fmean(per[0]) / statistics.fmean(per[1]):.2f}x"
        )
    else:
        a = statistics.fmean(r["wall_to_bar_s"] for r in mine)
        b = statistics.fmean(r["wall_to_bar_s"] for r in base)
        ca = statistics.fmean(r["cpu_to_bar_s"] for r in mine)
        cb = statistics.fmean(r["cpu_to_bar_s"] for r in base)
        mean = (
            f"means {a:.0f} s / {b:.0f} s = {a / b:.2f}x "
            f"(CPU {ca:.0f} s / {cb:.0f} s = {ca / cb:.2f}x)"
        )
    return f"{arm} / project wall-clock to bar: " + "; ".join(pairs) + f"; {mean}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--bar", type=float, default=0.95, help="held-out tracking success")
    ap.add_argument(
        "--max-wall",
        type=float,
        default=1800.0,
        help="training seconds before a run gives up (default: %(default)s)",
    )
    ap.add_argument("--max-steps", type=int, default=3_000_000)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--arms", nargs="+", choices=list(ARMS), default=DEFAULT_ARMS)
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args()

    print(
        f"# bench_train: level {args.level}, bar {args.bar:.2f} held-out tracking success "
        f"({args.eval_episodes} episodes every {args.eval_every:,} steps), seeds "
        f"{args.seeds}, give up after {args.max_wall:.0f} s"
    )
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
        f"{torch.__version__}",
        flush=True,
    )
    root = Path(tempfile.mkdtemp(prefix="bench_train-"))
    rows: list[dict[str, Any]] = []
    try:
        for seed in args.seeds:
            for arm in args.arms:
                r = run_arm(arm, seed, args, root, len(rows))
                rows.append(r)
                print(
                    f"{arm:18s} seed {seed} ({torch.get_num_threads()} torch threads): "
                    f"{r['env_steps_per_s']:8.0f} env-steps/s "
                    f"{r['grad_steps_per_s']:6.0f} grad-steps/s "
                    f"({r['timesteps'] / r['train_cpu_s']:.0f} env-steps/CPU-s) | bar "
                    f"{_fmt_s(r['wall_to_bar_s'], r['train_wall_s'])} "
                    f"({_fmt_s(r['cpu_to_bar_s'])} CPU) at "
                    f"{r['steps_to_bar'] or r['timesteps']:,} steps | best "
                    f"{r['best_tracking']:.3f} at {r['best_at_steps']:,} | load "
                    + " ".join(f"{x:.2f}" for x in os.getloadavg()),
                    flush=True,
                )
    finally:
        shutil.rmtree(root, ignore_errors=True)

    def arm_mean(arm: str, key: str) -> float | None:
        vals = [r[key] for r in rows if r["arm"] == arm]
        return None if any(v is None for v in vals) else statistics.fmean(vals)

    if {"sb3-defaults", "project"} <= set(args.arms):
        a = arm_mean("sb3-defaults", "wall_to_bar_s")
        b = arm_mean("project", "wall_to_bar_s")
        sa, sb = arm_mean("sb3-defaults", "steps_to_bar"), arm_mean("project", "steps_to_bar")
        if b is None:
            line = "project settings did not reach the bar"
        elif a is None:
            spent = statistics.fmean(r["train_wall_s"] for r in rows if r["arm"] == "sb3-defaults")
            line = (
                f"ratio sb3-defaults / project wall-clock to bar: > {spent / b:.1f}x "
                f"(sb3-defaults not reached in {spent:.0f} s; project {b:.0f} s)"
            )
        else:
            line = (
                f"ratio sb3-defaults / project: wall-clock to bar {a / b:.1f}x "
                f"({a:.0f} s / {b:.0f} s), env steps to bar {sa / sb:.2f}x"
            )
        print(line)
    if {"project", "project-overlapped"} <= set(args.arms):
        for key, what in (("steps_to_bar", "env steps"), ("wall_to_bar_s", "wall-clock")):
            o, p = arm_mean("project-overlapped", key), arm_mean("project", key)
            if o is None or p is None:
                print(f"project-overlapped / project {what} to bar: not both reached")
            else:
                spread = [r[key] for r in rows if r["arm"] == "project"]
                print(
                    f"project-overlapped / project {what} to bar: {o / p:.2f}x (means "
                    f"{o:,.0f} / {p:,.0f}; project's seeds {min(spread):,.0f}-"
                    f"{max(spread):,.0f})"
                )
    for arm in AGAINST_PROJECT:
        if arm in args.arms and "project" in args.arms:
            print(against_project(rows, arm))
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"args": vars(args), "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
