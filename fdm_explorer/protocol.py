"""The held-out test protocol every multi-run study shares: the seed rules, the checks of
seeds and counts, and one held-out evaluation (:class:`EvalSpec`, :func:`evaluate_spec`).

It sits below both users, :mod:`fdm_explorer.experiments` and :mod:`fdm_explorer.sweeps`,
so that neither imports the other for it. (Its final home: the seed rules and checks in
:mod:`fdm_explorer.config`, ``EvalSpec`` in :mod:`fdm_explorer.evaluation`.)

Seeds: training episodes fly seeds >= 2**32, validation ``2**31 + seed``, held-out test
seeds are below :data:`MAX_TEST_SEED` + 1 (= 2**31), so no reported number comes from an
episode used for training or model selection.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

#: Most held-out test episodes per policy (and level or back end).
MAX_EPISODES = 100_000
#: Test seeds are below the validation seeds (``EVAL_SEED_OFFSET + seed`` = 2**31 + s).
MAX_TEST_SEED = 2**31 - 1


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


@dataclass(frozen=True)
class EvalSpec:
    """One held-out evaluation: who flies (``name``: a baseline, or the label of a trained
    agent given as ``policy`` object or ``model`` zip path), on which back end
    (``dynamics``, ``aircraft``), task (``scenario``: a name, TOML path or
    :class:`~fdm_explorer.config.Scenario`; ``level``, ``target`` and ``boundary`` of None
    keep the scenario's) and episodes (``episodes`` of ``seed``), with ``workers``
    processes (None: :func:`~fdm_explorer.evaluation.runner.evaluate`'s default);
    ``keep_episodes``: the summary keeps ``per_episode`` (for paired comparisons); ``tau``:
    the cycle time [s] (None: the scenario's)."""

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
    tau: float | None = None


def evaluate_spec(spec: EvalSpec, *, drop: Sequence[str] = (), **added: Any) -> dict[str, Any]:
    """The package's one wrapper of :func:`fdm_explorer.evaluation.runner.evaluate` (the
    experiments, the sweep's trials and training's validation all call it).

    Fly ``spec`` with :func:`fdm_explorer.evaluation.runner.evaluate` and return its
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
