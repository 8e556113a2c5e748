"""``fdm-explorer replay``: a recorded ``.tlog`` streamed again as a MAVLink vehicle
(QGroundControl, MAVProxy) and/or turned into a Tacview recording."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fdm_explorer.cli.common import ground_tools
from fdm_explorer.cli.options import add_command, ground_options


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``replay`` subcommand and its options."""
    p = add_command(
        subparsers,
        "replay",
        "stream a recorded .tlog again as a MAVLink vehicle "
        "(QGroundControl, MAVProxy), and/or turn it into a Tacview recording",
    )
    p.add_argument(
        "tlog_in",
        metavar="PATH.tlog",
        help="the log to replay (what --tlog wrote, or a ground station's)",
    )
    ground_options(p, replay=True)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Check the outputs against the log, load it, replay it, print what was made."""
    from fdm_explorer.ground.mavlink.replay import load_recording, replay
    from fdm_explorer.ground.tools import GroundTools

    if args.mavlink is None and args.acmi is None:
        raise ValueError(
            "replay needs --mavlink URL (stream it) or --acmi PATH (write it for Tacview), or both"
        )
    GroundTools.check_flags(args.mavlink, args.tlog, args.signing_key)  # before the log
    rec = load_recording(args.tlog_in)
    with ground_tools(
        args,
        None,
        None,
        "replay",
        replay_of=rec,
        title=f"fdm-explorer replay of {Path(args.tlog_in).name}",
    ) as ground:
        done = replay(rec, vehicle=ground.vehicle, acmi=ground.acmi, speed=ground.pace)
    print(
        f"replayed {args.tlog_in}: {done['episodes']} episodes, {done['sim_s']:.1f} s "
        f"recorded in {done['wall_s']:.1f} s"
    )
    for line in ground.summary():
        print(line)
    return 0
