"""``fdm-explorer report DIR``: a sweep folder's ``report.md`` and its figures.

Every number is read from ``results.csv`` (the learning curves from the trials'
``evaluations.json``, the validation history they were selected on); nothing is typed in,
and the bootstrap's seed is fixed (:mod:`fdm_explorer.sweeps.stats`): a finished sweep
gives the same report every time. The report holds:

- per reported metric (tracking success, capture rate, MAR) the table of every condition
  (method x task; baselines are one run each: their interval is the point) with the IQM
  and the mean over seeds and their 95 % stratified-bootstrap confidence intervals, and
  each method over all tasks;
- the probability of improvement of each comparison of the sweep file, with its interval;
- performance profiles (``profile_<metric>.png``: the share of runs above each score) and
  learning curves (``curves_<task>.png``: validation tracking success over training steps,
  the mean over seeds with the band from min to max), one figure per task;
- the trials' table: status, attempts, wall time, host.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.files import atomic_write_text
from fdm_explorer.sweeps import stats as st
from fdm_explorer.sweeps.grid import REPORTED, Sweep, slug
from fdm_explorer.sweeps.table import open_sweep

REPORT = "report.md"
#: Metrics that are rates (written in %; performance profiles are drawn of these).
RATES = ("tracking_success_rate", "capture_rate")


def _fmt(metric: str, value: float | None) -> str:
    if value is None:
        return "n/a"
    return f"{100 * value:.1f} %" if metric in RATES else f"{value:.4f}"


def order(rows: Sequence[dict[str, Any]], key: str) -> list[str]:
    """The distinct values of ``key`` in the table's order."""
    return list(dict.fromkeys(r[key] for r in rows))


def write_report(out: Path, warn: Callable[[str], None] | None = None) -> Path:
    """``report.md`` and the PNGs into the sweep folder ``out`` (see the module's doc).
    ``results.csv`` is checked against the sweep's plan first
    (:func:`~fdm_explorer.sweeps.checks.read_results`: a one-line ``ValueError``, the old
    report untouched); a finished trial whose learning curve cannot be drawn (its
    ``evaluations.json`` missing or damaged) is named in the report and told to ``warn``."""
    from fdm_explorer.sweeps.checks import read_results

    sweep = open_sweep(out)
    rows = read_results(out, sweep)
    methods, tasks = order(rows, "method"), order(rows, "task")
    lines = _head(sweep, rows)
    for metric, name in REPORTED.items():
        lines += _metric_section(rows, methods, tasks, metric, name)
    lines += _comparisons(sweep, rows, tasks)
    left_out: list[str] = []
    lines += _figures(out, sweep, rows, methods, tasks, left_out)
    if left_out:
        lines[-1:-1] = [
            f"- learning curves leave out {len(left_out)} finished trial(s): " + "; ".join(left_out)
        ]
        if warn is not None:
            warn(
                f"report: learning curves leave out {len(left_out)} finished trial(s): "
                + "; ".join(left_out)
            )
    lines += _trials(rows)
    path = out / REPORT
    atomic_write_text(path, "\n".join(lines).rstrip("\n") + "\n")
    return path


def _head(sweep: Sweep, rows: Sequence[dict[str, Any]]) -> list[str]:
    ok = sum(r["status"] == "ok" for r in rows)
    failed = [r["trial"] for r in rows if r["status"] == "failed"]
    pending = [r["trial"] for r in rows if r["status"] == "pending"]
    axes = "; ".join(f"{k}: {', '.join(map(str, v))}" for k, v in sweep.axes.items())
    steps = (
        f"{sweep.steps:,}"
        if isinstance(sweep.steps, int)
        else ", ".join(f"level {k} {v:,}" for k, v in sweep.steps.items())
    )
    return [
        f"# Sweep {sweep.name}",
        "",
        f"{len(sweep.trials)} trials ({axes}), {len(rows) - len(sweep.trials)} baseline "
        f"evaluations; env steps per trial: {steps}; held-out test: "
        f"{sweep.test_episodes:,} episodes of seed {sweep.test_seed} for every policy.",
        "",
        f"Finished: {ok} of {len(rows)}"
        + (f"; failed: {', '.join(failed)}" if failed else "")
        + (f"; not run yet: {', '.join(pending)} (this report is partial)" if pending else "")
        + ".",
        "",
        f"Statistics (rliable): interquartile mean (IQM) and mean over seeds with 95 % "
        f"stratified-bootstrap confidence intervals ({st.REPS:,} replications, seed "
        f"{st.BOOTSTRAP_SEED}); a baseline is one run: its interval is its value. "
        "Every number below is read from results.csv.",
        "",
    ]


def _metric_section(
    rows: Sequence[dict[str, Any]], methods: list[str], tasks: list[str], metric: str, name: str
) -> list[str]:
    entries = st.condition_stats(rows, methods, tasks, metric)
    lines = [
        f"## {name[0].upper()}{name[1:]} ({metric})",
        "",
        "| method | task | runs | IQM [95 % CI] | mean [95 % CI] |",
        "|---|---|---:|---|---|",
    ]
    for e in entries:
        lines.append(
            f"| {e['method']} | {e['task']} | {e['n']} | "
            f"{_fmt(metric, e['iqm'])} [{_fmt(metric, e['iqm_lo'])}, "
            f"{_fmt(metric, e['iqm_hi'])}] | {_fmt(metric, e['mean'])} "
            f"[{_fmt(metric, e['mean_lo'])}, {_fmt(metric, e['mean_hi'])}] |"
        )
    if not entries:
        lines.append("| (no finished run) | | | | |")
    return [*lines, ""]


def _comparisons(sweep: Sweep, rows: Sequence[dict[str, Any]], tasks: list[str]) -> list[str]:
    if not sweep.compare:
        return []
    lines = [
        "## Probability of improvement",
        "",
        "P(X > Y): the chance that a run of X scores above a run of Y on a task, "
        "averaged over the tasks both ran (Mann-Whitney U / runs x runs), with its 95 % "
        "stratified-bootstrap interval.",
        "",
        "| X | Y | metric | tasks | P(X > Y) [95 % CI] |",
        "|---|---|---|---:|---|",
    ]
    for c in sweep.compare:
        common = [
            t
            for t in tasks
            if st.matrix(rows, c["x"], [t], c["metric"]) is not None
            and st.matrix(rows, c["y"], [t], c["metric"]) is not None
        ]
        x = st.matrix(rows, c["x"], common, c["metric"]) if common else None
        y = st.matrix(rows, c["y"], common, c["metric"]) if common else None
        if x is None or y is None:
            lines.append(
                f"| {c['x']} | {c['y']} | {c['metric']} | 0 | n/a (no common finished task) |"
            )
            continue
        p = st.probability_of_improvement(x, y)
        lines.append(
            f"| {c['x']} | {c['y']} | {c['metric']} | {len(common)} | "
            f"{p['p']:.3f} [{p['lo']:.3f}, {p['hi']:.3f}] |"
        )
    return [*lines, ""]


def _figures(
    out: Path,
    sweep: Sweep,
    rows: Sequence[dict[str, Any]],
    methods: list[str],
    tasks: list[str],
    left_out: list[str],
) -> list[str]:
    from fdm_explorer.sweeps.figures import plot_curves, plot_profiles

    lines = ["## Figures", ""]
    for metric in RATES:
        scores = {m: s for m in methods if (s := st.matrix(rows, m, tasks, metric)) is not None}
        if scores:
            path = plot_profiles(
                st.profiles(scores),
                st.PROFILE_TAUS,
                out / f"profile_{metric}.png",
                REPORTED[metric],
            )
            lines.append(
                f"- performance profile of {REPORTED[metric]} (share of runs "
                f"scoring above each value, all tasks): [{path.name}]({path.name})"
            )
    for task in tasks:
        curves = _curves(out, sweep, rows, task, left_out)
        if curves:
            path = plot_curves(
                curves,
                out / f"curves_{slug([task])}.png",
                f"validation tracking success, {task}: mean over seeds, band min to max",
            )
            lines.append(f"- learning curves, {task}: [{path.name}]({path.name})")
    if len(lines) == 2:
        lines.append("- (none: no finished run)")
    return [*lines, ""]


def _curves(
    out: Path, sweep: Sweep, rows: Sequence[dict[str, Any]], task: str, left_out: list[str]
) -> list[tuple[str, dict[str, list[float]]]]:
    """Per SAC method on ``task``: validation tracking success over the steps every seed
    reached (mean, min, max over seeds); a trial whose history cannot be read is appended
    to ``left_out`` (with why)."""
    evaluates = {t.id: t.config.eval_every > 0 for t in sweep.trials}
    curves = []
    for method in order([r for r in rows if r["kind"] == "sac"], "method"):
        hists = []
        first = rows[0].get("test")  # validation is on the training task: draw it once
        for r in sorted(
            [
                r
                for r in rows
                if r["method"] == method
                and r["task"] == task
                and r["status"] == "ok"
                and r.get("test") == first
            ],
            key=lambda r: r.get("seed") or 0.0,
        ):
            hist, why = _history(out, r["trial"])
            if why is not None:
                if evaluates.get(r["trial"], True):
                    left_out.append(f"{r['trial']} ({why})")
                continue
            hists.append(hist)
        steps = sorted(set.intersection(*(set(h) for h in hists))) if hists else []
        if not steps:
            continue
        v = np.array([[h[s] for s in steps] for h in hists])
        curves.append(
            (
                f"{method} ({len(hists)} seeds)",
                {
                    "steps": steps,
                    "mean": v.mean(axis=0).tolist(),
                    "min": v.min(axis=0).tolist(),
                    "max": v.max(axis=0).tolist(),
                },
            )
        )
    return curves


def _history(out: Path, tid: str) -> tuple[dict[int, float], str | None]:
    """A trial's validation tracking success by step (its ``evaluations.json``, checked
    against the sha256 in its record where it has one), or why it cannot be read."""
    import json

    from fdm_explorer.learning.checkpoint import file_sha256
    from fdm_explorer.sweeps import trial as tr

    path = tr.run_dir(out, tid) / "evaluations.json"
    if not path.is_file():
        return {}, f"{path} is missing"
    digest = ((tr.finished(out, tid) or {}).get("files") or {}).get(path.name)
    if digest is not None and file_sha256(path) != digest:
        return {}, f"{path} is damaged (its sha256 is not the one recorded)"
    try:
        return {
            int(h["timesteps"]): float(h["tracking_success_rate"])
            for h in json.loads(path.read_text())["history"]
        }, None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return {}, f"{path} cannot be read ({type(exc).__name__})"


def _trials(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = [
        "## Trials",
        "",
        "| trial | status | attempts | wall [s] | host | error |",
        "|---|---|---:|---:|---|---|",
    ]
    for r in rows:
        wall = "" if r.get("wall_s") is None else f"{r['wall_s']:.1f}"
        att = "" if r.get("attempts") is None else f"{r['attempts']:.0f}"
        err = (r.get("error") or "").replace("|", "/")
        lines.append(
            f"| {r['trial']} | {r['status']} | {att} | {wall} | {r.get('host') or ''} | {err} |"
        )
    return [*lines, ""]
