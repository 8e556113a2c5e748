"""How fast each run of a sweep learned: the env steps at which its held-out validation
first reached each tracking-success bar, its best and its last evaluation, from the
trials' ``evaluations.json``. ``python -m fdm_explorer.reports.convergence SWEEP_DIR``
prints a Markdown table (``--out FILE`` also writes it)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

#: Tracking-success bars reported by default.
BARS = (0.9, 0.95)


def trial_history(trial_dir: Path) -> list[dict[str, Any]]:
    """A trial's validation evaluations, oldest first (empty without a readable file)."""
    try:
        data = json.loads((trial_dir / "evaluations.json").read_text())
    except (OSError, ValueError):
        return []
    history = data.get("history") if isinstance(data, dict) else None
    return [e for e in history or [] if isinstance(e, dict) and "timesteps" in e]


def first_reaching(history: list[dict[str, Any]], bar: float) -> int | None:
    """The env steps of the first evaluation whose tracking success is ``bar`` or more."""
    return next(
        (int(e["timesteps"]) for e in history if e.get("tracking_success_rate", 0.0) >= bar),
        None,
    )


def convergence_rows(sweep_dir: Path, bars: tuple[float, ...] = BARS) -> list[dict[str, Any]]:
    """One row per trial folder under ``sweep_dir/trials`` with a validation history."""
    rows = []
    for trial in sorted(p for p in (sweep_dir / "trials").iterdir() if p.is_dir()):
        history = trial_history(trial)
        if not history:
            continue
        best = max(history, key=lambda e: e.get("tracking_success_rate", 0.0))
        rows.append(
            {
                "trial": trial.name,
                "evaluations": len(history),
                "episodes": history[-1].get("episodes"),
                **{f"steps_to_{bar:g}": first_reaching(history, bar) for bar in bars},
                "best_tracking": best.get("tracking_success_rate"),
                "best_at": int(best["timesteps"]),
                "last_tracking": history[-1].get("tracking_success_rate"),
                "last_at": int(history[-1]["timesteps"]),
            }
        )
    return rows


def markdown(rows: list[dict[str, Any]], bars: tuple[float, ...] = BARS) -> str:
    def steps(v: int | None) -> str:
        return "not reached" if v is None else f"{v:,}"

    head = (
        "| trial | "
        + " | ".join(f"steps to {bar:.0%}" for bar in bars)
        + " | best validation tracking (at) | last (at) |"
    )
    lines = [head, "|---|" + "---:|" * (len(bars) + 2)]
    for r in rows:
        cells = [steps(r[f"steps_to_{bar:g}"]) for bar in bars]
        lines.append(
            f"| {r['trial']} | "
            + " | ".join(cells)
            + f" | {r['best_tracking']:.1%} ({r['best_at']:,}) | "
            f"{r['last_tracking']:.1%} ({r['last_at']:,}) |"
        )
    if rows:
        worst = min(r["best_tracking"] for r in rows)
        lines.append("")
        lines.append(
            f"Worst trial's best validation tracking: {worst:.1%} "
            f"({len(rows)} trials, {rows[0]['episodes']} validation episodes each)."
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m fdm_explorer.reports.convergence", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("sweep_dir", type=Path, help="a sweep's folder (fdm-explorer sweep --out-dir)")
    ap.add_argument("--bars", type=float, nargs="+", default=list(BARS), metavar="RATE")
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    if not (args.sweep_dir / "trials").is_dir():
        print(f"convergence: {args.sweep_dir} has no trials/ folder: not a sweep", file=sys.stderr)
        return 2
    bars = tuple(args.bars)
    rows = convergence_rows(args.sweep_dir, bars)
    if not rows:
        print(f"convergence: no trial under {args.sweep_dir} has evaluations", file=sys.stderr)
        return 2
    text = markdown(rows, bars)
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
