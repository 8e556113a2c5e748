"""The sweep folder (``--out-dir``): locked for the life of a sweep, and the sweep it holds.

- :class:`SweepLock`: an OS lock (``flock``) on ``DIR/.lock`` held by the driver from
  before it reads the folder until it ends, however it ends; a second sweep on the folder
  is one line naming the holder (exit 2). What the lock made (the folder, the lock file)
  is removed again when the sweep is refused before it wrote anything.
- :func:`check_out`: a new or empty folder, or one holding this very sweep: the *plan*
  parsed from its ``sweep.toml`` (and ``sweep.json``'s overrides) equal to the plan given
  now. A comment or a reordered table changes no plan; a changed value is one line naming
  the settings that differ.
- :func:`write_out`: ``sweep.toml`` (the file as first given) and ``sweep.json``.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import socket
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text, write_json
from fdm_explorer.sweeps.grid import Sweep, load_sweep

GRID, GRID_JSON = "sweep.toml", "sweep.json"
#: The sweep folder's lock file (the same name as a run directory's).
LOCK = ".lock"


class SweepLock:
    """The lock of the sweep folder ``out`` for this process (see the module's doc);
    :meth:`release` at the end (``undo``: remove what taking it created)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        if out.exists() and not out.is_dir():
            raise ValueError(f"--out-dir {str(out)!r} is a file, not a directory")
        self.out = out
        self.made = [p for p in [out, *out.absolute().parents] if not p.exists()]
        self.made_file = not (out / LOCK).exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
            self.fh = open(out / LOCK, "a+")  # noqa: SIM115 (held for the sweep's life)
        except OSError as exc:
            self._undo()
            raise ValueError(
                f"--out-dir {str(out)!r}: cannot write there ({exc.strerror or exc})"
            ) from None
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.seek(0)
            holder = " ".join(self.fh.read().split()) or "another process"
            self.fh.close()
            raise ValueError(
                f"--out-dir {str(out)!r} is in use by another sweep ({holder}): "
                "wait for it to end, or name another --out-dir"
            ) from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(
            f"fdm-explorer sweep, pid {os.getpid()} on {socket.gethostname()} "
            f"since {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}\n"
        )
        self.fh.flush()

    def _undo(self) -> None:
        if self.made_file:
            (self.out / LOCK).unlink(missing_ok=True)
        for p in self.made:  # deepest first
            try:
                p.rmdir()
            except OSError:
                break

    def release(self, undo: bool = False) -> None:
        """Let the folder go; ``undo``: the sweep wrote nothing, remove what the lock made."""
        if undo:
            self._undo()
        self.fh.close()


def plan_of(sweep: Sweep) -> dict[str, Any]:
    """What a sweep runs, by the name a sweep file gives each part (its label ``name``
    aside): the trials and baselines, their settings, budget, test episodes and CPUs."""
    plan: dict[str, Any] = {f"[axes] {k}": v for k, v in sweep.axes.items()}
    plan.update({f"[train] {k}": v for k, v in sweep.base.to_dict().items() if k != "steps"})
    plan.update(
        {
            "[budget] steps": sweep.steps,
            "[test] seed": sweep.test_seed,
            "[test] episodes": sweep.test_episodes,
            "[test] on": [{"name": n, **o} for n, o in sweep.tests],
            "[resources] cpus": sweep.cpus,
            "baselines": list(sweep.baselines),
            "[[compare]]": list(sweep.compare),
        }
    )
    return plan


def plan_changes(before: Sweep, now: Sweep) -> list[str]:
    """``key: old before, new now`` for each part of the plan that differs."""
    a, b = plan_of(before), plan_of(now)
    out = []
    for key in [*a, *[k for k in b if k not in a]]:
        if a.get(key) != b.get(key):
            out.append(f"{key}: {_short(a.get(key))} before, {_short(b.get(key))} now")
    return out


def _short(value: Any) -> str:
    text = "(none)" if value is None else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_out(out: Path, sweep: Sweep, overrides: dict[str, Any]) -> bool:
    """Check that ``out`` is new, empty (but for its lock) or holds this sweep (True);
    one-line ``ValueError`` else. Reads only."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out-dir {str(out)!r} is a file, not a directory")
    grid, meta = out / GRID, out / GRID_JSON
    if grid.is_file():
        try:
            before = json.loads(meta.read_text()) if meta.is_file() else {}
            old = load_sweep(grid, steps=(before.get("overrides") or {}).get("steps"))
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"--out-dir {str(out)!r} holds a sweep whose {GRID} or "
                f"{GRID_JSON} no longer reads ({' '.join(str(exc).split())}): "
                "name a new --out-dir"
            ) from None
        changes = plan_changes(old, sweep)
        if changes:
            more = f" (and {len(changes) - 3} more)" if len(changes) > 3 else ""
            raise ValueError(
                f"--out-dir {str(out)!r} holds another sweep ({'; '.join(changes[:3])}"
                f"{more}): continue it with fdm-explorer sweep {grid} --out-dir "
                f"{out}, or name a new --out-dir"
            )
        return True
    if out.is_dir() and any(p.name != LOCK for p in out.iterdir()):
        raise ValueError(
            f"--out-dir {str(out)!r} is not empty and holds no sweep: name a new or empty folder"
        )
    return False


def write_out(out: Path, sweep: Sweep, overrides: dict[str, Any]) -> None:
    """``sweep.toml`` and ``sweep.json`` into a new sweep folder (kept as they are in one
    that holds the sweep)."""
    if (out / GRID).is_file():
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / GRID, sweep.text)
    except OSError as exc:
        raise ValueError(
            f"--out-dir {str(out)!r}: cannot write there ({exc.strerror or exc})"
        ) from None
    write_json(
        out / GRID_JSON,
        {"name": sweep.name, "overrides": overrides, "trials": [t.id for t in sweep.trials]},
    )


def set_aside(out: Path, tid: str, run: Path) -> Path:
    """Move a finished trial's damaged run directory ``run`` out of the way (to
    ``DIR/set-aside/<id>.<n>``), holding its lock: nothing is deleted."""
    from fdm_explorer.learning.train import lock_run_dir

    lock = lock_run_dir(run, "trial folder")
    try:
        n = 1
        while (out / "set-aside" / f"{tid}.{n}").exists():
            n += 1
        dest = out / "set-aside" / f"{tid}.{n}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(run), str(dest))
    finally:
        lock.close()
    return dest
