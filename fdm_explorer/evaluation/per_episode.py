"""Per-episode results: one CSV row per episode flown, for paired comparisons.

``fdm-explorer evaluate ... --per-episode PATH.csv`` (and ``baselines``) writes them.
Episode ``i`` of a seed is the same episode in every run (:mod:`fdm_explorer.evaluation.
runner`), so two policies' rows with the same ``(seed, episode)`` were flown from the same
start against the same target: compare them pair by pair
(:mod:`fdm_explorer.reports.paired`).

Columns: ``episode`` (its index in the run), ``seed``, ``policy``, ``termination``, then
every per-episode metric of :mod:`fdm_explorer.sim.metrics` (:data:`METRIC_COLUMNS`):
booleans as 0/1, ``time_to_capture_s`` empty where never captured, floats at full
precision (so the summary's figures are the columns' means: ``capture_rate`` the mean of
``captured``, ``tracking_success_rate`` of ``tracking_success``, ``mar`` of
``mean_reward``, ``hold_ratio`` and ``time_to_capture_s`` over the captured rows,
``nz_max_abs`` the largest).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text

#: The metric columns, in order (each a key of an episode's metrics dict).
METRIC_COLUMNS = (
    "captured",
    "tracking_success",
    "time_to_capture_s",
    "hold_ratio",
    "in_track_at_end",
    "steps",
    "episode_return",
    "mean_reward",
    "mean_distance_m",
    "final_distance_m",
    "bha_mean",
    "nz_max_abs",
    "ny_max_abs",
    "control_effort",
    "face_share",
)
#: Every column of the file, in order.
COLUMNS = ("episode", "seed", "policy", "termination", *METRIC_COLUMNS)
#: Columns read back as booleans / integers (the rest of the metrics as floats).
BOOL_COLUMNS = ("captured", "tracking_success", "in_track_at_end")
INT_COLUMNS = ("episode", "seed", "steps")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def rows(
    episodes: Sequence[dict[str, Any]], *, seed: int, policy: str, first: int = 0
) -> list[dict[str, str]]:
    """The CSV rows of ``episodes`` (their metrics dicts, in episode order from ``first``)."""
    return [
        {
            "episode": str(first + i),
            "seed": str(seed),
            "policy": policy,
            "termination": str(e["termination"]),
            **{k: _cell(e[k]) for k in METRIC_COLUMNS},
        }
        for i, e in enumerate(episodes)
    ]


def to_csv(runs: Iterable[list[dict[str, str]]]) -> str:
    """The CSV text of the rows of several runs (one header)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for run in runs:
        writer.writerows(run)
    return out.getvalue()


def write(path: str | Path, runs: Iterable[list[dict[str, str]]]) -> None:
    """Write :func:`to_csv` to ``path`` atomically."""
    atomic_write_text(Path(path), to_csv(runs))


def read(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a per-episode CSV, typed back (bool, int, float; None for an empty
    ``time_to_capture_s``); one-line ``ValueError`` naming the file for another layout."""
    path = Path(path)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            raise ValueError(
                f"{path}: not a per-episode CSV (its header is "
                f"{reader.fieldnames}, expected {', '.join(COLUMNS)})"
            )
        out = []
        for line, row in enumerate(reader, start=2):
            try:
                out.append(_typed(row))
            except ValueError as exc:
                raise ValueError(f"{path}, line {line}: {exc}") from None
    return out


def _typed(row: dict[str, str]) -> dict[str, Any]:
    typed: dict[str, Any] = {"policy": row["policy"], "termination": row["termination"]}
    for key in COLUMNS[4:] + ("episode", "seed"):
        text = row[key]
        if key in BOOL_COLUMNS:
            if text not in ("0", "1"):
                raise ValueError(f"{key} = {text!r} is not 0 or 1")
            typed[key] = text == "1"
        elif key in INT_COLUMNS:
            typed[key] = int(text)
        elif key == "time_to_capture_s" and text == "":
            typed[key] = None
        else:
            typed[key] = float(text)
    return typed
