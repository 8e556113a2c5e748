"""Write the tables of ``docs/results.md`` that come from the shipped agents' reports.

Each table sits between ``<!-- table:NAME -->`` and ``<!-- end:NAME -->`` in the page and is
rewritten here from ``data/agents/sac-kinematic-level<L>.json`` (made by
``fdm_explorer/studies/make_agents.py``), so a report flown again cannot leave the page behind:
``tests/test_results_tables.py`` fails while the page differs from what this writes.

- ``baselines-level3``: every guidance law, level 3, random target (the agent's report's
  baseline rows: the same 1000 held-out episodes as ``fdm-explorer baselines --level 3
  --target random --episodes 1000 --seed 0``);
- ``agents-level3``: the same with the level-3 agent beside them;
- ``tracking``: tracking success at every level and target, every policy;
- ``paper-sweep``: the paper's experiment as a sweep (``data/sweep-paper/results.csv``,
  made by ``fdm-explorer sweep paper``): SAC's tracking success and
  capture rate per level over its seeds, beside the best baseline on the same episodes.

Usage: ``python -m fdm_explorer.studies.results_tables`` (rewrites the page; ``--check`` only says
whether it is current, exit 1 if not).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path
from typing import Any

from fdm_explorer.reports.tables import metrics_table

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "results.md"
AGENTS = ROOT / "data" / "agents"
SWEEP = ROOT / "data" / "sweep-paper" / "results.csv"
LEVELS = (1, 2, 3, 4)
TAU = {1: "1 s", 2: "0.8 s", 3: "0.4 s", 4: "0.2 s"}


def _report(level: int) -> dict[str, Any]:
    return json.loads((AGENTS / f"sac-kinematic-level{level}.json").read_text())


def tables() -> dict[str, str]:
    """Every table by name, in markdown."""
    rows3 = _report(3)["evaluations"]["random"]
    out = {
        "baselines-level3": metrics_table([r for r in rows3 if "model" not in r], markdown=True),
        "agents-level3": metrics_table(rows3, markdown=True),
    }
    reports = {lv: _report(lv) for lv in LEVELS}
    policies = [r["policy"] for r in reports[3]["evaluations"]["random"] if "model" not in r]
    lines = [
        "| level (tau) | target | " + " | ".join(policies) + " | SAC |",
        "|---|---|" + "---:|" * (len(policies) + 1),
    ]
    for lv in LEVELS:
        for target, rows in reports[lv]["evaluations"].items():
            by = {r["policy"]: r for r in rows if "model" not in r}
            sac = next(r for r in rows if "model" in r)
            cells = [f"{by[p]['tracking_success_rate']:.1%}" for p in policies]
            lines.append(
                f"| {lv} ({TAU[lv]}) | {target} | "
                + " | ".join(cells)
                + f" | **{sac['tracking_success_rate']:.1%}** |"
            )
    out["tracking"] = "\n".join(lines)
    out["paper-sweep"] = paper_sweep_table(list(csv.DictReader(SWEEP.open())))
    return out


def _spread(values: list[float]) -> str:
    mean = sum(values) / len(values)
    return f"{mean:.1%} [{min(values):.1%}, {max(values):.1%}]"


def paper_sweep_table(rows: list[dict[str, str]]) -> str:
    """Per level: SAC over its seeds (mean [min, max]) and the best baseline."""
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [
        "| level (tau) | SAC runs | SAC tracking success, mean [min, max] | SAC capture "
        "rate, mean [min, max] | best baseline (tracking success) |",
        "|---|---:|---|---|---|",
    ]
    for lv in LEVELS:
        sac = [r for r in ok if r["kind"] == "sac" and int(r["level"]) == lv]
        base = [r for r in ok if r["kind"] != "sac" and int(r["level"]) == lv]
        if not sac:
            continue
        top = max(float(r["tracking_success_rate"]) for r in base)
        best = ", ".join(r["policy"] for r in base if float(r["tracking_success_rate"]) == top)
        lines.append(
            f"| {lv} ({TAU[lv]}) | {len(sac)} | "
            + _spread([float(r["tracking_success_rate"]) for r in sac])
            + " | "
            + _spread([float(r["capture_rate"]) for r in sac])
            + " | "
            + f"{best} ({top:.1%}) |"
        )
    return "\n".join(lines)


def rewrite(text: str, found: dict[str, str]) -> str:
    """``text`` with every marked table replaced (a missing marker: ``ValueError``)."""
    for name, table in found.items():
        pattern = re.compile(
            rf"(<!-- table:{re.escape(name)} -->\n)(?:.*?\n)?(<!-- end:"
            rf"{re.escape(name)} -->)",
            re.S,
        )
        if not pattern.search(text):
            raise ValueError(f"{PAGE.name}: no <!-- table:{name} --> ... <!-- end:{name} -->")

        def put(m: re.Match[str], t: str = table) -> str:
            return m.group(1) + t + "\n" + m.group(2)

        text = pattern.sub(put, text)
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--check", action="store_true", help="only say whether the page is current (exit 1 if not)"
    )
    args = ap.parse_args()
    text = PAGE.read_text()
    new = rewrite(text, tables())
    if args.check:
        if new != text:
            print(f"{PAGE}: tables out of date: run python -m fdm_explorer.studies.results_tables")
            return 1
        return 0
    PAGE.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
