"""The sweep folder's files that are not a trial's: the grid as given (``sweep.toml``, and
``sweep.json``: the command's overrides), and the results table ``results.csv``, one row
per trial and per baseline evaluation, rewritten from the records (``records/``) after
every result (atomically: a reader never sees half a table).

Columns, in this order: ``trial``, ``kind`` (``sac`` or ``baseline``), ``policy``,
``method``, ``task``, ``test`` (the name of the ``[test] on`` task, empty for the trial's
own), the sweep's axes, ``status`` (``ok``, ``failed`` or ``pending``), ``attempts``,
``retries`` (attempts - 1), ``error`` (a failed trial's last), the costs (``wall_s``,
``train_s``, ``eval_s``, ``host``, ``resumed_from_step``...), then every metric of the
held-out evaluation (``capture_rate``, ``tracking_success_rate``, ``mar``... : the
reported ones always, even before any trial finished), sorted by name. An empty cell is
a value that does not apply or is missing (None).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text
from fdm_explorer.sweeps import trial as tr
from fdm_explorer.sweeps.folder import GRID, GRID_JSON, check_out, write_out
from fdm_explorer.sweeps.grid import REPORTED, Sweep, load_sweep, specs, value_text

RESULTS = "results.csv"
#: The columns before the axes, and those after them before the metrics.
HEAD = ("trial", "kind", "policy", "method", "task", "test")
COSTS = (
    "status",
    "attempts",
    "retries",
    "error",
    "wall_s",
    "train_s",
    "eval_s",
    "host",
    "resumed_from_step",
    "timesteps",
    "episodes_trained",
    "run_train_wall_s",
    "best_validation_step",
    "best_validation_tracking",
    "model",
)


def prepare_out(out: Path, sweep: Sweep, overrides: dict[str, Any]) -> None:
    """Make the sweep folder ``out`` or check that it holds this very sweep (the same plan:
    a rerun continues it); one-line ``ValueError`` else (:mod:`fdm_explorer.sweeps.folder`,
    whose lock the sweep command holds around it)."""
    check_out(out, sweep, overrides)
    write_out(out, sweep, overrides)


def open_sweep(out: Path) -> Sweep:
    """The sweep a folder holds (its ``sweep.toml`` with the overrides it was run with)."""
    grid = out / GRID
    if not grid.is_file():
        raise ValueError(
            f"{str(out)!r} holds no sweep (no {GRID}): give the --out-dir folder "
            "of fdm-explorer sweep"
        )
    meta = json.loads((out / GRID_JSON).read_text()) if (out / GRID_JSON).is_file() else {}
    sweep = load_sweep(grid, steps=(meta.get("overrides") or {}).get("steps"))
    if meta.get("name"):
        sweep = Sweep(**{**sweep.__dict__, "name": meta["name"]})
    return sweep


def rows(out: Path, sweep: Sweep) -> list[dict[str, Any]]:
    """Every task's row (trials first, then the baselines), ``pending`` where no record is."""
    out_rows = []
    for spec in specs(sweep):
        try:
            rec = json.loads(tr.record_path(out, spec["id"]).read_text())
        except (OSError, ValueError):
            rec = {
                "status": "pending",
                "attempts": sum(1 for a in tr.attempts(out, spec["id"]) if "pid" in a),
            }
        rows = rec.get("rows") if rec.get("status") == "ok" else None
        if not rows:
            rows = [
                {
                    **tr.base_row(spec, spec.get("policy", "sac"), test),
                    "status": rec.get("status"),
                    "attempts": rec.get("attempts"),
                    "error": rec.get("error"),
                }
                for test in spec["tests"]
            ]
        for row in rows:
            if isinstance(row.get("attempts"), int):
                row["retries"] = max(0, row["attempts"] - 1)
            out_rows.append(row)
    return out_rows


def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(round(value, 10))
    if isinstance(value, (list, tuple)):
        return value_text(list(value))
    return str(value)


def write_table(out: Path, sweep: Sweep) -> Path:
    """``results.csv`` from the records (see the module's doc)."""
    table = rows(out, sweep)
    fixed = [*HEAD, *sweep.axes, *COSTS]
    metrics = sorted(({k for r in table for k in r} | set(REPORTED)) - set(fixed))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(fixed + metrics)
    for r in table:
        w.writerow([cell(r.get(k)) for k in fixed + metrics])
    path = out / RESULTS
    atomic_write_text(path, buf.getvalue())
    return path


def read_table(out: Path) -> list[dict[str, Any]]:
    """``results.csv`` as dicts: numbers as float, empty cells as None, text as str."""
    path = out / RESULTS
    if not path.is_file():
        raise ValueError(f"{str(out)!r} has no {RESULTS}: run its sweep first")
    with path.open(newline="") as fh:
        return [{k: value_of(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def value_of(text: str) -> Any:
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text
