"""Writing files so that nothing is lost: atomic replacement with fsync (a crash leaves the
old content or the new, never a torn file) and the JSON encoding every result file uses
(numpy scalars and arrays as plain numbers). The one place the package writes result files
from; training, experiments and scripts all call these."""

from __future__ import annotations

import json
import os
import sys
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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` so that a crash leaves either the old or the new content."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def atomic_write_text(path: Path, text: str) -> None:
    """:func:`atomic_write_bytes` of ``text`` (UTF-8)."""
    atomic_write_bytes(path, text.encode())


def atomic_save_model(model: Any, path: Path) -> None:
    """``model.save`` (an SB3 algorithm) to ``path`` atomically, as :func:`atomic_write_bytes`."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.zip")
    model.save(tmp)
    with tmp.open("rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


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
VERSIONED = {"stable_baselines3": "stable-baselines3", "torch": "torch",
             "gymnasium": "gymnasium", "numpy": "numpy"}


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
