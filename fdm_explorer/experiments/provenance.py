"""What a model file says of itself: the training it came from (:func:`model_provenance`:
back end, aircraft, scenario, the model it was fine-tuned from) and what it cost
(:func:`model_cost`), read from the run directory it lies in (``config.toml``,
``run.json``, checkpoints) or, for a shipped agent, from its JSON report beside it
(``data/agents/<name>.json``). Used where a study reuses a given model
(:mod:`fdm_explorer.experiments.transfer`) and must report what it really is.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any


def model_cost(path: Path) -> dict[str, Any] | None:
    """The training cost of a model from the run directory it lies in: run.json's
    ``result``, else the newest checkpoint's state, else the ``training`` record of the
    report beside a shipped agent (``data/agents/<name>.json``); None if none is there."""
    from fdm_explorer.learning.train import latest_checkpoint

    run_dir = path.resolve().parent
    try:
        result = json.loads((run_dir / "run.json").read_text()).get("result")
    except (OSError, ValueError, AttributeError):
        result = None
    if result is None:
        found = latest_checkpoint(run_dir)
        result = found[1] if found is not None else None
    if result is None:
        try:
            result = json.loads(path.with_suffix(".json").read_text()).get("training")
        except (OSError, ValueError, AttributeError):
            result = None
    if not isinstance(result, dict) or "timesteps" not in result:
        return None
    # (run.json and checkpoints say train_wall_s / eval_wall_s, a shipped agent's report
    # train_s / validation_s)
    train_s: Any = result.get("train_wall_s", result.get("train_s", 0.0))
    eval_s: Any = result.get("eval_wall_s", result.get("validation_s", 0.0))
    return {
        "timesteps": result["timesteps"],
        "gradient_steps": result.get("gradient_steps"),
        "train_s": float(train_s) + float(eval_s),
    }


def model_provenance(path: Path) -> dict[str, Any] | None:
    """How a model was trained, from the run directory it lies in (its ``config.toml`` and
    ``run.json``): ``dynamics``, ``aircraft``, ``scenario`` and ``init_model`` (the model
    it was fine-tuned from, or None); None without a readable ``config.toml``."""
    from fdm_explorer.learning.train import load_config

    run_dir = path.resolve().parent
    try:
        cfg = load_config(run_dir / "config.toml")
    except ValueError:
        return report_provenance(path)
    try:
        init = json.loads((run_dir / "run.json").read_text()).get("init_model")
    except (OSError, ValueError, AttributeError):
        init = None
    init_path = init.get("path") if isinstance(init, dict) else cfg.init_model
    return {
        "dynamics": cfg.dynamics,
        "aircraft": cfg.aircraft or f"{cfg.dynamics} default",
        "scenario": cfg.scenario,
        "init_model": init_path,
        "source": str(run_dir / "config.toml"),
    }


def report_provenance(path: Path) -> dict[str, Any] | None:
    """:func:`model_provenance` of a shipped agent, from its JSON report beside it
    (``data/agents/<stem>.json``: the ``config`` it was trained with); None without one."""
    from fdm_explorer.policies.model_files import trained_task

    found = trained_task(path)
    if found is None or found[1].suffix != ".json":
        return None
    task, where = found
    try:
        report = json.loads(where.read_text())
        init = report.get("init_model") or (report.get("config") or {}).get("init_model")
        # the settings it was trained with (its ``config`` is the task it is flown on)
        trained = tomllib.loads(report.get("train_config") or "")
    except (OSError, ValueError, AttributeError, TypeError):
        init, trained = None, {}
    if trained.get("scenario"):
        task = {k: trained[k] for k in ("dynamics", "aircraft", "scenario") if k in trained}
    dynamics = task.get("dynamics", "kinematic")
    return {
        "dynamics": dynamics,
        "aircraft": task.get("aircraft") or f"{dynamics} default",
        "scenario": task["scenario"],
        "init_model": init.get("path") if isinstance(init, dict) else init,
        "source": str(where),
    }
