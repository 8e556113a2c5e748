"""``fdm-explorer report DIR``: a sweep folder's report.md and figures, every number read
from its results.csv (:mod:`fdm_explorer.sweeps.report`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import add_command, say


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``report`` subcommand and its options."""
    p = add_command(
        subparsers,
        "report",
        "write a sweep's report.md and figures (IQM and "
        "mean with stratified-bootstrap intervals, performance profiles, "
        "learning curves, probability of improvement) from its results.csv "
        "(needs pip install fdm-explorer[sweep])",
    )
    p.add_argument("dir", metavar="DIR", help="the --out-dir folder of fdm-explorer sweep")
    p.set_defaults(func=run, argv=None)
    return p


def run(args: argparse.Namespace) -> int:
    """Write the report; print where it went."""
    from fdm_explorer.sweeps.execute import require
    from fdm_explorer.sweeps.report import write_report

    require("rliable")
    out = Path(args.dir)
    if not out.is_dir():
        raise ValueError(f"report: {str(out)!r} is not a folder (give a sweep's --out-dir)")
    print(f"report: {write_report(out, warn=lambda text: say(text, prefix='warning'))}")
    return 0
