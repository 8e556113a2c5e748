"""The one small interface every dynamics back end implements."""

from __future__ import annotations

import enum
from typing import Protocol

import numpy as np


class Status(enum.IntEnum):
    """Per-aircraft outcome of a dynamics step."""

    OK = 0
    CRASHED = 1        # ground contact
    DIVERGED = 2       # NaN/inf or an absurd state from the FDM
    OUT_OF_BOUNDS = 3  # left the map (boundary rule "terminate", or a back end that cannot clip)


#: ``info["episode_metrics"]["termination"]`` word of each status.
TERMINATION_WORDS = {
    Status.CRASHED: "crashed",
    Status.DIVERGED: "diverged",
    Status.OUT_OF_BOUNDS: "out_of_bounds",
}


class Dynamics(Protocol):
    """A batch of ``n`` independent aircraft flown by acceleration commands.

    Arrays are float64 and updated in place by :meth:`reset` and :meth:`step`:

    - ``pos_m`` (n, 3): map frame ``(x east, y north, h)`` [m]
    - ``vel_mps`` (n, 3): local ENU velocity [m/s]
    - ``acc_mps2`` (n, 3): achieved mean acceleration over the last step, ENU [m/s^2]
    - ``nz``, ``ny`` (n,): achieved normal / lateral load factor [g] (largest magnitude
      over the step, sign kept)
    - ``status`` (n,) int8: :class:`Status` after the last step
    """

    n: int
    tau_s: float
    can_clip: bool
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    nz: np.ndarray
    ny: np.ndarray
    status: np.ndarray

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray,
              mask: np.ndarray | None = None) -> None:
        """Place aircraft ``mask`` (all when None) at ``pos_m`` flying ``vel_mps``."""

    def step(self, accel_cmd_enu: np.ndarray) -> None:
        """Advance every aircraft one operating cycle under the ENU acceleration command."""
