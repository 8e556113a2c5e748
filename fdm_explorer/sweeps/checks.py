"""What a sweep checks before it runs anything, and what ``report`` checks before it
writes: every trial's resolved configuration with the checks ``fdm-explorer train``
makes before it writes a run (:func:`check_trials`: the env built: scenario, aircraft,
JSBSim's FDM rate against the cycle; an ``init_model`` read and fitted to it), so that a
value ``train`` would refuse is one line and exit 2 before Ray starts, not a trial
failing at run time; and ``results.csv`` against the sweep's plan (:func:`read_results`)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from fdm_explorer.sweeps.grid import REPORTED, Sweep, specs

#: The settings that decide what :func:`check_trials` builds (trials equal in these are
#: checked once).
CHECKED = (
    "dynamics",
    "level",
    "target",
    "cycle_s",
    "aircraft",
    "scenario",
    "boundary",
    "init_model",
    "net_arch",
    "activation",
)


def check_config(cfg: Any) -> None:
    """``train``'s checks of ``cfg`` before anything is written (one-line ``ValueError``):
    its env (one, in this process) and its ``init_model``."""
    from fdm_explorer.learning.train import make_env

    env = make_env(cfg.replace(workers=1), num_envs=1)
    try:
        if cfg.init_model is not None:
            from fdm_explorer.learning.finetune import check_init_model

            check_init_model(cfg.init_model, env, cfg.net_arch, cfg.activation)
    finally:
        env.close()


def check_trials(sweep: Sweep, where: str) -> None:
    """:func:`check_config` of every trial of ``sweep`` (each distinct one once); the first
    refusal is one line naming ``where`` (the sweep file) and the trial."""
    seen: set[str] = set()
    for t in sweep.trials:
        key = repr([getattr(t.config, k) for k in CHECKED])
        if key in seen:
            continue
        seen.add(key)
        try:
            check_config(t.config)
        except ValueError as exc:
            raise ValueError(f"{where}: trial {t.id}: {' '.join(str(exc).split())}") from None


#: Columns of results.csv that hold numbers (with every metric column): empty or finite.
NUMERIC = (
    "attempts",
    "retries",
    "wall_s",
    "train_s",
    "eval_s",
    "resumed_from_step",
    "timesteps",
    "episodes_trained",
    "run_train_wall_s",
    "best_validation_step",
    "best_validation_tracking",
)
STATUSES = ("ok", "failed", "pending")


def read_results(out: Path, sweep: Sweep) -> list[dict[str, Any]]:
    """``results.csv`` of the sweep folder ``out`` checked against ``sweep``'s plan, as
    :func:`~fdm_explorer.sweeps.table.read_table` gives it: a UTF-8 CSV with every column
    the table writes, each planned task (trial or baseline, and test task) in one row
    whose settings are the plan's, a known status, and every number (every metric) finite
    or empty (missing). Else a one-line ``ValueError`` naming the file, the row and the
    column (and how to write the table again from the trials' records)."""
    from fdm_explorer.sweeps.table import COSTS, HEAD, RESULTS, value_of

    path = out / RESULTS
    if not path.is_file():
        raise ValueError(f"{str(out)!r} has no {RESULTS}: run its sweep first")
    fix = (
        f"; the report is left as it was (rerun fdm-explorer sweep {out / 'sweep.toml'} "
        f"--out-dir {out} to write {RESULTS} again from the trials' records)"
    )
    text = path.read_bytes().decode("utf-8", errors="surrogateescape")
    reader = csv.reader(io.StringIO(text, newline=""))
    table = _rows(reader, path, fix)
    if not table:
        raise ValueError(f"{path} is empty (no header row){fix}")
    header, body = table[0][1], table[1:]
    fixed = [*HEAD, *sweep.axes, *COSTS]
    where = f"{path}: header row"
    for col in [*fixed, *REPORTED]:
        if col not in header:
            raise ValueError(f"{where}: column {col!r} is missing{fix}")
    if len(set(header)) != len(header):
        raise ValueError(f"{where}: a column is named twice{fix}")
    plan = {(s["id"], t["name"]): (s, t) for s in specs(sweep) for t in s["tests"]}
    seen: dict[tuple[str, str], int] = {}
    out_rows = []
    for n, (line, cells) in enumerate(body, start=1):
        where = f"{path}: row {n} (line {line})"
        if len(cells) != len(header):
            raise ValueError(
                f"{where} has {len(cells)} of {len(header)} columns (a truncated "
                f"or damaged file){fix}"
            )
        for col, value in zip(header, cells, strict=True):
            if any("\udc80" <= ch <= "\udcff" for ch in value):
                raise ValueError(f"{where}, column {col!r}: not UTF-8 text{fix}")
        row = dict(zip(header, cells, strict=True))
        key = (row["trial"], row["test"])
        if key not in plan:
            raise ValueError(
                f"{where}, column 'trial': {row['trial']!r}"
                + (f" (test {row['test']!r})" if row["test"] else "")
                + f" is no task of the sweep's plan{fix}"
            )
        if key in seen:
            raise ValueError(
                f"{where}: trial {row['trial']!r} appears again (row {seen[key]}){fix}"
            )
        seen[key] = n
        _check_row(row, plan[key], header, [*HEAD, *sweep.axes], fixed, where, fix)
        out_rows.append({k: value_of(v) for k, v in row.items()})
    for (tid, test), _ in plan.items():
        if (tid, test) not in seen:
            raise ValueError(
                f"{path} has no row for trial {tid!r}"
                + (f" (test {test!r})" if test else "")
                + f"{fix}"
            )
    return out_rows


def _rows(reader: Any, path: Path, fix: str) -> list[tuple[int, list[str]]]:
    """``(line, cells)`` of each non-blank CSV record."""
    rows = []
    try:
        for cells in reader:
            if cells:
                rows.append((reader.line_num, cells))
    except csv.Error as exc:
        raise ValueError(f"{path}: line {reader.line_num}: not CSV ({exc}){fix}") from None
    return rows


def _check_row(
    row: dict[str, str],
    planned: tuple[dict[str, Any], dict[str, Any]],
    header: list[str],
    settings: list[str],
    fixed: list[str],
    where: str,
    fix: str,
) -> None:
    from fdm_explorer.sweeps.table import cell
    from fdm_explorer.sweeps.trial import base_row

    spec, test = planned
    want = {k: cell(v) for k, v in base_row(spec, spec.get("policy", "sac"), test).items()}
    for col in settings:
        if row[col] != want.get(col, ""):
            raise ValueError(
                f"{where}, column {col!r}: {row[col]!r}, the plan's {want.get(col, '')!r}{fix}"
            )
    if row["status"] not in STATUSES:
        raise ValueError(
            f"{where}, column 'status': {row['status']!r} is not one of {', '.join(STATUSES)}{fix}"
        )
    for col in [*NUMERIC, *(c for c in header if c not in fixed)]:
        value = row[col]
        if value == "":
            continue
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"{where}, column {col!r}: {value!r} is not a number{fix}") from None
        if not math.isfinite(number):
            raise ValueError(
                f"{where}, column {col!r}: {value} is not finite (an empty cell "
                f"marks a missing value){fix}"
            )
