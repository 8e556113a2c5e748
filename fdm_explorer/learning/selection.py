"""Which periodic held-out evaluation's policy becomes ``best_model.zip``.

A run's evaluations fly the same validation episodes, so two of them differ in tracking
success by chance as well as by skill: 3 of 200 against 0 of 200 is noise. With
``select_alpha`` > 0 (the default 0.05), a new evaluation replaces the best one when its
rate (the first key of ``select_on``, a rate) is higher by a one-sided Fisher exact test
at that level; or when it is not lower by that test than the best one nor than the
highest rate seen so far, and its MAR is higher. ``select_alpha = 0`` is the plain order
of :func:`score` (the rule of runs made before it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from scipy.stats import fisher_exact

from fdm_explorer.learning.settings import SELECT_ON

#: The ``select_on`` orders whose first key is a rate a significance test can compare.
RATE_KEYS = {"tracking_success_rate", "capture_rate"}


def score(entry: dict[str, Any], select_on: str = "tracking") -> tuple[float, ...]:
    """The ``select_on`` order (:data:`~fdm_explorer.learning.settings.SELECT_ON`) of an
    evaluation ``entry``: larger is better."""
    out = []
    for key in SELECT_ON[select_on]:
        if key == "in_bounds_rate":
            n = max(1, sum(entry.get("terminations", {}).values()))
            out.append(1.0 - entry.get("terminations", {}).get("out_of_bounds", 0) / n)
        elif key == "mean_distance_m":
            out.append(-entry.get(key, math.inf))
        else:  # (a best model of an older run may lack a key: it then loses)
            out.append(entry.get(key, -math.inf))
    return tuple(out)


def _count(entry: dict[str, Any], key: str, episodes: int) -> tuple[int, int]:
    """(successes, episodes) of ``entry``'s rate ``key``."""
    n = int(entry.get("episodes", episodes))
    return round(entry[key] * n), n


def lower(a: tuple[int, int], b: tuple[int, int], alpha: float) -> bool:
    """Whether rate ``a`` (successes, trials) is below ``b`` by a one-sided Fisher exact
    test at level ``alpha``."""
    if a[0] * b[1] >= b[0] * a[1]:
        return False
    table = [[a[0], a[1] - a[0]], [b[0], b[1] - b[0]]]
    return fisher_exact(table, alternative="less").pvalue < alpha


def replaces(
    entry: dict[str, Any],
    best: dict[str, Any] | None,
    history: Sequence[dict[str, Any]],
    select_on: str,
    alpha: float,
    episodes: int,
) -> bool:
    """Whether evaluation ``entry`` becomes the new best over ``best``, given the run's
    earlier evaluations ``history`` (see the module's text)."""
    if best is None:
        return True
    key = SELECT_ON[select_on][0]
    if alpha <= 0 or key not in RATE_KEYS or key not in best:
        return score(entry, select_on) > score(best, select_on)
    new, old = _count(entry, key, episodes), _count(best, key, episodes)
    if lower(old, new, alpha):
        return True
    top = max((e for e in history if key in e), key=lambda e: e[key], default=best)
    if lower(new, old, alpha) or lower(new, _count(top, key, episodes), alpha):
        return False
    return (entry.get("mar", -math.inf), *score(entry, select_on)) > (
        best.get("mar", -math.inf),
        *score(best, select_on),
    )
