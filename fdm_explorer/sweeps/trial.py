"""One trial of a sweep, as a Ray worker runs it (no Ray here: plain functions of the
sweep's folder, which every node must reach).

``DIR/trials/<id>/`` is the trial's run directory (resumable with ``train --resume``);
``DIR/records/`` holds ``<id>.attempts.jsonl`` (one line per attempt and failure) and
``<id>.json`` (the finished record: status, result rows, sha256 of the run's files;
:func:`finished` reads it, :func:`damaged` checks the files). These records are the
package's one resume store: ``reproduce --jobs`` and ``transfer`` record here too
(:func:`write_record`, :func:`record_once`). A trial resumes from its checkpoint, starts
again without one, and is only evaluated once trained; its selected model then flies the
sweep's test episodes. The folder is described in docs/sweeps.md."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text, dumps, now_iso, write_json
from fdm_explorer.protocol import EvalSpec, evaluate_spec

#: Summary keys of an evaluation that are no metric (they say what was flown).
NOT_METRICS = (
    "policy",
    "scenario",
    "dynamics",
    "aircraft",
    "target",
    "boundary",
    "seed",
    "workers",
    "level",
    "tau_s",
    "wall_s",
)


def run_dir(out: Path, tid: str) -> Path:
    return out / "trials" / tid


def record_path(out: Path, tid: str, suffix: str = ".json") -> Path:
    return out / "records" / f"{tid}{suffix}"


def finished(out: Path, tid: str) -> dict[str, Any] | None:
    """The record of a finished trial (status ``ok``), else None."""
    try:
        row = json.loads(record_path(out, tid).read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("status") == "ok" else None


def write_record(out: Path, tid: str, rec: dict[str, Any]) -> dict[str, Any]:
    """Record ``tid`` finished (status ``ok``) with the fields of ``rec``, atomically;
    returns the record :func:`finished` reads back."""
    rec = {"status": "ok", "trial": tid, **rec}
    path = record_path(out, tid)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, rec)
    return rec


def record_once(out: Path, kind: str, key: dict[str, Any], compute: Callable[[], Any]) -> Any:
    """``compute()``'s result for ``key`` (JSON), recorded once under ``out``: read back from
    the record ``<kind>-<sha256 of key>`` when one finished, else computed and recorded
    (an unreadable record is computed again). So a command run again on its folder
    computes only what an earlier one did not finish."""
    text = json.dumps(key, sort_keys=True)
    tid = f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"
    rec = finished(out, tid)
    if rec is None or rec.get("key") != text:
        rec = write_record(out, tid, {"key": text, "result": compute()})
    return rec["result"]


def attempts(out: Path, tid: str) -> list[dict[str, Any]]:
    """The lines of the trial's attempts record (starts and failures)."""
    path = record_path(out, tid, ".attempts.jsonl")
    if not path.is_file():
        return []
    lines = []
    for ln in path.read_text().splitlines():
        try:
            lines.append(json.loads(ln))
        except ValueError:
            continue  # a line torn by a killed worker
    return lines


def append_record(out: Path, tid: str, entry: dict[str, Any]) -> None:
    """One line onto the trial's attempts record (flushed to disk)."""
    path = record_path(out, tid, ".attempts.jsonl")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(dumps(entry) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def training_state(rd: Path, total: int) -> tuple[str, int]:
    """What a run directory holds: ``("new", 0)`` (nothing to resume: start afresh),
    ``("resume", step)`` or ``("trained", step)``."""
    from fdm_explorer.learning.train import latest_checkpoint

    if not (rd / "config.toml").is_file():
        return "new", 0
    found = latest_checkpoint(rd)
    if found is None:
        return "new", 0
    step = int(found[1]["timesteps"])
    return ("trained" if step >= total else "resume"), step


def clear_run_dir(rd: Path) -> None:
    """Empty a run directory that holds no checkpoint (an attempt that left none: nothing
    to keep) for a new training, holding its lock: a directory another process trains in
    is a one-line ``ValueError`` and is left as it is."""
    from fdm_explorer.learning.train import LOCK_FILE, lock_run_dir

    if not rd.is_dir():
        return
    lock = lock_run_dir(rd, "trial folder")
    try:
        for p in rd.iterdir():
            if p.name == LOCK_FILE:
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    finally:
        lock.close()


def _train(cfg: Any, rd: Path, state: str) -> dict[str, Any] | None:
    from fdm_explorer.learning.train import resume, train

    if state == "resume":
        return resume(rd, command=["fdm-explorer", "train", "--resume", str(rd)])
    if state == "new":
        clear_run_dir(rd)
        return train(cfg, rd, command=["fdm-explorer", "sweep"])
    return None


def train_or_resume(
    cfg: Any, run_dir: Path, *, progress: bool = False, command: list[str] | None = None
) -> dict[str, Any]:
    """:func:`fdm_explorer.learning.train.train` into ``run_dir``, or, where an earlier
    attempt left a checkpoint there, ``resume`` from it; a completed training is not
    trained again (its summary read back from run.json and best_model.json). The
    trainer of the experiments' Ray tasks (``reproduce --jobs``, ``transfer --address``)."""
    from fdm_explorer.learning.train import resume, train

    state, _ = training_state(run_dir, cfg.total_steps)
    if state == "resume":
        return resume(run_dir, progress=progress, command=command)
    if state == "new":
        clear_run_dir(run_dir)  # an attempt that left no checkpoint: nothing to keep
        return train(cfg, run_dir, progress=progress, command=command)
    run = json.loads((run_dir / "run.json").read_text())
    best_path = run_dir / "best_model.json"
    best = json.loads(best_path.read_text()) if best_path.is_file() else None
    return {**run["result"], "best": best, "stopped_early": False, "out_of_time": False}


def file_hashes(rd: Path) -> dict[str, str]:
    """The sha256 of each file at the top level of the run directory ``rd`` (its lock
    aside; ``checkpoints/`` and ``tb/`` are not the result)."""
    from fdm_explorer.learning.checkpoint import file_sha256
    from fdm_explorer.learning.train import LOCK_FILE

    return {
        p.name: file_sha256(p) for p in sorted(rd.iterdir()) if p.is_file() and p.name != LOCK_FILE
    }


def damaged(out: Path, rec: dict[str, Any]) -> str | None:
    """What is missing or damaged of a finished trial's files (checked against the sha256
    of its record; a record without them: its model file), or None."""
    rd = run_dir(out, rec.get("trial", ""))
    files = rec.get("files")
    if not isinstance(files, dict):
        model = (rec.get("rows") or [{}])[0].get("model")
        files = {model: None} if isinstance(model, str) else {}
    from fdm_explorer.learning.checkpoint import file_sha256

    for name, digest in files.items():
        path = rd / name
        if not path.is_file():
            return f"{path} is missing"
        if digest is not None and file_sha256(path) != digest:
            return f"{path} is damaged (its sha256 is not the one recorded)"
    return None


def run_trial(spec: dict[str, Any], out: str) -> dict[str, Any]:
    """Train (or resume) one trial and fly its selected model on the held-out episodes;
    writes and returns its result row. ``spec``: :func:`trial_spec`."""
    from fdm_explorer.learning.settings import config_from

    out_p = Path(out)
    tid = spec["id"]
    cfg = config_from(**spec["config"])
    rd = run_dir(out_p, tid)
    state, step = training_state(rd, cfg.total_steps)
    n = sum(1 for a in attempts(out_p, tid) if "pid" in a) + 1
    append_record(
        out_p,
        tid,
        {
            "attempt": n,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "at": now_iso(),
            "found": state,
            "from_step": step,
        },
    )
    t0 = time.perf_counter()
    _train(cfg, rd, state)
    train_s = time.perf_counter() - t0
    model = rd / "best_model.zip"
    if not model.is_file():
        model = rd / "final_model.zip"
    run = json.loads((rd / "run.json").read_text())
    result = run.get("result", {})
    best = _best(rd)
    common = {
        "status": "ok",
        "attempts": n,
        "resumed_from_step": step if state == "resume" else None,
        "host": socket.gethostname(),
        "train_s": round(train_s, 3),
        "run_train_wall_s": result.get("train_wall_s"),
        "timesteps": result.get("timesteps"),
        "episodes_trained": result.get("episodes"),
        "best_validation_step": best.get("timesteps"),
        "best_validation_tracking": best.get("tracking_success_rate"),
        "model": model.name,
    }
    rows = []
    for test in spec["tests"]:
        got = evaluate_spec(
            test_spec(test["config"], "sac", spec["test"], model=str(model), workers=spec["cpus"])
        )
        rows.append(
            {
                **base_row(spec, "sac", test),
                **common,
                "eval_s": round(got.pop("wall_s"), 3),
                **metrics_of(got),
            }
        )
    return _record(out_p, tid, rows, time.perf_counter() - t0, rd)


def _record(
    out: Path, tid: str, rows: list[dict[str, Any]], wall_s: float, rd: Path | None = None
) -> dict[str, Any]:
    """Write the finished trial's record (its rows, each with the trial's wall time, and
    the sha256 of its run directory ``rd``'s files)."""
    for r in rows:
        r["wall_s"] = round(wall_s, 3)
    return write_record(
        out,
        tid,
        {
            "attempts": rows[0]["attempts"],
            "host": rows[0]["host"],
            "wall_s": round(wall_s, 3),
            "rows": rows,
            **({"files": file_hashes(rd)} if rd is not None else {}),
        },
    )


def _best(rd: Path) -> dict[str, Any]:
    try:
        best = json.loads((rd / "best_model.json").read_text())
    except (OSError, ValueError):
        return {}
    return best if isinstance(best, dict) else {}


def test_spec(
    config: dict[str, Any],
    name: str,
    test: dict[str, int],
    *,
    model: str | None = None,
    workers: int = 1,
) -> EvalSpec:
    """``name`` (a baseline, or ``model``'s agent) on the held-out test episodes of the task
    of ``config`` (a TrainConfig's dict), for :func:`~fdm_explorer.protocol.evaluate_spec`."""
    return EvalSpec(
        name,
        dynamics=config["dynamics"],
        level=config["level"],
        target=config["target"],
        episodes=test["episodes"],
        seed=test["seed"],
        scenario=config["scenario"],
        aircraft=config["aircraft"],
        tau=config["cycle_s"],
        boundary=config["boundary"],
        model=model,
        workers=workers,
    )


def metrics_of(summary: dict[str, Any]) -> dict[str, Any]:
    """The scalar metrics of an evaluation summary (the results table's metric columns)."""
    return {
        k: v
        for k, v in sorted(summary.items())
        if k not in NOT_METRICS
        and (v is None or isinstance(v, (int, float)))
        and not isinstance(v, bool)
    }


def base_row(spec: dict[str, Any], policy: str, test: dict[str, Any]) -> dict[str, Any]:
    """The settings part of a result row: id, kind, policy, method, (test) task, the test
    task's name and the axis values."""
    return {
        "trial": spec["id"],
        "kind": spec["kind"],
        "policy": policy,
        "method": spec["method"],
        "task": test["task"],
        "test": test["name"],
        **spec["values"],
    }


def run_baseline(spec: dict[str, Any], out: str) -> dict[str, Any]:
    """One baseline on one task's held-out episodes; writes and returns its result row."""
    out_p = Path(out)
    n = sum(1 for a in attempts(out_p, spec["id"]) if "pid" in a) + 1
    append_record(
        out_p,
        spec["id"],
        {"attempt": n, "pid": os.getpid(), "host": socket.gethostname(), "at": now_iso()},
    )
    t0 = time.perf_counter()
    rows = []
    for test in spec["tests"]:
        got = evaluate_spec(
            test_spec(test["config"], spec["policy"], spec["test"], workers=spec["cpus"])
        )
        rows.append(
            {
                **base_row(spec, spec["policy"], test),
                "status": "ok",
                "attempts": n,
                "host": socket.gethostname(),
                "eval_s": round(got.pop("wall_s"), 3),
                **metrics_of(got),
            }
        )
    return _record(out_p, spec["id"], rows, time.perf_counter() - t0)


def record_failure(out: Path, spec: dict[str, Any], error: str, attempt: int, final: bool) -> None:
    """The driver's record of a failed attempt; ``final``: no attempt is left, the trial's
    record says ``failed`` with this error."""
    append_record(out, spec["id"], {"attempt": attempt, "at": now_iso(), "error": error})
    if final:
        rec = {"status": "failed", "trial": spec["id"], "attempts": attempt, "error": error}
        atomic_write_text(record_path(out, spec["id"]), dumps(rec, indent=1) + "\n")
