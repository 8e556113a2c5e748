"""Compilation of the per-row kernels of the kinematic core.

The hot loops (command layer, CA step, observation/reward, metrics) are written once as
plain Python loops over the rows of a batch and compiled with numba when it is
installed, so one environment (n = 1) and a batch of 1024 run the same code at native
speed. Set ``FDM_EXPLORER_NO_JIT=1`` to run them as plain Python (for debugging and
coverage; slow).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("FDM_EXPLORER_NO_JIT", "") in ("", "0")

try:  # pragma: no cover - exercised by whichever configuration runs
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None  # type: ignore[assignment]
    JIT_ENABLED = False


def kernel(fn: F) -> F:
    """Compile ``fn`` with ``numba.njit(cache=True)``, or return it unchanged without numba."""
    if not JIT_ENABLED or _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
