"""Paired comparison of two policies flown on the same episodes.

Episode ``i`` of a seed is the same episode for every policy (SPEC §7), so two policies'
outcomes pair up episode by episode, the strongest test such a study has:

- :func:`mcnemar`: McNemar's exact test on a 0/1 outcome (tracking success): only the
  discordant pairs (one policy succeeded, the other not) carry information; under "no
  difference" each is either way with probability 1/2 (an exact two-sided binomial test,
  ``scipy.stats.binomtest``);
- :func:`paired_bootstrap`: a percentile bootstrap interval of the mean difference
  ``a - b``, resampling episodes (the same episodes for both policies).

:func:`compare` does both on two policies' per-episode rows (metrics dicts, or the rows of
:mod:`fdm_explorer.evaluation.per_episode`), after checking they are the same episodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: Bootstrap resamples and the interval's level.
N_BOOT = 10_000
LEVEL = 0.95


def mcnemar(a: Sequence[bool], b: Sequence[bool]) -> dict[str, Any]:
    """McNemar's exact test of paired 0/1 outcomes ``a`` and ``b``: the counts of each
    kind of pair and the two-sided p-value (1.0 when no pair is discordant)."""
    from scipy.stats import binomtest

    x = np.asarray(a, dtype=bool)
    y = np.asarray(b, dtype=bool)
    if x.shape != y.shape:
        raise ValueError(f"paired outcomes of different lengths: {x.size} and {y.size}")
    a_only = int(np.count_nonzero(x & ~y))
    b_only = int(np.count_nonzero(~x & y))
    n = a_only + b_only
    p = 1.0 if n == 0 else float(binomtest(a_only, n, 0.5).pvalue)
    return {
        "a_only": a_only,
        "b_only": b_only,
        "both": int(np.count_nonzero(x & y)),
        "neither": int(np.count_nonzero(~x & ~y)),
        "p_value": p,
    }


def paired_bootstrap(
    a: Sequence[float],
    b: Sequence[float],
    *,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
) -> dict[str, float]:
    """The mean difference ``mean(a - b)`` and its percentile bootstrap interval at
    ``level``, the episodes resampled with replacement (``n_boot`` times, seeded)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.ndim != 1 or d.size == 0:
        raise ValueError("paired_bootstrap needs two equally long, non-empty sequences")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, d.size, size=(n_boot, d.size))
    means = d[idx].mean(axis=1)
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [tail, 1.0 - tail])
    return {"diff": float(d.mean()), "lo": float(lo), "hi": float(hi), "level": level}


def compare(
    a_rows: Sequence[dict[str, Any]], b_rows: Sequence[dict[str, Any]], a_name: str, b_name: str
) -> dict[str, Any]:
    """``a`` against ``b`` on the same episodes: McNemar on ``tracking_success``, and the
    paired bootstrap of the difference in tracking success and in mean reward (MAR).
    One-line ``ValueError`` if the runs are not the same episodes (count, or a row's
    ``(seed, episode)`` where the rows have them)."""
    if len(a_rows) != len(b_rows):
        raise ValueError(
            f"{a_name} flew {len(a_rows)} episodes and {b_name} "
            f"{len(b_rows)}: a paired comparison needs the same episodes"
        )
    for i, (x, y) in enumerate(zip(a_rows, b_rows, strict=True)):
        if (x.get("seed"), x.get("episode")) != (y.get("seed"), y.get("episode")):
            raise ValueError(
                f"row {i}: {a_name}'s episode ({x.get('seed')}, "
                f"{x.get('episode')}) is not {b_name}'s ({y.get('seed')}, "
                f"{y.get('episode')})"
            )
    ta = [bool(r["tracking_success"]) for r in a_rows]
    tb = [bool(r["tracking_success"]) for r in b_rows]
    return {
        "a": a_name,
        "b": b_name,
        "episodes": len(a_rows),
        "mcnemar_tracking": mcnemar(ta, tb),
        "tracking_diff": paired_bootstrap(ta, tb),
        "mar_diff": paired_bootstrap(
            [r["mean_reward"] for r in a_rows], [r["mean_reward"] for r in b_rows]
        ),
    }


def in_words(c: dict[str, Any]) -> str:
    """One sentence of :func:`compare`'s result, for a report."""
    t, m, mc = c["tracking_diff"], c["mar_diff"], c["mcnemar_tracking"]
    pct = int(round(100 * t["level"]))
    return (
        f"`{c['a']}` - `{c['b']}` on the same {c['episodes']} episodes: tracking success "
        f"{100 * t['diff']:+.1f} points [{100 * t['lo']:+.1f}, {100 * t['hi']:+.1f}], "
        f"MAR {m['diff']:+.4f} [{m['lo']:+.4f}, {m['hi']:+.4f}] ({pct} % paired "
        f"bootstrap); McNemar p = {mc['p_value']:.3g} (`{c['a']}` alone tracked in "
        f"{mc['a_only']}, `{c['b']}` alone in {mc['b_only']})"
    )
