"""Statistics over seeds and episodes, and the number formats every report writes: shared
by the experiments, the sweeps and the scripts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def termination_share(summary: dict[str, Any], kind: str) -> float:
    """The share of a summary's episodes that ended by ``kind`` (e.g. ``out_of_bounds``)."""
    return summary.get("terminations", {}).get(kind, 0) / summary["episodes"]


def stats(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sample standard deviation (None for one value), min, max and count of the
    values that are not None; ``values`` as given."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0, "values": list(values)}
    return {
        "mean": float(np.mean(v)),
        "std": float(np.std(v, ddof=1)) if len(v) > 1 else None,
        "min": min(v),
        "max": max(v),
        "n": len(v),
        "values": list(values),
    }


def wilson_interval(p: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (95 % for the default ``z``) of a rate ``p`` over ``n``
    episodes."""
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return mid - half, mid + half


def fmt(kind: str, value: float | None) -> str:
    """A value as the reports write it: ``rate`` in % (1 decimal), ``ratio`` 3 decimals,
    ``time`` 1 decimal, ``distance``/``count`` whole with thousands separators, ``wall``
    whole seconds; ``n/a`` for None."""
    if value is None:
        return "n/a"
    return {
        "rate": f"{100.0 * value:.1f} %",
        "ratio": f"{value:.3f}",
        "time": f"{value:.1f}",
        "distance": f"{value:,.0f}",
        "count": f"{value:,.0f}",
        "wall": f"{value:.0f}",
    }[kind]
