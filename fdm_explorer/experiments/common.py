"""What every experiment of the package shares, once: the held-out evaluation of one spec
(timed), the checks of seeds, counts and output folders, the run header (command, date,
machine, versions), statistics over seeds and the writing of the result files.

An experiment (:mod:`~fdm_explorer.experiments.reproduce`,
:mod:`~fdm_explorer.experiments.transfer`, the scripts that ship agents) keeps only its
plan and its report; everything here is public and documented for them.

Seeds: training episodes fly seeds >= 2**32, validation ``2**31 + seed``, held-out test
seeds are below :data:`MAX_TEST_SEED` + 1 (= 2**31), so no reported number comes from an
episode used for training or model selection.
"""

from __future__ import annotations

import datetime as _dt
import inspect
import math
import os
import platform
import shlex
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.files import versions

#: Most held-out test episodes per policy (and level or back end).
MAX_EPISODES = 100_000
#: Test seeds are below the validation seeds (``EVAL_SEED_OFFSET + seed`` = 2**31 + s).
MAX_TEST_SEED = 2**31 - 1


# --------------------------------------------------------------------------- checks


def int_ok(value: Any, lo: int, hi: int) -> bool:
    """``value`` is an ``int`` (not a ``bool``) in ``[lo, hi]``."""
    return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi


def check_int(
    what: str, value: Any, lo: int, hi: int, note: str = "", thousands: bool = True
) -> None:
    """One-line ``ValueError`` ``"<what> <value> must be an integer in [lo, hi]<note>"``
    unless :func:`int_ok`; ``thousands``: ``hi`` written with thousands separators."""
    if not int_ok(value, lo, hi):
        top = f"{hi:,}" if thousands else str(hi)
        raise ValueError(f"{what} {value!r} must be an integer in [{lo}, {top}]{note}")


def check_episodes(what: str, episodes: Any) -> None:
    """Held-out test episodes: an integer in ``[1, MAX_EPISODES]`` (one-line ``ValueError``
    naming ``what``, e.g. ``--episodes``)."""
    check_int(what, episodes, 1, MAX_EPISODES)


def check_test_seed(what: str, seed: Any) -> None:
    """A held-out test seed: an integer in ``[0, MAX_TEST_SEED]``, below the validation
    seeds (one-line ``ValueError`` naming ``what``, e.g. ``--test-seed``)."""
    check_int(
        what, seed, 0, MAX_TEST_SEED, " (below the validation seeds 2**31 + seed)", thousands=False
    )


def check_eval_seed(eval_seed: int | None, test_seed: int) -> None:
    """A training configuration's ``eval_seed`` must not be the test seed: model selection
    and the reported test would fly the same episodes (one-line ``ValueError``)."""
    if eval_seed is not None and eval_seed == test_seed:
        raise ValueError(
            f"training setting eval_seed = {eval_seed} is the test seed: "
            "model selection and the reported test would fly the same episodes"
        )


# --------------------------------------------------------------------------- output folders


def numbered_out_dir(root: Path, name: str) -> Path:
    """``root/name``, or ``root/name-2``, ``-3``... when that one holds files (the default
    output folder of an experiment)."""
    path, k = root / name, 1
    while path.exists() and (not path.is_dir() or any(path.iterdir())):
        k += 1
        path = root / f"{name}-{k}"
    return path


def check_out_dir(out_dir: str | Path) -> Path:
    """The output folder must not exist yet or be empty (one-line ``ValueError``)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out-dir {str(out)!r} is a file, not a directory")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(
            f"--out-dir {str(out)!r} is not empty: name a new or empty folder "
            "(its runs and report would be mixed with these)"
        )
    return out


# --------------------------------------------------------------------------- run header


def now_iso() -> str:
    """The current UTC time, ISO 8601 to the second (``2026-01-31T12:00:00+00:00``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def run_header(command: Sequence[str] | None) -> dict[str, Any]:
    """The first keys of a study's ``results.json``: the command line, when, the package
    versions and the machine."""
    return {
        "command": shlex.join(command) if command else None,
        "created": now_iso(),
        "versions": versions(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class EvalSpec:
    """One held-out evaluation: who flies (``name``: a baseline, or the label of a trained
    agent given as ``policy`` object or ``model`` zip path), on which back end
    (``dynamics``, ``aircraft``), task (``scenario``: a name, TOML path or
    :class:`~fdm_explorer.config.Scenario`; ``level``, ``target`` and ``boundary`` of None
    keep the scenario's) and episodes (``episodes`` of ``seed``), with ``workers``
    processes (None: :func:`~fdm_explorer.evaluation.runner.evaluate`'s default);
    ``keep_episodes``: the summary keeps ``per_episode`` (for paired comparisons)."""

    name: str
    dynamics: str = "kinematic"
    level: int | None = None
    target: str | None = None
    episodes: int = 100
    seed: int = 0
    scenario: Any = "explorer"
    aircraft: str | None = None
    boundary: str | None = None
    policy: Any = None
    model: str | None = None
    workers: int | None = None
    keep_episodes: bool = False


def evaluate_spec(spec: EvalSpec, *, drop: Sequence[str] = (), **added: Any) -> dict[str, Any]:
    """Fly ``spec`` with :func:`fdm_explorer.evaluation.runner.evaluate` and return its
    summary with the fields ``added`` and ``wall_s`` (the wall time of the evaluation [s]),
    then without the keys ``drop`` (e.g. ``mar_blocks``, or ``wall_s`` for a report that
    does not record it). ``workers`` is passed only when set and where the installed
    ``evaluate`` takes it."""
    from fdm_explorer.evaluation import runner

    kwargs = {f.name: getattr(spec, f.name) for f in fields(spec) if f.name != "name"}
    if spec.workers is None or "workers" not in inspect.signature(runner.evaluate).parameters:
        kwargs.pop("workers")
    t0 = time.perf_counter()
    s = runner.evaluate(spec.name, **kwargs)
    s.update(added)
    s["wall_s"] = time.perf_counter() - t0
    for key in drop:
        s.pop(key, None)
    return s


def termination_share(summary: dict[str, Any], kind: str) -> float:
    """The share of a summary's episodes that ended by ``kind`` (e.g. ``out_of_bounds``)."""
    return summary.get("terminations", {}).get(kind, 0) / summary["episodes"]


# --------------------------------------------------------------------------- statistics


def stats(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sample standard deviation (None for one value), min, max and count of the
    values that are not None; ``values`` as given."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0, "values": list(values)}
    return {
        "mean": float(np.mean(v)),
        "std": float(np.std(v, ddof=1)) if len(v) > 1 else None,
        "min": min(v),
        "max": max(v),
        "n": len(v),
        "values": list(values),
    }


def wilson_interval(p: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (95 % for the default ``z``) of a rate ``p`` over ``n``
    episodes."""
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return mid - half, mid + half


# --------------------------------------------------------------------------- reports


def fmt(kind: str, value: float | None) -> str:
    """A value as the reports write it: ``rate`` in % (1 decimal), ``ratio`` 3 decimals,
    ``time`` 1 decimal, ``distance``/``count`` whole with thousands separators, ``wall``
    whole seconds; ``n/a`` for None."""
    if value is None:
        return "n/a"
    return {
        "rate": f"{100.0 * value:.1f} %",
        "ratio": f"{value:.3f}",
        "time": f"{value:.1f}",
        "distance": f"{value:,.0f}",
        "count": f"{value:,.0f}",
        "wall": f"{value:.0f}",
    }[kind]


def write_results(results: dict[str, Any], report: str, out: Path) -> None:
    """``results.json`` (``results``) and ``report.md`` (``report``) into ``out``, each
    replaced atomically (:mod:`fdm_explorer.files`)."""
    from fdm_explorer.files import atomic_write_text, dumps

    for name, text in (("results.json", dumps(results, indent=1)), ("report.md", report)):
        atomic_write_text(out / name, text + ("\n" if not text.endswith("\n") else ""))
