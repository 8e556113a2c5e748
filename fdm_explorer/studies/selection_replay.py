"""Which evaluation each model-selection rule keeps, replayed over runs' validation
histories (``RUN/evaluations.json``): the plain key order (``select_alpha = 0``) and the
measured rule (``select_alpha = 0.05``, fdm_explorer/learning/selection.py).

Usage::

    python -m fdm_explorer.studies.selection_replay RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from fdm_explorer.learning.selection import replaces

ALPHAS = (0.0, 0.05)


def kept(history: list[dict], alpha: float, select_on: str = "tracking") -> dict:
    """The evaluation a run selecting with ``alpha`` ends with."""
    best = None
    for i, entry in enumerate(history):
        if replaces(entry, best, history[:i], select_on, alpha, entry["episodes"]):
            best = entry
    assert best is not None
    return best


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.split("Usage::")[1].strip(), file=sys.stderr)
        return 2
    for run in map(Path, argv):
        history = json.loads((run / "evaluations.json").read_text())["history"]
        rules = "; ".join(
            f"select_alpha {a:g} keeps {e['timesteps']:,} steps "
            f"(tracking {e['tracking_success_rate']:.1%}, MAR {e['mar']:.3f})"
            for a, e in ((a, kept(history, a)) for a in ALPHAS)
        )
        rates = ", ".join(f"{e['tracking_success_rate']:.1%}" for e in history)
        print(f"{run}: {rules}; validation tracking by evaluation: {rates}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
