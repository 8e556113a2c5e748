"""A Ray map with the sweep's fault tolerance, for the experiments that keep their own
plan and report (``fdm-explorer reproduce --address``): each task a Ray task of one CPU,
retried by the driver after a failure (an exception, or its worker process killed) up
to ``retries`` times, each result handed on as it arrives. A retried training resumes
from its last checkpoint (:func:`train_or_resume`)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fdm_explorer.sweeps.execute import error_line, init_ray, require


def train_or_resume(
    cfg: Any, run_dir: Path, *, progress: bool = False, command: list[str] | None = None
) -> dict[str, Any]:
    """:func:`fdm_explorer.learning.train.train` into ``run_dir``, or, where an earlier
    attempt left a checkpoint there, ``resume`` from it; a completed training is not
    trained again (its summary read back from run.json and best_model.json)."""
    from fdm_explorer.learning.train import resume, train
    from fdm_explorer.sweeps.trial import training_state

    state, _ = training_state(run_dir, cfg.total_steps)
    if state == "resume":
        return resume(run_dir, progress=progress, command=command)
    if state == "new":
        from fdm_explorer.sweeps.trial import clear_run_dir

        clear_run_dir(run_dir)  # an attempt that left no checkpoint: nothing to keep
        return train(cfg, run_dir, progress=progress, command=command)
    run = json.loads((run_dir / "run.json").read_text())
    best_path = run_dir / "best_model.json"
    best = json.loads(best_path.read_text()) if best_path.is_file() else None
    return {**run["result"], "best": best, "stopped_early": False, "out_of_time": False}


def ray_map(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    *,
    address: str | None,
    cpus: int | None,
    retries: int,
    done: Callable[[int, Any], None],
    log: Callable[[str], None] | None = None,
    labels: Sequence[str] | None = None,
    after: Sequence[int | None] | None = None,
) -> None:
    """``fn(*tasks[i])`` for every ``i`` as Ray tasks on a local Ray of ``cpus`` CPUs or
    the cluster at ``address``; ``done(i, result)`` in the order they finish. ``after[i]
    = j``: task ``i`` is submitted once task ``j`` (an earlier one) is done (a dependent
    task, e.g. a fine-tuning of ``j``'s model); if ``j`` fails, ``i`` is not run. A task
    out of attempts raises ``RuntimeError`` naming its error once the others finished;
    ``labels`` name the tasks in those lines (default: ``task <i + 1>``)."""
    ray = require("ray")
    init_ray(ray, address, cpus, False)
    remote = ray.remote(max_retries=0, retry_exceptions=False)(fn)
    tries = [0] * len(tasks)
    inflight: dict[Any, int] = {}
    failed: list[str] = []
    names = list(labels) if labels is not None else [f"task {i + 1}" for i in range(len(tasks))]
    after = list(after) if after is not None else [None] * len(tasks)

    def submit(i: int) -> None:
        tries[i] += 1
        inflight[remote.options(num_cpus=1).remote(*tasks[i])] = i

    def dependents(j: int) -> list[int]:
        return [i for i, a in enumerate(after) if a == j]

    def drop(j: int) -> None:  # j failed: what waits on it is not run
        for i in dependents(j):
            failed.append(f"{names[i]}: not run ({names[j]} failed)")
            drop(i)

    try:
        for i in range(len(tasks)):
            if after[i] is None:
                submit(i)
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in ready:
                i = inflight.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # the task's exception, or its worker died
                    err = error_line(exc)
                    if tries[i] > retries:
                        failed.append(f"{names[i]}: {err}")
                        drop(i)
                        continue
                    if log is not None:
                        log(f"{names[i]}: attempt {tries[i]} failed ({err}); retrying")
                    submit(i)
                    continue
                done(i, result)
                for k in dependents(i):
                    submit(k)
    except KeyboardInterrupt:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise
    finally:
        ray.shutdown()
    if failed:
        raise RuntimeError(
            f"{len(failed)} task(s) failed after {retries + 1} attempt(s): " + "; ".join(failed)
        )
