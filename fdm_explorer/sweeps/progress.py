"""The sweep's progress on stderr: on a terminal one live line (rich) with the tasks done,
running, failed and retried, the best trial so far and the estimated time left, each
finished or failed task printed above it; elsewhere (a log file, CI) plain lines only,
one per finished, failed or retried task."""

from __future__ import annotations

import sys
import time
from typing import Any

from fdm_explorer.sweeps.execute import Tally


def status_line(t: Tally) -> str:
    """``done 3/8, running 2, failed 0, retried 1; best ...; ETA ...``."""
    eta = t.eta_s()
    best = f"; best {t.best[1]} ({t.best[0]:.1%} tracking)" if t.best else ""
    left = "" if eta is None else f"; ETA {_duration(eta)}"
    return (
        f"done {t.done + t.skipped}/{t.total} ({t.skipped} before), running {t.running}, "
        f"failed {t.failed}, retried {t.retried}{best}; "
        f"{_duration(time.perf_counter() - t.started)} elapsed{left}"
    )


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


class View:
    """Call with ``(tally, line)``; :meth:`close` at the end. ``live``: the rich line
    (default: when stderr is a terminal)."""

    def __init__(self, live: bool | None = None, stream: Any = None) -> None:
        self.stream = stream or sys.stderr
        self.live = None
        if live is None:
            live = bool(getattr(self.stream, "isatty", lambda: False)())
        if live:
            from rich.console import Console
            from rich.live import Live

            self.live = Live(
                "", console=Console(file=self.stream), refresh_per_second=2, transient=True
            )
            self.live.start()

    def __call__(self, tally: Tally, line: str | None) -> None:
        if self.live is not None:
            if line:
                self.live.console.print(f"sweep: {line}", highlight=False)
            self.live.update(f"sweep: {status_line(tally)}")
        elif line:
            print(
                f"fdm-explorer: sweep: {line} [{status_line(tally)}]", file=self.stream, flush=True
            )

    def close(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None
