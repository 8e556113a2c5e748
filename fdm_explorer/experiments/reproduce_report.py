"""The report of the paper's experiment (:mod:`fdm_explorer.experiments.reproduce`):
``report.md`` written from what ``results.json`` holds, every sentence from the numbers.

:func:`report_markdown` is the whole report: command, versions, date and wall time; the
summary table and training curves; per level the table of SAC (mean ± standard deviation
[min, max] over seeds) beside the baselines and the training table; the comparison with the
paper and with the baselines.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fdm_explorer.reports.summary import fmt

#: Test metrics of the tables: key, label, kind (see :func:`~fdm_explorer.reports.summary.fmt`).
TEST_METRICS = (
    ("capture_rate", "capture rate", "rate"),
    ("tracking_success_rate", "tracking success", "rate"),
    ("hold_ratio", "hold ratio", "ratio"),
    ("time_to_capture_s", "time to capture [s]", "time"),
    ("mean_distance_m", "mean distance [m]", "distance"),
    ("mar", "MAR", "ratio"),
    ("bha_mean", "BHA", "ratio"),
)
#: Training figures of a run: key, label, kind.
RUN_METRICS = (
    ("timesteps", "env steps", "count"),
    ("episodes", "training episodes", "count"),
    ("train_s", "training wall [s]", "wall"),
    ("test_s", "test wall [s]", "time"),
    ("best_validation_tracking", "best validation tracking success", "rate"),
)

# --------------------------------------------------------------------------- the report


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
    lines += [
        "",
        f"Held-out test: {test['episodes']:,} episodes of seed {test['seed']} per "
        "policy, the same episodes for every policy. SAC: mean ± standard deviation "
        "[min, max] over seeds (rates in %, their spread in percentage points); "
        "training wall: the whole training run, its validation included.",
        "",
    ]
    head = [label for _, label, _ in RUN_METRICS] + ["test tracking success", "test capture rate"]
    lines += ["| seed | " + " | ".join(head) + " |", "|---:|" + "---:|" * len(head)]
    for r in e["runs"]:
        cells = [fmt(kind, r[key]) for key, _, kind in RUN_METRICS]
        cells += [
            fmt("rate", r["test"]["tracking_success_rate"]),
            fmt("rate", r["test"]["capture_rate"]),
        ]
        lines.append(f"| [{r['seed']}]({r['run_dir']}/) | " + " | ".join(cells) + " |")
    lines.append("")
    if e["figures"]:
        first = e["runs"][0]
        lines.append(
            f"Seed {first['seed']}'s model on the first test episodes: "
            + ", ".join(f"[{Path(p).stem}]({p})" for p in e["figures"])
        )
        lines += (
            [""]
            + [
                f"![{Path(p).stem}]({p})"
                for p in e["figures"]
                if Path(p).stem in ("trajectories", "map")
            ]
            + [""]
        )
    else:
        lines += [
            "No figures of this level's runs: its first seed finished no training episode.",
            "",
        ]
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
            parts.append(
                f"{gap}{rel} {c['baseline']} ({fmt(kind, c['value'])}; better on "
                f"{c['seeds_better']} of {c['seeds']} seeds)"
            )
        lines.append(
            f"  - SAC's {label}, {fmt(kind, rows[0]['sac'])}, is " + ", ".join(parts) + "."
        )
    return lines


def _comparison_section(results: dict[str, Any]) -> list[str]:
    labels = _labels()
    lines = ["## Comparison (written from the numbers above)", "", "### With the paper", ""]
    pc = results["paper_comparison"]
    paper = results["paper"]
    ref = f"{100.0 * paper['success_rate']:.2f} %"  # as the paper prints it
    if pc is None:
        lines.append(
            f"Level {paper['level']}, the paper's, was not run: no comparison with its {ref}."
        )
    else:
        text = (
            f"The paper reports a success rate above {ref} at level {pc['level']} after "
            f"{paper['episodes']:,} training episodes. Here SAC trained "
            f"{fmt('count', pc['timesteps'])} env steps "
            f"({fmt('count', pc['episodes'])} training episodes, mean over seeds) per "
            "seed at that level."
        )
        for key, what in (
            (
                "capture_rate",
                'capture rate (the paper\'s "success": the '
                "target reached within the capture distance)",
            ),
            (
                "tracking_success_rate",
                "stricter tracking success (captured, "
                "and still in track at the end and for "
                "the required share of the time since)",
            ),
        ):
            s = pc[key]
            rng = (
                f" (mean of {s['n']} seeds, range {fmt('rate', s['min'])} to "
                f"{fmt('rate', s['max'])})"
                if s["n"] > 1
                else ""
            )
            rel = _relation(s["difference"], "rate")
            gap = "" if rel == "equal to" else f"{_pp(s['difference'])} "
            text += (
                f" Its {what} is {fmt('rate', s['mean'])}{rng}, {gap}{rel} {ref}; "
                f"{s['seeds_at_or_above']} of {s['n']} seeds reach {ref}."
            )
        lines.append(text)
    lines += ["", "### With the baselines", ""]
    for e in results["levels"]:
        lines.append(f"- Level {e['level']} (tau {e['tau_s']:g} s):")
        lines += _vs_baselines(e)
    lines += [
        "",
        "Best policy per metric (SAC by its mean over seeds; lower is better for "
        "the mean distance and BHA, higher for the others):",
        "",
        "| level | metric | best | its value | SAC | SAC - best |",
        "|---:|---|---|---:|---:|---:|",
    ]
    for e in results["levels"]:
        for b in e["best"]:
            label, kind = labels[b["metric"]]
            diff = b["difference"]
            d = (
                "n/a"
                if diff is None
                else (
                    f"{100.0 * diff:+.1f} pp"
                    if kind == "rate"
                    else f"{diff:+.3f}"
                    if kind == "ratio"
                    else f"{diff:+,.1f}"
                    if kind == "time"
                    else f"{diff:+,.0f}"
                )
            )
            lines.append(
                f"| {e['level']} | {label} | {', '.join(b['best'])} | "
                f"{fmt(kind, b['value'])} "
                f"| {fmt(kind, b['sac'])} | {d} |"
            )
    wins: dict[str, list[str]] = {}
    for e in results["levels"]:
        b = next((b for b in e["best"] if b["metric"] == "tracking_success_rate"), None)
        if b is not None:
            wins.setdefault(" and ".join(b["best"]), []).append(str(e["level"]))
    if wins:
        lines += [
            "",
            "Highest tracking success: "
            + "; ".join(
                f"{who} at level{'s' if len(lv) > 1 else ''} {', '.join(lv)}"
                for who, lv in wins.items()
            )
            + ".",
        ]
    return lines + [""]


def report_markdown(results: dict[str, Any]) -> str:
    """The report of ``results`` (what :func:`~fdm_explorer.experiments.reproduce.reproduce`
    returns / ``results.json``)."""
    plan = results["plan"]
    v = results["versions"]
    m = results["machine"]
    done = [e["level"] for e in results["levels"]]
    lines = ["# SAC on the Explorer tracking task: the paper's experiment", ""]
    if results["command"]:
        lines += ["```", results["command"], "```", ""]
    lines += [
        f"Started {results['created']}, finished {results.get('finished', '-')}; "
        f"wall time {results.get('wall_s', 0.0):,.0f} s on {m['cpus']} CPUs "
        f"({m['platform']}); estimated beforehand {plan['estimate_s']:,.0f} s.",
        "",
        "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".",
        "",
    ]
    if not results["complete"]:
        lines += [
            f"**Partial report: level{'s' if len(done) > 1 else ''} "
            f"{', '.join(map(str, done))} of {', '.join(map(str, plan['levels']))} "
            "done.**",
            "",
        ]
    budget = {
        "default": "the default budget",
        "paper-scale": "the paper's budget "
        f"({results['paper']['episodes']:,} episodes' worth of steps per level)",
        "steps": "--steps",
    }[plan["budget"]]
    changed = ", ".join(f"{k} {json.dumps(val)}" for k, val in plan["changed"].items())
    lines += [
        f"Setup: at each level, {len(plan['seeds'])} SAC runs (seeds "
        f"{', '.join(map(str, plan['seeds']))}) of "
        + ", ".join(f"{plan['steps'][str(lv)]:,} (level {lv})" for lv in plan["levels"])
        + f" env steps ({budget}), {plan['total_steps']:,} in all; the project's "
        "training settings"
        + (f" except {changed}" if changed else "")
        + " (each run's config.toml has them all)"
        + (f"; {plan['jobs']} runs at a time, one torch thread each" if plan["jobs"] > 1 else "")
        + ". Each run keeps its best model on "
        "the validation episodes, which then flies the held-out test episodes that "
        "every baseline flies too.",
        "",
    ]
    lines += [
        "## Summary",
        "",
        "| level | tau [s] | SAC tracking success | SAC capture rate "
        "| best baseline (tracking success) |",
        "|---:|---:|---:|---:|---|",
    ]
    for e in results["levels"]:
        name, b = max(e["baselines"].items(), key=lambda kv: kv[1]["tracking_success_rate"])
        lines.append(
            f"| {e['level']} | {e['tau_s']:g} | "
            f"{_spread('rate', e['sac']['tracking_success_rate'])} | "
            f"{_spread('rate', e['sac']['capture_rate'])} | {name} "
            f"({fmt('rate', b['tracking_success_rate'])}) |"
        )
    lines.append("")
    figs = results.get("figures") or {}
    if figs:
        block = results["mar_block_episodes"]
        lines += [
            f"Training curves (mean of {block}-episode blocks, every level; line: mean "
            "over seeds, band: min to max), as the paper's MAR and BHA figures:",
            "",
        ]
        lines += [f"![{name}]({path})" for name, path in figs.items()] + [""]
    for e in results["levels"]:
        lines += _level_section(e)
    lines += _comparison_section(results)
    lines += [
        "All numbers above are in [results.json](results.json); each run directory "
        "holds its configuration, training log, evaluations, models and TensorBoard "
        "events.",
        "",
    ]
    return "\n".join(lines)
