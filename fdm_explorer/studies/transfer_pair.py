"""Two arms of a transfer study against each other, episode by episode, on each back end:
McNemar's test on tracking success and paired bootstrap intervals (the study's report
pairs each arm with the best guidance law only).

Usage::

    python -m fdm_explorer.studies.transfer_pair d b [--results data/transfer/results.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fdm_explorer.reports.paired import compare, in_words


def rows(evaluation: dict[str, Any]) -> list[dict[str, Any]]:
    out = evaluation["outcomes"]
    return [
        {"tracking_success": t, "mean_reward": m}
        for t, m in zip(out["tracking_success"], out["mean_reward"], strict=True)
    ]


def pair_lines(results: dict[str, Any], x: str, y: str) -> list[str]:
    """One line per back end: arm ``x`` - arm ``y`` on the same test episodes."""
    arms = {a["key"]: a for a in results["arms"]}
    for key in (x, y):
        if key not in arms:
            raise ValueError(f"no arm {key!r} in the study (arms: {', '.join(sorted(arms))})")
    lines = []
    for ex in arms[x]["evaluations"]:
        ey = next(e for e in arms[y]["evaluations"] if e["backend"] == ex["backend"])
        c = compare(rows(ex), rows(ey), f"arm {x}", f"arm {y}")
        lines.append(f"on {ex['backend']}: {in_words(c)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m fdm_explorer.studies.transfer_pair", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("x", help="an arm's key (a, b, c, d)")
    ap.add_argument("y", help="the arm it is compared with")
    ap.add_argument("--results", type=Path, default=Path("data/transfer/results.json"))
    args = ap.parse_args(argv)
    try:
        results = json.loads(args.results.read_text())
        lines = pair_lines(results, args.x, args.y)
    except (OSError, ValueError, KeyError) as exc:
        print(f"transfer_pair: {args.results}: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
