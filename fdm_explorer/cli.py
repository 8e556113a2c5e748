"""The ``fdm-explorer`` command line: demo, evaluate, baselines, compare-dynamics."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fdm_explorer.config import DYNAMICS, TARGET_MODELS
from fdm_explorer.policies import BASELINES

#: The policy ``demo`` flies until a trained agent ships in ``data/``.
DEMO_POLICY = "pursuit-speed"

ROWS = [  # (label, key, format)
    ("capture rate", "capture_rate", "{:.1%}"),
    ("tracking success rate", "tracking_success_rate", "{:.1%}"),
    ("hold ratio (captured)", "hold_ratio", "{:.3f}"),
    ("time to capture [s]", "time_to_capture_s", "{:.1f}"),
    ("mean distance [m]", "mean_distance_m", "{:.0f}"),
    ("final distance [m]", "final_distance_m", "{:.0f}"),
    ("MAR (mean reward)", "mar", "{:.3f}"),
    ("BHA mean", "bha_mean", "{:.3f}"),
    ("max abs nz [g]", "nz_max_abs", "{:.2f}"),
]


def _fmt(fmt: str, value: Any) -> str:
    return "n/a" if value is None else fmt.format(value)


def metrics_table(summaries: Sequence[dict[str, Any]], markdown: bool = False) -> str:
    """Summaries side by side, one column each (policy names as headers)."""
    heads = [f"{s['policy']}" for s in summaries]
    rows = [[label] + [_fmt(fmt, s.get(key)) for s in summaries] for label, key, fmt in ROWS]
    rows.append(["episodes"] + [str(s["episodes"]) for s in summaries])
    if markdown:
        out = ["| metric | " + " | ".join(heads) + " |",
               "|---|" + "---:|" * len(heads)]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(out)
    width = max(len(r[0]) for r in rows)
    cols = [max(len(h), *(len(r[i + 1]) for r in rows)) for i, h in enumerate(heads)]
    out = [" " * width + "  " + "  ".join(h.rjust(c) for h, c in zip(heads, cols, strict=True))]
    out += [r[0].ljust(width) + "  " + "  ".join(v.rjust(c) for v, c in
                                                 zip(r[1:], cols, strict=True)) for r in rows]
    return "\n".join(out)


def _common(p: argparse.ArgumentParser, episodes: int) -> None:
    p.add_argument("--dynamics", choices=DYNAMICS, default="kinematic")
    p.add_argument("--level", type=int, default=3, help="difficulty 1-4 (tau 1.0/0.8/0.4/0.2 s)")
    p.add_argument("--tau", type=float, default=None, help="operating cycle [s], overrides --level")
    p.add_argument("--target", choices=TARGET_MODELS, default="random")
    p.add_argument("--episodes", type=int, default=episodes)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="explorer", help="scenario name or TOML path")
    p.add_argument("--aircraft", default=None, help="aircraft profile name or TOML path")


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from fdm_explorer.evaluate import evaluate

    t0 = time.perf_counter()
    s = evaluate(args.policy, dynamics=args.dynamics, level=args.level, target=args.target,
                 episodes=args.episodes, seed=args.seed, scenario=args.scenario,
                 aircraft=args.aircraft, tau=args.tau)
    s["wall_s"] = round(time.perf_counter() - t0, 3)
    if args.json:
        print(json.dumps(s))
    else:
        print(f"{args.policy} on {s['dynamics']} ({s['aircraft']}), level {s['level']} "
              f"(tau {s['tau_s']} s), target {s['target']}, seed {s['seed']}: "
              f"{s['episodes']} episodes in {s['wall_s']} s")
        print(metrics_table([s]))
        print("terminations:", s["terminations"])
    return 0


def _cmd_baselines(args: argparse.Namespace) -> int:
    from fdm_explorer.evaluate import evaluate

    out = [evaluate(p, dynamics=args.dynamics, level=args.level, target=args.target,
                    episodes=args.episodes, seed=args.seed, scenario=args.scenario,
                    aircraft=args.aircraft, tau=args.tau) for p in BASELINES]
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"baselines on {args.dynamics}, level {args.level}, target {args.target}, "
          f"{args.episodes} episodes, seed {args.seed}")
    print(metrics_table(out, markdown=args.markdown))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from fdm_explorer.evaluate import resolve, run_episodes
    from fdm_explorer.metrics import summarize
    from fdm_explorer.plotting import plot_trajectories
    from fdm_explorer.policies import make_baseline

    sc, prof = resolve(args.dynamics, args.level, args.target, args.tau, args.aircraft,
                       args.scenario)
    policy = make_baseline(DEMO_POLICY, sc, prof, seed=args.seed)
    t0 = time.perf_counter()
    eps, trajs = run_episodes(policy, sc, prof, args.dynamics, args.episodes, args.seed,
                              record=1)
    s = summarize(eps)
    s["policy"] = DEMO_POLICY
    print(f"fdm-explorer demo: policy {DEMO_POLICY} (no trained agent ships yet), "
          f"{args.dynamics} back end ({prof.name}), level {sc.episode.level} "
          f"(tau {sc.episode.cycle_s} s), target {sc.target.model}, "
          f"{args.episodes} episodes, seed {args.seed}, {time.perf_counter() - t0:.1f} s")
    print(metrics_table([s]))
    print("terminations:", s["terminations"])
    path = plot_trajectories([(f"UCAV ({DEMO_POLICY})", trajs[0])], sc.map, args.out,
                             title=f"Explorer, level {sc.episode.level}, episode 0 "
                                   f"(captured: {trajs[0].metrics['captured']})",
                             capture_distance_m=sc.episode.capture_distance_m)
    print(f"trajectory figure: {path}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from fdm_explorer.compare import BACKENDS, compare_dynamics, comparison_table
    from fdm_explorer.config import load_scenario
    from fdm_explorer.plotting import plot_trajectories

    t0 = time.perf_counter()
    res = compare_dynamics(args.policies, level=args.level, target=args.target,
                           episodes=args.episodes, seed=args.seed, aircraft=args.aircraft,
                           boundary=args.boundary)
    wall = time.perf_counter() - t0
    command = ("fdm-explorer compare-dynamics --policies " + " ".join(args.policies)
               + f" --level {args.level} --target {args.target} --episodes {args.episodes}"
               f" --seed {args.seed} --aircraft {args.aircraft} --boundary {args.boundary}")
    print(f"{command}  ({wall:.0f} s)")
    print(comparison_table(res))
    first = args.figure_policy if args.figure_policy in args.policies else args.policies[-1]
    ex = res["policies"][first]["example"]
    fig = plot_trajectories([(f"{dyn} ({first})", ex[dyn]) for dyn in BACKENDS],
                            load_scenario(args.scenario).map, args.figure,
                            title=f"same policy, same start: kinematic vs JSBSim F-16 "
                                  f"(level {args.level}, episode 0)",
                            capture_distance_m=load_scenario(args.scenario)
                            .episode.capture_distance_m)
    print(f"trajectory figure: {fig}")
    if args.json:
        for per in res["policies"].values():
            per.pop("example")
        res["command"] = command
        res["wall_s"] = round(wall, 1)
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
        print(f"results: {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fdm-explorer", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="fly the best available policy, print metrics, draw a track")
    _common(p, episodes=20)
    p.add_argument("--out", default="out/demo_trajectory.png", help="trajectory figure path")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("evaluate", help="evaluate a policy over many episodes")
    p.add_argument("--policy", required=True, choices=BASELINES)
    _common(p, episodes=100)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("baselines", help="evaluate every guidance baseline, side by side")
    _common(p, episodes=1000)
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=_cmd_baselines)

    p = sub.add_parser("compare-dynamics",
                       help="same policies and initial states through both back ends")
    p.add_argument("--policies", nargs="+", choices=BASELINES, default=list(BASELINES))
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--target", choices=TARGET_MODELS, default="random")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--aircraft", default="f16", help="profile flown by both back ends")
    p.add_argument("--boundary", choices=("clip", "terminate"), default="terminate")
    p.add_argument("--scenario", default="explorer")
    p.add_argument("--figure", default="out/compare_dynamics.png")
    p.add_argument("--figure-policy", default="pursuit-speed",
                   help="whose episode 0 the figure overlays (default: pursuit-speed)")
    p.add_argument("--json", default=None, help="write the results to this JSON file")
    p.set_defaults(func=_cmd_compare)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "episodes", 1) < 1:
        print("fdm-explorer: error: --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except ValueError as exc:  # configuration and input errors: one clear line
        print(f"fdm-explorer: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
