"""Run the ``fdm-explorer`` command line in this process, its output captured."""

from __future__ import annotations

import contextlib
import io

from fdm_explorer.cli import main


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """``(exit status, stdout, stderr)`` of ``fdm-explorer ARGS`` (argparse's own errors,
    which raise ``SystemExit``, included)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(args)
        except SystemExit as exc:
            rc = int(exc.code)
    return rc, out.getvalue(), err.getvalue()
