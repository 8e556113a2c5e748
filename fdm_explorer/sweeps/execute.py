"""The package's one Ray driver (:func:`drive`), and a sweep run on it: every trial and
every baseline evaluation a Ray task with the CPUs the sweep file asks for, the finished
ones skipped, a failed one retried. The experiments that keep their own plan
(``reproduce --jobs``, ``transfer --address``) run their trainings on it too
(:func:`ray_map`).

The driver submits every unfinished task at once, waits on them with ``ray.wait`` and
writes each result row as it arrives (``results.csv`` rewritten from the records). Retries
are the driver's (``max_retries=0``): a failed attempt is recorded and resubmitted up to
``retries`` times, resuming from its checkpoint; a ``ValueError`` is not retried. With no
``address`` a local Ray starts on ``cpus`` CPUs; an ``address`` joins a running cluster
(docs/sweeps.md)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from fdm_explorer.sweeps import cluster
from fdm_explorer.sweeps import trial as tr
from fdm_explorer.sweeps.cluster import check_cpus, local_cpus, may_grow, reach
from fdm_explorer.sweeps.grid import Sweep, specs
from fdm_explorer.sweeps.table import write_table

INSTALL = "the sweep needs Ray and rliable: pip install fdm-explorer[sweep]"


def require(module: str) -> Any:
    """Import ``ray`` or ``rliable``; a one-line ``ValueError`` (exit 2) saying how to
    install it when it is missing."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ValueError(f"{module} is not installed: {INSTALL}") from None


def _run_spec(spec: dict[str, Any], out: str) -> dict[str, Any]:
    """The body of every Ray task."""
    if spec["kind"] == "sac":
        return tr.run_trial(spec, out)
    return tr.run_baseline(spec, out)


def error_line(exc: BaseException) -> str:
    """One line of a failed task's error: the trial's own exception where Ray wrapped one
    (``RayTaskError``), else Ray's (a crashed worker)."""
    cause = getattr(exc, "cause", None)
    err = cause if isinstance(cause, BaseException) else exc
    text = str(err).strip().splitlines()
    first = next((ln for ln in text if ln.strip() and not ln.startswith("ray::")), "")
    return f"{type(err).__name__}: {' '.join(first.split())[:300]}"


@dataclass
class Tally:
    """The sweep's counts, for the progress view."""

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    retried: int = 0
    running: int = 0
    started: float = field(default_factory=time.perf_counter)
    walls: list[float] = field(default_factory=list)
    best: tuple[float, str] | None = None
    slots: int = 1

    def eta_s(self) -> float | None:
        """Remaining work at the mean wall time of the tasks finished here, ``slots``
        (the cluster's CPUs) at a time."""
        left = self.total - self.skipped - self.done - self.failed
        if not self.walls or left <= 0:
            return None if left > 0 else 0.0
        return sum(self.walls) / len(self.walls) * left / max(1, self.slots)


def init_ray(
    ray: Any,
    address: str | None,
    cpus: int | None,
    dashboard: bool | None,
) -> tuple[bool, int]:
    """Start a local Ray (``cpus``) or join ``address``; ``(started here, cluster CPUs)``.
    A local Ray's workers inherit this process's environment (``PYTHONPATH`` included); a
    cluster's nodes need the package installed. A SIGTERM handler of this process (the
    sweep's: SIGTERM ends it as Ctrl-C does) is kept: ``ray.init`` replaces it with its own."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()
    before = signal.getsignal(signal.SIGTERM) if main else None
    kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
    if address:
        if cpus is not None:
            raise ValueError("--cpus sizes a local Ray: a cluster (--address) has its own")
        if address.startswith("ray://"):
            # Ray Client hands every keyword on to the server's ray.init: give none, and
            # keep its INFO lines ("Passing the following kwargs ...") off stderr
            import logging

            logging.getLogger("ray.client_builder").setLevel(logging.WARNING)
            ray.init(address=address)
        else:
            ray.init(address=address, **kwargs)
        started = False
    else:
        # "local": a Ray of its own, never one RAY_ADDRESS or `ray start` left on the machine
        ray.init(address="local", num_cpus=local_cpus(cpus), include_dashboard=dashboard, **kwargs)
        started = True
    if callable(before):
        signal.signal(signal.SIGTERM, before)
    return started, int(ray.cluster_resources().get("CPU", 1))


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    address: str | None = None,
    cpus: int | None = None,
    retries: int = 0,
    dashboard: bool | None = False,
    view: Callable[[Tally, str | None], None] | None = None,
    start: Callable[[], None] | None = None,
    note: Callable[[str], None] | None = None,
) -> Tally:
    """Run every unfinished task of ``sweep`` into ``out`` (see the module's doc); returns
    the counts. A finished trial whose files are missing or damaged (:func:`trial.damaged
    <fdm_explorer.sweeps.trial.damaged>`) is run again, its folder set aside, and ``note``
    says so in one line. Before anything is written: the CPUs the tasks ask for are
    checked, ``address`` reached (:mod:`fdm_explorer.sweeps.cluster`; a refusal is a
    ``ValueError``), then ``start`` is called (it writes the folder's own files). ``view``
    is told of every change (with one line for a finished, failed or retried task).
    Ctrl-C (``KeyboardInterrupt``) cancels the tasks in flight (their last checkpoints
    kept) and is raised on."""
    every = specs(sweep)
    redo = {}
    for s in every:
        rec = tr.finished(out, s["id"])
        why = tr.damaged(out, rec) if rec is not None and s["kind"] == "sac" else None
        if why is not None:
            redo[s["id"]] = why
    todo = [s for s in every if s["id"] in redo or tr.finished(out, s["id"]) is None]
    tally = Tally(total=len(every), skipped=len(every) - len(todo))
    ray = _connect(todo, address, cpus, dashboard, tally, note) if todo else None
    try:
        if start is not None:
            start()
        for tid, why in redo.items():
            _redo(out, tid, why)
        if redo and note is not None:
            note(
                f"{len(redo)} finished trial(s) run again, their files missing or damaged: "
                + "; ".join(f"{tid} ({why})" for tid, why in redo.items())
                + f" (what was left of them is in {out / 'set-aside'})"
            )
        _note_best(tally, out, sweep)
        write_table(out, sweep)
        if todo:
            _drive(ray, todo, out, sweep, retries, tally, view)
    finally:
        if ray is not None:
            ray.shutdown()  # a local Ray stops; from a cluster this driver only disconnects
    return tally


def _connect(
    todo: list[dict[str, Any]],
    address: str | None,
    cpus: int | None,
    dashboard: bool | None,
    tally: Tally,
    note: Callable[[str], None] | None,
) -> Any:
    """Ray, started or joined for ``todo`` once its CPUs are checked (see run_sweep)."""
    ray = require("ray")
    if address is None:
        check_cpus(todo, local_cpus(cpus), "the local Ray (--cpus)")
    else:
        address = reach(address)
    slow = None
    if address is not None and note is not None:  # an open port that is no Ray GCS: say so
        slow = threading.Timer(
            cluster.CONNECT_TIMEOUT_S,
            note,
            [
                f"still joining the Ray cluster at {address} after {cluster.CONNECT_TIMEOUT_S:g} s "
                "(it answered, but is it a Ray cluster's GCS port? Ray itself waits minutes; "
                "Ctrl-C stops it)"
            ],
        )
        slow.daemon = True
        slow.start()
    try:
        _, tally.slots = init_ray(ray, address, cpus, dashboard)
    finally:
        if slow is not None:
            slow.cancel()
    if address is not None:
        try:
            check_cpus(todo, tally.slots, f"the cluster at {address}", note, may_grow())
        except ValueError:
            ray.shutdown()
            raise
    return ray


def _redo(out: Path, tid: str, why: str) -> None:
    """A finished trial with damaged files: its folder set aside, its record gone, so
    that it runs again (its attempts record says why)."""
    from fdm_explorer.sweeps.folder import set_aside

    rd = tr.run_dir(out, tid)
    aside = set_aside(out, tid, rd) if rd.exists() else None
    tr.append_record(
        out, tid, {"at": tr.now_iso(), "run_again": why, "set_aside": str(aside) if aside else None}
    )
    tr.record_path(out, tid).unlink(missing_ok=True)


#: A job's key in :func:`drive`.
K = TypeVar("K", bound=Hashable)


def drive(
    ray: Any,
    fn: Callable[..., Any],
    jobs: Mapping[K, tuple[Any, ...]],
    *,
    retries: int,
    done: Callable[[K, Any], str | None],
    failed: Callable[[K, BaseException, int, bool], str | None],
    cpus: Mapping[K, float] | None = None,
    names: Mapping[K, str] | None = None,
    after: Mapping[K, K] | None = None,
    view: Callable[[int, str | None], None] | None = None,
) -> list[K]:
    """The one Ray driver: ``fn(*jobs[k])`` for every key as a Ray task (``cpus[k]`` CPUs,
    default 1; Ray name ``names[k]``), ``after[k] = j``: submitted once job ``j`` is done
    (a fine-tuning of ``j``'s model). Retries are the driver's (tasks have
    ``max_retries=0``): a failed attempt (the task's exception, or its worker killed) is
    handed to ``failed(k, exc, attempts, final)`` and submitted again unless ``final``:
    out of attempts (``retries`` + 1), or the task's own error a ``ValueError`` (bad input,
    which no retry changes). ``done(k, result)`` gets each result as it arrives. Each
    returns the line ``view(running, line)`` is told (with ``None`` once a second while
    waiting). Ctrl-C cancels the tasks in flight and is raised on. Returns the keys not
    run because a job they wait on failed, in order."""
    task = ray.remote(max_retries=0, retry_exceptions=False)(fn)
    waits = dict(after or {})
    tries: dict[K, int] = {}
    inflight: dict[Any, K] = {}
    skipped: list[K] = []
    say = view or (lambda running, line: None)

    def submit(key: K) -> None:
        tries[key] = tries.get(key, 0) + 1
        opts: dict[str, Any] = {"num_cpus": (cpus or {}).get(key, 1)}
        if names is not None:
            opts["name"] = names[key]
        inflight[task.options(**opts).remote(*jobs[key])] = key

    def dependents(j: K) -> list[K]:
        return [k for k in jobs if k in waits and waits[k] == j]

    def drop(j: K) -> None:  # j failed for good: what waits on it is not run
        for k in dependents(j):
            skipped.append(k)
            drop(k)

    for key in jobs:
        if waits.get(key) is None:
            submit(key)
    say(len(inflight), None)
    try:
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in ready:
                key = inflight.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # the task's exception, or its worker died
                    invalid = isinstance(getattr(exc, "cause", None), ValueError)
                    final = invalid or tries[key] > retries
                    line = failed(key, exc, tries[key], final)
                    if final:
                        drop(key)
                    else:
                        submit(key)
                else:
                    line = done(key, result)
                    for k in dependents(key):
                        submit(k)
                say(len(inflight), line)
            if not ready:
                say(len(inflight), None)
    except KeyboardInterrupt:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise
    return skipped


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
    """:func:`drive` for the experiments that keep their own plan and report
    (``reproduce --jobs``, ``transfer --address``): ``fn(*tasks[i])`` on a local Ray of
    ``cpus`` CPUs or the cluster at ``address``, ``done(i, result)`` as each finishes,
    ``after[i] = j``: task ``i`` once task ``j`` is done. A task out of attempts raises
    ``RuntimeError`` naming its error (and the tasks not run for it) once the others
    finished; ``labels`` name the tasks in those lines (default: ``task <i + 1>``)."""
    ray = require("ray")
    init_ray(ray, address, cpus, False)
    label = list(labels) if labels is not None else [f"task {i + 1}" for i in range(len(tasks))]
    errors: list[str] = []

    def arrived(i: Any, result: Any) -> None:
        done(i, result)

    def failed(i: Any, exc: BaseException, attempt: int, final: bool) -> None:
        err = error_line(exc)
        if final:
            errors.append(f"{label[i]}: {err}")
        elif log is not None:
            log(f"{label[i]}: attempt {attempt} failed ({err}); retrying")

    waits = {i: a for i, a in enumerate(after or []) if a is not None}
    try:
        skipped = drive(
            ray,
            fn,
            dict(enumerate(tasks)),
            retries=retries,
            done=arrived,
            failed=failed,
            after=waits,
        )
    finally:
        ray.shutdown()
    lines = errors + [f"{label[i]}: not run ({label[waits[i]]} failed)" for i in skipped]
    if lines:
        raise RuntimeError(
            f"{len(lines)} task(s) failed after {retries + 1} attempt(s): " + "; ".join(lines)
        )


def _drive(
    ray: Any,
    todo: list[dict[str, Any]],
    out: Path,
    sweep: Sweep,
    retries: int,
    tally: Tally,
    view: Callable[[Tally, str | None], None] | None,
) -> None:
    """The sweep's tasks on :func:`drive`: each result row written, each failure
    recorded in the trial's attempts, ``results.csv`` rewritten after every result."""
    by_id = {s["id"]: s for s in todo}

    def after_each(line: str) -> str:
        write_table(out, sweep)
        _note_best(tally, out, sweep)
        return line

    def running(n: int, line: str | None) -> None:
        tally.running = n
        if view is not None:
            view(tally, line)

    drive(
        ray,
        _run_spec,
        {tid: (spec, str(out)) for tid, spec in by_id.items()},
        retries=retries,
        done=lambda tid, row: after_each(_row_line(tally, str(tid), row)),
        failed=lambda tid, exc, n, final: after_each(
            _failure_line(by_id[str(tid)], exc, n, final, out, tally)
        ),
        cpus={tid: spec["cpus"] for tid, spec in by_id.items()},
        names={tid: tid for tid in by_id},
        view=running,
    )


def _failure_line(
    spec: dict[str, Any], exc: BaseException, tries: int, final: bool, out: Path, tally: Tally
) -> str:
    """A trial's failed attempt recorded in its attempts (and counted); the line the view
    prints."""
    tid = spec["id"]
    err = error_line(exc)
    invalid = isinstance(getattr(exc, "cause", None), ValueError)
    attempt = max(tries, sum(1 for a in tr.attempts(out, tid) if "pid" in a))
    tr.record_failure(out, spec, err, attempt, final)
    if final:
        tally.failed += 1
        return f"{tid}: failed after {tries} attempt(s): {err}" + (
            " (a validation error: not retried)" if invalid else ""
        )
    tally.retried += 1
    return f"{tid}: attempt {tries} failed ({err}); retrying"


def _row_line(tally: Tally, tid: str, row: dict[str, Any]) -> str:
    """A finished trial counted; the line the view prints."""
    tally.done += 1
    tally.walls.append(float(row.get("wall_s") or 0.0))
    metric = row["rows"][0].get("tracking_success_rate")
    resumed = row["rows"][0].get("resumed_from_step")
    return (
        f"{tid}: done in {row.get('wall_s', 0):.0f} s on {row.get('host')}"
        + (f", resumed from step {resumed:,}" if resumed else "")
        + (f"; tracking success {metric:.1%}" if isinstance(metric, float) else "")
    )


def _note_best(tally: Tally, out: Path, sweep: Sweep) -> None:
    """The best SAC trial so far by held-out tracking success."""
    best = None
    for t in sweep.trials:
        rec = tr.finished(out, t.id)
        row = rec["rows"][0] if rec is not None and rec.get("rows") else {}
        if isinstance(row.get("tracking_success_rate"), (int, float)):
            cand = (float(row["tracking_success_rate"]), t.id)
            best = cand if best is None or cand[0] > best[0] else best
    tally.best = best
