"""Running an experiment's trainings as Ray tasks (``reproduce --jobs N`` on a local Ray of
N CPUs, ``reproduce --address ADDR`` on a cluster), continuably.

The folder of such a run holds ``plan.json`` (the plan, written before the first training)
and, in ``records/``, each finished run's record (training summary and held-out
evaluation), written when its task returns, in the sweep's resume store
(:mod:`fdm_explorer.sweeps.trial`). Rerunning the same
command with the same ``--out-dir`` accepts that folder when its plan is the same: the
finished runs are read back (nothing trained or evaluated again), the others resume from
their last checkpoint (:func:`fdm_explorer.sweeps.trial.train_or_resume`). Any other
non-empty folder, or one of another plan, is refused in one line.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fdm_explorer.files import check_out_dir
from fdm_explorer.sweeps import trial

#: The plan of a continuable experiment, in its output folder.
PLAN_FILE = "plan.json"
#: Plan keys that may differ between the first command and the one that continues it (how
#: many runs at a time, and the estimate that follows from it).
FREE_KEYS = ("jobs", "estimate_s")


def comparable(plan: dict[str, Any]) -> dict[str, Any]:
    """The plan's dict (``Plan.to_dict()``) as JSON reads it back, without :data:`FREE_KEYS`."""
    from fdm_explorer.files import dumps

    return {k: v for k, v in json.loads(dumps(plan)).items() if k not in FREE_KEYS}


def check_continue_dir(out_dir: str | Path, plan: dict[str, Any]) -> Path:
    """``out_dir`` new, empty, or the folder of an earlier run of this ``plan`` (its
    ``plan.json``); else a one-line ``ValueError``."""
    out = Path(out_dir)
    path = out / PLAN_FILE
    if not path.is_file():
        return check_out_dir(out)
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"--out-dir {str(out)!r}: {PLAN_FILE} cannot be read ({exc}); "
            "name a new or empty folder"
        ) from None
    new = comparable(plan)
    old = {k: v for k, v in old.items() if k not in FREE_KEYS} if isinstance(old, dict) else {}
    if old != new:
        key = next((k for k in new if old.get(k) != new[k]), None) or next(iter(old), "plan")
        raise ValueError(
            f"--out-dir {str(out)!r} holds an experiment of another plan ({key}: "
            f"{old.get(key)!r} there, {new.get(key)!r} now): rerun its own command "
            "to continue it, or name a new or empty folder"
        )
    return out


def start(out: Path, plan: dict[str, Any]) -> None:
    """Write ``plan.json`` into ``out`` (created): from now on the folder is continuable."""
    from fdm_explorer.files import write_json

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / PLAN_FILE, comparable(plan))


def run_id(run_dir: str) -> str:
    """A run's id in the resume store: its run directory's path, ``/`` as ``-``
    (``level1/seed0``: ``level1-seed0``)."""
    return run_dir.replace("/", "-")


def finished_run(out: Path, run_dir: str) -> dict[str, Any] | None:
    """The record of the finished run of ``out / run_dir``, or None (none, or unreadable:
    run, resume, it again)."""
    rec = trial.finished(out, run_id(run_dir))
    return rec.get("run") if rec is not None else None


def record(out: Path, run: dict[str, Any]) -> None:
    """Record a finished run (:func:`fdm_explorer.sweeps.trial.write_record`)."""
    trial.write_record(out, run_id(run["run_dir"]), {"run": run})


def continue_command(command: Sequence[str] | None, out: Path) -> str:
    """The command line that continues an interrupted run into ``out``."""
    argv = list(command or ["fdm-explorer", "reproduce"])
    if "--out-dir" not in argv and not any(a.startswith("--out-dir=") for a in argv):
        argv += ["--out-dir", str(out)]
    return shlex.join(argv)


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    labels: Sequence[str],
    *,
    out: Path,
    address: str | None,
    cpus: int | None,
    retries: int,
    done: Callable[[Any], None],
    command: Sequence[str] | None,
    log: Callable[[str], None] | None,
) -> None:
    """``fn(*task)`` for every task as Ray tasks (:func:`fdm_explorer.sweeps.execute.ray_map`),
    each result recorded (:func:`record`) and handed to ``done``; on Ctrl-C ``log`` gets
    the command that continues."""
    from fdm_explorer.sweeps.execute import ray_map

    def arrived(_: int, result: Any) -> None:
        record(out, result[1])
        done(result)

    try:
        ray_map(
            fn,
            tasks,
            address=address,
            cpus=cpus,
            retries=retries,
            done=arrived,
            log=log,
            labels=labels,
        )
    except KeyboardInterrupt:
        if log is not None:
            log(
                f"interrupted; the finished runs are kept, continue with: "
                f"{continue_command(command, out)}"
            )
        raise
