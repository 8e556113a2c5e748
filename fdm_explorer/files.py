"""Writing files so that nothing is lost: atomic replacement with fsync (a crash leaves the
old content or the new, never a torn file) and the JSON encoding every result file uses
(numpy scalars and arrays as plain numbers), and a study's run record: its output folder,
run header and result files. The one place the package writes result files from; training,
experiments, sweeps and scripts all call these."""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import platform
import shlex
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries (a rename into it survives a power cut); best effort."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


#: What :func:`output_kind` calls a path that exists and is not a regular file.
KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def output_kind(path: str | Path) -> str:
    """What writing ``path`` (symlinks followed) does: ``"new"`` (nothing there),
    ``"file"`` (a regular file, replaced atomically) or ``"stream"`` (a FIFO or character
    device such as ``/dev/null`` or ``/dev/stdout``: written through, never renamed over).
    A directory, block device or socket raises a one-line ``OSError`` naming the path."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # (the folder's fault: said where made)
        return "new"
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISFIFO(mode) or stat.S_ISCHR(mode):
        return "stream"
    kind = next((name for test, name in KINDS if test(mode)), "not a regular file")
    raise OSError(errno.EINVAL, f"is {kind}, not a file: give a file name", str(path))


@contextmanager
def naming_errors(path: Path) -> Iterator[None]:
    """An ``OSError`` raised in the block names ``path`` (e.g. a full disk's ``[Errno 28]``)."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def _install(tmp: Path, path: Path, kind: str) -> None:
    """Put the finished temporary file ``tmp`` in place of ``path``: renamed over a file,
    copied into a stream (then removed)."""
    if kind == "stream":
        with tmp.open("rb") as src, open(path, "wb") as dst:  # noqa: PTH123 (a device)
            shutil.copyfileobj(src, dst)
        shutil.rmtree(tmp.parent)
        return
    os.replace(tmp, path)
    fsync_dir(path.parent)


@contextmanager
def atomic_target(path: str | Path, tmp_name: str) -> Iterator[Path]:
    """The temporary file (``tmp_name`` beside ``path``'s real file, symlinks followed) the
    block writes; on success it takes ``path``'s place (:func:`output_kind`: a file is
    replaced atomically, a FIFO or device written through), on failure it is removed. Any
    ``OSError`` names ``path``. The one way the package writes a result file."""
    path = Path(path)
    with naming_errors(path):
        kind = output_kind(path)
        real = Path(os.path.realpath(path))
        tmp = real.with_name(tmp_name.format(name=real.name, stem=real.stem))
        if kind == "stream":  # never a file beside a device: in the temporary folder
            tmp = Path(tempfile.mkdtemp(prefix="fdm-explorer-")) / tmp.name
        try:
            yield tmp
            _install(tmp, real if kind != "stream" else path, kind)
        except BaseException:
            if kind == "stream":
                shutil.rmtree(tmp.parent, ignore_errors=True)
            tmp.unlink(missing_ok=True)
            raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` so that a crash leaves either the old or the new content (a FIFO or a
    device is written through: :func:`atomic_target`)."""
    with atomic_target(path, ".{name}.tmp") as tmp:
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: Path, text: str) -> None:
    """:func:`atomic_write_bytes` of ``text`` (UTF-8)."""
    atomic_write_bytes(path, text.encode())


def atomic_save_model(model: Any, path: Path) -> None:
    """``model.save`` (an SB3 algorithm) to ``path`` atomically, as :func:`atomic_write_bytes`."""
    with atomic_target(path, ".{stem}.tmp.zip") as tmp:
        model.save(tmp)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether paths ``a`` and ``b`` name one file: the same path once symlinks are
    followed, or the same inode (a hard link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def check_inputs_kept(
    outputs: Iterable[tuple[str, str | Path | None]],
    inputs: Iterable[tuple[str, str | Path | None]],
) -> None:
    """A one-line ``ValueError`` if an output (flag, path; None: not given) would write one
    of the inputs (flag, path) a command reads (:func:`same_file`): checked before anything
    is opened for writing, so that no input is ever overwritten."""
    given = [(flag, path) for flag, path in inputs if path is not None]
    for out_flag, out in outputs:
        if out is None:
            continue
        for in_flag, path in given:
            if same_file(out, path):
                same = "" if str(out) == str(path) else f" ({str(path)!r})"
                raise ValueError(
                    f"{out_flag} {str(out)!r} is the file of {in_flag}{same}, "
                    "which this command reads: writing it would destroy it; "
                    "give another path"
                )


def json_default(value: Any) -> Any:
    """``json.dumps``'s ``default``: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` with :func:`json_default`."""
    return json.dumps(obj, default=json_default, **kwargs)


def write_json(path: Path, obj: Any, *, indent: int | None = 1) -> None:
    """``obj`` as JSON (one trailing newline) into ``path``, atomically."""
    atomic_write_text(path, dumps(obj, indent=indent) + "\n")


#: Distributions whose versions every result file records (name in the record: distribution).
VERSIONED = {
    "stable_baselines3": "stable-baselines3",
    "torch": "torch",
    "gymnasium": "gymnasium",
    "numpy": "numpy",
}


def versions() -> dict[str, str]:
    """The versions of the package and of what its results depend on (stable-baselines3,
    torch, gymnasium, numpy, Python), as run headers and training runs record them; read
    from the installed distributions' metadata (nothing is imported)."""
    from fdm_explorer import __version__

    out = {"fdm_explorer": __version__}
    for key, dist in VERSIONED.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    out["python"] = sys.version.split()[0]
    return out


# --------------------------------------------------------------------------- run records


def numbered_out_dir(root: Path, name: str) -> Path:
    """``root/name``, or ``root/name-2``, ``-3``... when that one holds files (the default
    output folder of an experiment)."""
    path, k = root / name, 1
    while path.exists() and (not path.is_dir() or any(path.iterdir())):
        k += 1
        path = root / f"{name}-{k}"
    return path


def check_out_dir(out_dir: str | Path) -> Path:
    """The output folder must not exist yet or be empty (one-line ``ValueError``)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out-dir {str(out)!r} is a file, not a directory")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(
            f"--out-dir {str(out)!r} is not empty: name a new or empty folder "
            "(its runs and report would be mixed with these)"
        )
    return out


def now_iso() -> str:
    """The current UTC time, ISO 8601 to the second (``2026-01-31T12:00:00+00:00``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def run_header(command: Sequence[str] | None) -> dict[str, Any]:
    """The first keys of a study's ``results.json``: the command line, when, the package
    versions and the machine."""
    return {
        "command": shlex.join(command) if command else None,
        "created": now_iso(),
        "versions": versions(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }


def write_results(results: dict[str, Any], report: str, out: Path) -> None:
    """``results.json`` (``results``) and ``report.md`` (``report``) into ``out``, each
    replaced atomically."""
    for name, text in (("results.json", dumps(results, indent=1)), ("report.md", report)):
        atomic_write_text(out / name, text + ("\n" if not text.endswith("\n") else ""))
