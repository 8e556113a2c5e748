"""Paths a result file can carry to another machine: :func:`relative_paths` writes every
absolute path under a folder (the checkout, the working directory) relative to it, inside
longer strings too (a command line, a TOML text), so that shipped JSON names no machine's
folders (a model outside it is named with its sha256 by the writers that know it)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def relative_paths(obj: Any, root: str | Path | None = None) -> Any:
    """A copy of the JSON-like ``obj`` (dicts, lists, strings, numbers) with ``root``
    (default: the working directory) and the ``/`` after it removed from every string:
    ``/home/me/repo/runs/a/model.zip`` -> ``runs/a/model.zip``; ``root`` itself -> ``.``."""
    base = str(Path(root if root is not None else os.getcwd()).resolve()).rstrip(os.sep)
    prefix = base + os.sep

    def fix(value: Any) -> Any:
        if isinstance(value, str):
            return "." if value == base else value.replace(prefix, "")
        if isinstance(value, dict):
            return {k: fix(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [fix(v) for v in value]
        return value

    return fix(obj)


def absolute_paths_in(obj: Any) -> list[str]:
    """The strings of ``obj`` that hold an absolute POSIX path of a machine (``/home/...``,
    ``/work/...``, ``/root/...``, ``/tmp/...``, ``/Users/...``), for the tests that keep
    them out of shipped files."""
    roots = ("/home/", "/work/", "/root/", "/tmp/", "/Users/", "/opt/", "/mnt/", "/var/")
    found: list[str] = []

    def walk(value: Any) -> None:
        if isinstance(value, str):
            if any(r in value for r in roots):
                found.append(value[:120])
        elif isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, (list, tuple)):
            for v in value:
                walk(v)

    walk(obj)
    return found
