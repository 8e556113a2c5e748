"""What can be known of a trained agent's model file without torch: whether the path can
be one (:func:`check_model_path`, the first checks of
:func:`~fdm_explorer.policies.agents.read_model_data`) and the task it was trained on
(:func:`trained_task`, read from beside it). The command line uses them before it imports
torch, so a wrong path is refused at once."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def agents_dir() -> Path:
    """The checkout's ``data/agents/`` (the shipped agents), else the copy a non-editable
    install carries."""
    here = Path(__file__).resolve().parents[1]  # fdm_explorer/
    dirs = [here.parent / "data" / "agents", here / "data" / "agents"]
    return next((d for d in dirs if d.is_dir()), dirs[0])


def check_model_path(path: str | Path) -> Path:
    """``path`` as a Path if it can be a model file (it exists and is not a folder); a
    one-line ``ValueError`` naming it otherwise."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"model file {str(path)!r} does not exist")
    if p.is_dir():
        raise ValueError(
            f"model file {str(path)!r} is a directory: give the .zip file "
            "(e.g. RUN_DIR/best_model.zip)"
        )
    return p


#: The task settings of a training run that say where its agent flies (``TrainConfig``
#: names; ``cycle_s`` is the CLI's ``--tau``).
TASK_KEYS = ("dynamics", "scenario", "level", "target", "boundary", "aircraft", "cycle_s")


def trained_task(path: str | Path) -> tuple[dict[str, Any], Path] | None:
    """The task the model file ``path`` was trained on and the file that says so, or None.

    Read from beside the model, without loading it: a shipped agent's report
    ``<stem>.json`` (its ``config``), else the run directory's ``config.toml`` (the
    model's folder, or the run of a ``checkpoints/step-<T>/model.zip``). Only the
    :data:`TASK_KEYS` that are set are returned (a ``None`` target is the scenario's).
    """
    import tomllib

    model = Path(path)
    report = model.with_suffix(".json")
    candidates: list[tuple[Path, Any]] = [(report, lambda t: json.loads(t).get("config"))]
    for run in (model.parent, model.parent.parent.parent):
        candidates.append((run / "config.toml", tomllib.loads))
    for where, parse in candidates:
        try:
            table = parse(where.read_text())
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(table, dict) and table.get("scenario"):
            return {k: table[k] for k in TASK_KEYS if table.get(k) is not None}, where
    return None
