"""The sweep file (``fdm-explorer sweep SWEEP.toml``): a grid of training trials, the
baselines flown on the same held-out episodes, and the comparisons the report tests.

A sweep file is TOML: ``[axes]`` (every value a list, the trials are their product;
``seed`` required; a list of tables is a *linked* axis), ``[train]``, ``[budget]``,
``[test]`` (``on`` for other test tasks), ``[resources]`` and ``[[compare]]``. Axes are
*task* axes (:data:`TASK_AXES`: what is flown) or *method* axes (what is learned with); a
condition of the report is a method on a task, its seeds the runs its statistics are taken
over. An optional setting is written ``""`` on an axis for None. Every bad value is a
one-line ``ValueError`` naming the file, the table and the key. The format, with an
example, is in docs/sweeps.md."""

from __future__ import annotations

import hashlib
import itertools
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdm_explorer.config.schema import read_toml
from fdm_explorer.learning.settings import MAX_STEPS, TrainConfig, config_from
from fdm_explorer.protocol import (
    MAX_EPISODES,
    check_eval_seed,
    check_int,
    check_test_seed,
)
from fdm_explorer.sweeps.shipped import sweep_file

#: Training settings that say what is flown (a condition's task), not how it is learned.
TASK_AXES = ("dynamics", "level", "target", "scenario", "boundary", "aircraft", "cycle_s")
#: The metrics the report takes statistics of (results.csv columns), with their labels.
REPORTED = {
    "tracking_success_rate": "tracking success",
    "capture_rate": "capture rate",
    "mar": "MAR",
}
#: Settings the sweep sets itself: a sweep file may not put them on an axis or in [train].
SET_BY_SWEEP = ("steps",)
#: Top-level keys and tables of a sweep file.
KEYS = ("name", "baselines", "axes", "train", "budget", "test", "resources", "compare")
#: Keys of a linked axis' table that are no setting: its label and its trials' Ray CPUs.
LABELS = ("name", "cpus")
#: Most trials one sweep may hold.
MAX_TRIALS = 10_000
#: Most CPUs one trial may ask for.
MAX_TRIAL_CPUS = 256


@dataclass(frozen=True)
class Trial:
    """One training run of the grid: its id (its folder under ``trials/``), the axis
    values that make it, its full configuration and its task's id."""

    id: str
    values: dict[str, Any]
    config: TrainConfig
    method: str
    #: ``(name, evaluation configuration, task label)`` of each test task ("" for its own)
    tests: tuple[tuple[str, dict[str, Any], str], ...] = ()

    @property
    def task(self) -> str:
        return self.tests[0][2]

    @property
    def seed(self) -> int:
        return self.config.seed


@dataclass(frozen=True)
class Sweep:
    """A parsed and checked sweep file."""

    name: str
    axes: dict[str, list[Any]]
    base: TrainConfig
    steps: dict[int, int] | int
    test_seed: int
    test_episodes: int
    cpus: int
    baselines: tuple[str, ...]
    compare: tuple[dict[str, Any], ...]
    text: str = ""
    trials: tuple[Trial, ...] = field(default=())
    #: ``[test] on``: (name, task settings) of each test task; () flies each its own
    tests: tuple[tuple[str, dict[str, Any]], ...] = ()

    def _sets(self, axis: str) -> set[str]:
        """The settings an axis sets (a linked axis: its tables' keys)."""
        vals = self.axes[axis]
        if isinstance(vals[0], Mapping):
            return {k for v in vals for k in v if k not in LABELS}
        return {axis}

    @property
    def task_axes(self) -> list[str]:
        """Task axes not set by a ``[test] on`` task (those are what a method trained on)."""
        tested = {k for _, over in self.tests for k in over}
        return [
            a
            for a in self.axes
            if a != "seed" and self._sets(a) <= set(TASK_AXES) and not self._sets(a) & tested
        ]

    @property
    def method_axes(self) -> list[str]:
        return [a for a in self.axes if a != "seed" and a not in self.task_axes]

    def tasks(self) -> dict[str, dict[str, Any]]:
        """Each test task (label -> the evaluation configuration of its first trial, a
        TrainConfig's dict): what the baselines fly."""
        out: dict[str, dict[str, Any]] = {}
        for t in self.trials:
            for _, cfg, task in t.tests:
                out.setdefault(task, cfg)
        return out


def load_sweep(path: str | Path, *, steps: int | None = None) -> Sweep:
    """Read and check the sweep file ``path`` (or a preset's name, :func:`sweep_file`);
    ``steps`` overrides its budget (every trial)."""
    path = sweep_file(path)
    table = read_toml(path, "sweep")
    return parse_sweep(
        table, where=f"sweep file {path}", name=path.stem, text=path.read_text(), steps=steps
    )


def _table(raw: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, Mapping):
        raise ValueError(f"{where}: {key} must be a table ([{key}]), got {value!r}")
    return dict(value)


def parse_sweep(
    raw: Mapping[str, Any],
    *,
    where: str = "sweep",
    name: str = "sweep",
    text: str = "",
    steps: int | None = None,
) -> Sweep:
    """A :class:`Sweep` from a sweep file's table (see the module's doc)."""
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(KEYS)})")
    name = raw.get("name", name)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name):
        raise ValueError(
            f"{where}: name = {name!r} must be 1 to 64 letters, digits, '.', '_' or '-'"
        )
    base = _base(_table(raw, "train", where), where)
    axes = _axes(_table(raw, "axes", where), base, where)
    budget = _budget(_table(raw, "budget", where), axes, base, where, steps)
    test = _table(raw, "test", where)
    extra = sorted(set(test) - {"seed", "episodes", "on"})
    if extra:
        raise ValueError(f"{where}: [test] unknown key {extra[0]!r} (known: seed, episodes, on)")
    tests = _tests(test.get("on", []), base, where)
    test_seed, episodes = test.get("seed", 0), test.get("episodes", 100)
    check_test_seed(f"{where}: [test] seed", test_seed)
    check_int(f"{where}: [test] episodes", episodes, 1, MAX_EPISODES)
    res = _table(raw, "resources", where)
    if set(res) - {"cpus"}:
        raise ValueError(
            f"{where}: [resources] unknown key {sorted(set(res) - {'cpus'})[0]!r} (known: cpus)"
        )
    cpus = res.get("cpus", 1)
    check_int(f"{where}: [resources] cpus", cpus, 1, MAX_TRIAL_CPUS, thousands=False)
    baselines = _baselines(raw.get("baselines", []), where)
    sweep = Sweep(
        name=name,
        axes=axes,
        base=base,
        steps=budget,
        test_seed=test_seed,
        test_episodes=episodes,
        cpus=cpus,
        baselines=baselines,
        compare=(),
        text=text,
        tests=tests,
    )
    trials = _trials(sweep, where)
    for t in trials:
        check_eval_seed(t.config.eval_seed, test_seed)
    sweep = Sweep(**{**sweep.__dict__, "trials": tuple(trials)})
    _check_tasks(sweep, where)
    compare = _compare(raw.get("compare", []), sweep, where)
    return Sweep(**{**sweep.__dict__, "compare": compare})


def _check_tasks(sweep: Sweep, where: str) -> None:
    """Each task's scenario and aircraft resolve (a missing file or a bad value is found
    here, before anything flies)."""
    from fdm_explorer.evaluation.runner import resolve

    for task, c in sweep.tasks().items():
        try:
            resolve(
                c["dynamics"],
                c["level"],
                c["target"],
                c["cycle_s"],
                c["aircraft"],
                c["scenario"],
                c["boundary"],
            )
        except ValueError as exc:
            raise ValueError(f"{where}: task {task}: {exc}") from None


def _base(train: dict[str, Any], where: str) -> TrainConfig:
    for key in train:
        if key in SET_BY_SWEEP:
            raise ValueError(f"{where}: [train] {key}: the sweep sets it ([budget] steps)")
    if "seed" in train:  # [axes] seed is required and would silently win
        raise ValueError(
            f"{where}: [train] seed: the training seeds are [axes] seed: give them there only"
        )
    try:
        return config_from(**{k: _none(v) for k, v in train.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: [train] {_clean(exc)}") from None


def changes_of(axis: str, value: Any) -> dict[str, Any]:
    """The settings one axis value sets (a linked axis' table without its ``name``)."""
    if isinstance(value, Mapping):
        return {k: _none(v) for k, v in value.items() if k not in LABELS}
    return {axis: _none(value)}


def _tests(on: Any, base: TrainConfig, where: str) -> tuple[tuple[str, dict[str, Any]], ...]:
    if not isinstance(on, list):
        raise ValueError(f"{where}: [test] on must be a list of tables")
    out = []
    for t in on:
        if not isinstance(t, Mapping) or not isinstance(t.get("name"), str) or not t["name"]:
            raise ValueError(f"{where}: [test] on: {t!r} needs a name")
        over = {k: _none(v) for k, v in t.items() if k != "name"}
        bad = [k for k in over if k not in TASK_AXES]
        if bad or not over:
            raise ValueError(
                f"{where}: [test] on {t['name']!r}: give task settings only "
                f"({', '.join(TASK_AXES)})" + (f", not {bad[0]!r}" if bad else "")
            )
        try:
            config_from(base, **over)
        except ValueError as exc:
            raise ValueError(f"{where}: [test] on {t['name']!r}: {exc}") from None
        out.append((t["name"], over))
    if len({n for n, _ in out}) != len(out):
        raise ValueError(f"{where}: [test] on repeats a name")
    return tuple(out)


def _none(value: Any) -> Any:
    """``""`` on an axis or in [train] is None (an optional setting left to its default)."""
    return None if value == "" else value


def _clean(exc: BaseException) -> str:
    text = str(exc)
    if isinstance(exc, TypeError) and "unexpected keyword" in text:
        key = text.rsplit(" ", 1)[-1].strip("'")
        return f"unknown setting {key!r} (the settings of fdm-explorer train --hyperparams)"
    return text


def _axes(axes: dict[str, Any], base: TrainConfig, where: str) -> dict[str, list[Any]]:
    if "seed" not in axes:
        raise ValueError(
            f"{where}: [axes] seed is missing: give the training seeds, e.g. seed = [0, 1, 2]"
        )
    out: dict[str, list[Any]] = {}
    for key, values in axes.items():
        if key in SET_BY_SWEEP:
            raise ValueError(f"{where}: [axes] {key}: the sweep sets it ([budget] steps)")
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: [axes] {key} = {values!r} must be a non-empty list")
        if len({repr(v) for v in values}) != len(values):
            raise ValueError(f"{where}: [axes] {key} = {values!r} repeats a value")
        linked = isinstance(values[0], Mapping)
        for v in values:
            if linked != isinstance(v, Mapping):
                raise ValueError(
                    f"{where}: [axes] {key}: every value a table (a linked axis) or none"
                )
            if linked and "cpus" in v:
                check_int(
                    f"{where}: [axes] {key} {value_text(v)}: cpus",
                    v["cpus"],
                    1,
                    MAX_TRIAL_CPUS,
                    thousands=False,
                )
            try:
                config_from(base, **changes_of(key, v))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}: [axes] {key} = {v!r}: {_clean(exc)}") from None
        out[key] = [dict(v) for v in values] if linked else values
    return {k: out[k] for k in [*[a for a in out if a != "seed"], "seed"]}  # seed last


def _budget(
    budget: dict[str, Any],
    axes: dict[str, list[Any]],
    base: TrainConfig,
    where: str,
    override: int | None,
) -> dict[int, int] | int:
    if override is not None:
        check_int("--steps", override, 1, MAX_STEPS)
        return override
    if set(budget) - {"steps"} or "steps" not in budget:
        raise ValueError(
            f"{where}: [budget] needs steps (env steps per trial, or a table "
            "of them per level) and nothing else"
        )
    steps = budget["steps"]
    if isinstance(steps, Mapping):
        levels = axes.get("level", [base.level])
        per: dict[int, int] = {}
        for key, value in steps.items():
            if not key.isdigit():
                raise ValueError(f"{where}: [budget] steps key {key!r} must be a level")
            check_int(f"{where}: [budget] steps.{key}", value, 1, MAX_STEPS)
            per[int(key)] = value
        missing = [lv for lv in levels if lv not in per]
        if missing:
            raise ValueError(f"{where}: [budget] steps has no budget for level {missing[0]}")
        return per
    check_int(f"{where}: [budget] steps", steps, 1, MAX_STEPS)
    return steps


def _baselines(value: Any, where: str) -> tuple[str, ...]:
    from fdm_explorer.policies.baselines import BASELINES

    if value == "all":
        return tuple(BASELINES)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(
            f'{where}: baselines = {value!r} must be "all" or a list of '
            f"names ({', '.join(BASELINES)})"
        )
    bad = [v for v in value if v not in BASELINES]
    if bad:
        raise ValueError(
            f"{where}: baselines: unknown policy {bad[0]!r} (available: {', '.join(BASELINES)})"
        )
    if len(set(value)) != len(value):
        raise ValueError(f"{where}: baselines = {value!r} repeats a name")
    return tuple(value)


def value_text(value: Any) -> str:
    """An axis value as trial ids and labels write it (None: ``none``)."""
    if value is None or value == "":
        return "none"
    if isinstance(value, Mapping):
        return str(value.get("name") or "+".join(f"{k}={value_text(v)}" for k, v in value.items()))
    if isinstance(value, list):
        return "x".join(map(str, value))
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def slug(parts: list[str]) -> str:
    """A folder name of ``parts`` (long ones shortened with a hash)."""
    text = re.sub(r"[^A-Za-z0-9_.=-]+", "_", "-".join(parts))
    if len(text) > 60:
        text = text[:48] + "-" + hashlib.sha256(text.encode()).hexdigest()[:10]
    return text


def label(values: Mapping[str, Any], keys: list[str]) -> str:
    """``key=value`` of ``keys`` (``level`` written ``level 3``), or ``all`` for none."""
    parts = [f"level {values[k]}" if k == "level" else f"{k}={value_text(values[k])}" for k in keys]
    return ", ".join(parts) or "all"


def _trials(sweep: Sweep, where: str) -> list[Trial]:
    keys = list(sweep.axes)
    combos = list(itertools.product(*sweep.axes.values()))
    if len(combos) > MAX_TRIALS:
        raise ValueError(f"{where}: [axes] make {len(combos):,} trials, more than {MAX_TRIALS:,}")
    trials, seen = [], set()
    for combo in combos:
        values = dict(zip(keys, combo, strict=True))
        changes = {k2: v2 for k, v in values.items() for k2, v2 in changes_of(k, v).items()}
        level = changes.get("level", sweep.base.level)
        steps = sweep.steps if isinstance(sweep.steps, int) else sweep.steps[level]
        try:
            cfg = config_from(sweep.base, **changes, steps=steps)
        except ValueError as exc:
            raise ValueError(f"{where}: trial {values}: {exc}") from None
        tid = slug(
            [
                f"{k}{value_text(v)}" if k in ("level", "seed") else f"{k}={value_text(v)}"
                for k, v in values.items()
            ]
        )
        if tid in seen:
            raise ValueError(f"{where}: two trials would share the id {tid!r}")
        seen.add(tid)
        method = "sac" + (f" ({label(values, sweep.method_axes)})" if sweep.method_axes else "")
        trials.append(
            Trial(
                id=tid,
                values=values,
                config=cfg,
                method=method,
                tests=_test_tasks(sweep, values, cfg, where),
            )
        )
    return trials


def _test_tasks(
    sweep: Sweep,
    values: dict[str, Any],
    cfg: TrainConfig,
    where: str,
) -> tuple[tuple[str, dict[str, Any], str], ...]:
    own = label(values, sweep.task_axes)
    if not sweep.tests:
        return (("", cfg.to_dict(), own),)
    out = []
    for name, over in sweep.tests:
        try:
            ev = cfg.replace(**over).to_dict()
        except ValueError as exc:
            raise ValueError(f"{where}: [test] on {name!r} for trial {values}: {exc}") from None
        out.append((name, ev, f"{own}, on {name}" if sweep.task_axes else f"on {name}"))
    return tuple(out)


def _compare(value: Any, sweep: Sweep, where: str) -> tuple[dict[str, Any], ...]:
    if not isinstance(value, list):
        raise ValueError(f"{where}: compare must be an array of tables ([[compare]])")
    out = []
    for i, c in enumerate(value):
        w = f"{where}: [[compare]] {i + 1}"
        if not isinstance(c, Mapping) or set(c) - {"x", "y", "metric"} or not {"x", "y"} <= set(c):
            raise ValueError(f"{w} needs x and y (and optionally metric), got {c!r}")
        metric = c.get("metric", "tracking_success_rate")
        if metric not in REPORTED:
            raise ValueError(f"{w}: metric {metric!r} is not one of {', '.join(REPORTED)}")
        sides = [method_of(c[s], sweep, f"{w}: {s}") for s in ("x", "y")]
        out.append({"x": sides[0], "y": sides[1], "metric": metric})
    return tuple(out)


def method_of(side: Any, sweep: Sweep, where: str) -> str:
    """The method a comparison's side names: ``"sac"`` (when no method axis is swept), a
    baseline of the sweep, or a table of method-axis values selecting one SAC method."""
    if isinstance(side, str):
        if side in sweep.baselines:
            return side
        if side == "sac":
            methods = sorted({t.method for t in sweep.trials})
            if len(methods) > 1:
                raise ValueError(
                    f"{where} = 'sac' is ambiguous: the sweep trains "
                    f"{len(methods)} methods; name one by its axis values, e.g. "
                    f"{{{sweep.method_axes[0]} = ...}}"
                )
            return methods[0]
        raise ValueError(
            f"{where} = {side!r} is not 'sac' nor a baseline of the sweep "
            f"({', '.join(sweep.baselines) or 'none'})"
        )
    if isinstance(side, Mapping):
        bad = [k for k in side if k not in sweep.method_axes]
        if bad:
            raise ValueError(
                f"{where}: {bad[0]!r} is not a method axis of the sweep "
                f"({', '.join(sweep.method_axes) or 'none'})"
            )
        chosen = {
            t.method
            for t in sweep.trials
            if all(value_text(t.values[k]) == value_text(v) for k, v in side.items())
        }
        if len(chosen) != 1:
            raise ValueError(
                f"{where} = {dict(side)!r} selects {len(chosen)} methods: give "
                "a value of every method axis, each one on its axis"
            )
        return chosen.pop()
    raise ValueError(f"{where} = {side!r} must be 'sac', a baseline or a table of axis values")


def trial_cpus(sweep: Sweep, t: Trial) -> int:
    """The CPUs a trial asks Ray for: a linked axis value's ``cpus``, else [resources]'."""
    for v in t.values.values():
        if isinstance(v, Mapping) and "cpus" in v:
            return int(v["cpus"])
    return sweep.cpus


def specs(sweep: Sweep) -> list[dict[str, Any]]:
    """What each Ray task gets: the trials, then one baseline evaluation per baseline and
    task (plain dicts: they travel to the workers)."""
    test = {"seed": sweep.test_seed, "episodes": sweep.test_episodes}
    out = [
        {
            "id": t.id,
            "kind": "sac",
            "values": t.values,
            "config": t.config.to_dict(),
            "method": t.method,
            "test": test,
            "cpus": trial_cpus(sweep, t),
            "tests": [{"name": n, "config": c, "task": k} for n, c, k in t.tests],
        }
        for t in sweep.trials
    ]
    firsts: dict[str, Trial] = {}
    for t in sweep.trials:
        for _, _, task in t.tests:
            firsts.setdefault(task, t)
    for task, t in firsts.items():
        name_, cfg, _ = next(x for x in t.tests if x[2] == task)
        task_values = {k: t.values[k] for k in sweep.task_axes}
        parts = [f"{k}{value_text(v)}" for k, v in task_values.items()]
        for name in sweep.baselines:
            tid = slug(["baseline", name, *parts, *([f"on-{name_}"] if name_ else [])])
            out.append(
                {
                    "id": tid,
                    "kind": "baseline",
                    "policy": name,
                    "values": task_values,
                    "config": cfg,
                    "method": name,
                    "test": test,
                    "cpus": 1,
                    "tests": [{"name": name_, "config": cfg, "task": task}],
                }
            )
    return out
