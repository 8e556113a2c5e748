"""Evaluation summaries as text: the metrics table (plain or Markdown) and what a run flew,
in words. The ``fdm-explorer`` commands print these; :mod:`fdm_explorer.studies.make_agents`
writes the Markdown table into the agents' reports."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: The table's rows: (label, summary key, format); rates as percentages, distances [m],
#: times [s], load factor [g].
ROWS = [
    ("capture rate", "capture_rate", "{:.1%}"),
    ("tracking success rate", "tracking_success_rate", "{:.1%}"),
    ("hold ratio (captured)", "hold_ratio", "{:.3f}"),
    ("time to capture [s]", "time_to_capture_s", "{:.1f}"),
    ("mean distance [m]", "mean_distance_m", "{:.0f}"),
    ("final distance [m]", "final_distance_m", "{:.0f}"),
    ("MAR (mean reward per step)", "mar", "{:.3f}"),
    ("episode return (SB3, Zoo)", "episode_return", "{:.1f}"),
    ("BHA mean", "bha_mean", "{:.3f}"),
    ("max abs nz [g]", "nz_max_abs", "{:.2f}"),
    ("steps on a map face", "face_share", "{:.1%}"),
]


def _fmt(fmt: str, value: Any) -> str:
    return "n/a" if value is None else fmt.format(value)


def metrics_table(summaries: Sequence[dict[str, Any]], markdown: bool = False) -> str:
    """Summaries side by side, one column each (policy names as headers)."""
    heads = [f"{s['policy']}" for s in summaries]
    rows = [[label] + [_fmt(fmt, s.get(key)) for s in summaries] for label, key, fmt in ROWS]
    rows.append(["episodes"] + [str(s["episodes"]) for s in summaries])
    if markdown:
        out = ["| metric | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(heads)]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(out)
    width = max(len(r[0]) for r in rows)
    cols = [max(len(h), *(len(r[i + 1]) for r in rows)) for i, h in enumerate(heads)]
    out = [" " * width + "  " + "  ".join(h.rjust(c) for h, c in zip(heads, cols, strict=True))]
    out += [
        r[0].ljust(width) + "  " + "  ".join(v.rjust(c) for v, c in zip(r[1:], cols, strict=True))
        for r in rows
    ]
    return "\n".join(out)


def flown_in_words(s: dict[str, Any]) -> str:
    """What an evaluation flew (the run keys of its summary ``s``), in words."""
    return (
        f"scenario {s['scenario']}, {s['dynamics']} back end ({s['aircraft']}), level "
        f"{s['level']} (tau {s['tau_s']:g} s), target {s['target']}, map rule "
        f"{s['boundary']}, seed {s['seed']}"
    )
