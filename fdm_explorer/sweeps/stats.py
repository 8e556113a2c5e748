"""The statistics of a sweep's report, as Agarwal et al. (NeurIPS 2021) ask and ``rliable``
computes them: per condition (a method on a task) the interquartile mean (IQM) and the
mean over seeds with 95 % stratified-bootstrap confidence intervals, the same per method
over all its tasks (runs stratified by task), score distributions (performance
profiles) and the probability of improvement between two methods.

Every input is a results-table row (:func:`fdm_explorer.sweeps.table.read_table`). The
bootstrap's random state is fixed (:data:`BOOTSTRAP_SEED`, :data:`REPS` replications):
the same table gives the same report, to the last digit. (rliable 1.2's
``StratifiedBootstrap`` ignores its ``random_state`` and draws from numpy's global
generator: each bootstrap here seeds that one and puts its state back afterwards.)
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

#: Seed and replications of every stratified bootstrap (rliable's ``random_state``).
BOOTSTRAP_SEED, REPS = 0, 2000
#: Confidence of every interval.
CONFIDENCE = 0.95
#: The thresholds at which a performance profile is read (the rates' range).
PROFILE_TAUS = np.linspace(0.0, 1.0, 101)


def _rly() -> Any:
    from fdm_explorer.sweeps.execute import require

    return require("rliable.library")


def _state() -> np.random.RandomState:
    return np.random.RandomState(BOOTSTRAP_SEED)


def _intervals(
    scores: dict[str, Any],
    func: Callable[..., np.ndarray],
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    library = _rly()
    saved = np.random.get_state()  # noqa: NPY002 (rliable uses the legacy global RNG)
    np.random.seed(BOOTSTRAP_SEED)  # noqa: NPY002 (rliable 1.2 resamples from it)
    try:
        with warnings.catch_warnings():  # arch: "random_state is deprecated" (rliable's)
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(
                scores, func, reps=REPS, confidence_interval_size=CONFIDENCE, random_state=_state()
            )
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def matrix(
    rows: Sequence[dict[str, Any]], method: str, tasks: Sequence[str], metric: str
) -> np.ndarray | None:
    """The scores of ``method`` as rliable takes them, runs x tasks (a task's runs in seed
    order); None if a task has no finished run or the tasks' run counts differ (a
    stratified bootstrap needs the same runs per task)."""
    cols = []
    for task in tasks:
        vals = [
            r[metric]
            for r in sorted(_ok(rows, method, task), key=_seed)
            if r.get(metric) is not None
        ]
        if not vals:
            return None
        cols.append(vals)
    if len({len(c) for c in cols}) != 1:
        return None
    return np.array(cols, dtype=float).T


def _ok(rows: Sequence[dict[str, Any]], method: str, task: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["method"] == method and r["task"] == task and r["status"] == "ok"]


def _seed(row: dict[str, Any]) -> float:
    return row.get("seed") or 0.0


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of all scores: ``rliable.metrics.aggregate_iqm`` (scipy's
    ``trim_mean(x, 0.25)`` of the flattened scores) in numpy, without scipy's per-call
    overhead, which made the bootstraps of a small report take a minute
    (tests/test_sweep.py holds the two equal)."""
    x = np.sort(np.asarray(scores, dtype=float), axis=None)
    cut = int(0.25 * x.size)
    return float(np.mean(x[cut : x.size - cut]))


def improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks: ``rliable.metrics.probability_of_improvement`` (the
    Mann-Whitney U statistic over runs x runs, ties counting half) in numpy."""
    out = []
    for m in range(x.shape[1]):
        a, b = x[:, m][:, None], y[:, m][None, :]
        out.append((np.sum(a > b) + 0.5 * np.sum(a == b)) / (a.size * b.size))
    return float(np.mean(out))


def iqm_mean(scores: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """For each key: ``iqm``, ``iqm_lo``, ``iqm_hi``, ``mean``, ``mean_lo``, ``mean_hi``
    and ``n`` (runs x tasks) of its runs-x-tasks scores; a single run (a baseline) has
    the interval of its value."""

    def func(s: np.ndarray) -> np.ndarray:
        return np.array([iqm(s), np.mean(s)])

    one = {k: s for k, s in scores.items() if s.shape[0] == 1}  # one run: nothing to draw
    point, ci = _intervals({k: s for k, s in scores.items() if k not in one}, func)
    point.update({k: func(s) for k, s in one.items()})
    ci.update({k: np.array([func(s), func(s)]) for k, s in one.items()})
    out = {}
    for key, s in scores.items():
        (q, mean), (lo, hi) = point[key], ci[key]
        out[key] = {
            "iqm": float(q),
            "iqm_lo": float(lo[0]),
            "iqm_hi": float(hi[0]),
            "mean": float(mean),
            "mean_lo": float(lo[1]),
            "mean_hi": float(hi[1]),
            "n": int(s.size),
        }
    return out


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """P(X > Y) of two runs-x-tasks score matrices (the same tasks) with its interval."""
    point, ci = _intervals({"xy": (x, y)}, lambda a, b: np.array([improvement(a, b)]))
    return {"p": float(point["xy"][0]), "lo": float(ci["xy"][0][0]), "hi": float(ci["xy"][1][0])}


def profiles(scores: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The score distribution of each key at :data:`PROFILE_TAUS`: the share of its runs
    (over all tasks) scoring above each threshold (rliable's performance profile)."""
    library = _rly()
    return {k: np.asarray(library.score_distributions(s, PROFILE_TAUS)) for k, s in scores.items()}


def condition_stats(
    rows: Sequence[dict[str, Any]], methods: Sequence[str], tasks: Sequence[str], metric: str
) -> list[dict[str, Any]]:
    """One entry per (method, task) with finished runs, then per method over all tasks
    (``task`` ``all``, where the tasks' run counts agree and there is more than one)."""
    scores: dict[str, np.ndarray] = {}
    keys: dict[str, tuple[str, str]] = {}
    for m in methods:
        for t in [*tasks, *(["all"] if len(tasks) > 1 else [])]:
            s = matrix(rows, m, tasks if t == "all" else [t], metric)
            if s is not None:
                key = f"{m} | {t}"
                scores[key], keys[key] = s, (m, t)
    if not scores:
        return []
    got = iqm_mean(scores)
    return [{"method": keys[k][0], "task": keys[k][1], "metric": metric, **got[k]} for k in scores]
