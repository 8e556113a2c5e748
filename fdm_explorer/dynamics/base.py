"""The one small interface every dynamics back end implements."""

from __future__ import annotations

import enum
from typing import Protocol

import numpy as np
from gymnasium.error import ResetNeeded as _GymResetNeeded


class Status(enum.IntEnum):
    """Per-aircraft outcome of a dynamics step."""

    OK = 0
    CRASHED = 1  # ground contact
    DIVERGED = 2  # NaN/inf or an absurd state from the FDM
    OUT_OF_BOUNDS = 3  # left the map (boundary rule "terminate", or a back end that cannot clip)


#: ``info["episode_metrics"]["termination"]`` word of each status.
TERMINATION_WORDS = {
    Status.CRASHED: "crashed",
    Status.DIVERGED: "diverged",
    Status.OUT_OF_BOUNDS: "out_of_bounds",
}


class ResetNeeded(_GymResetNeeded, ValueError):
    """A step of an aircraft or episode that was never started, or whose episode has ended.

    Both a :class:`gymnasium.error.ResetNeeded` (what Gymnasium's ``OrderEnforcing``
    wrapper raises for a step before ``reset()``) and a ``ValueError`` (the project's
    error for misuse): catch either. The message says which ``reset()`` to call.
    """


def check_mask(mask: np.ndarray | None, n: int, name: str = "reset mask") -> np.ndarray | None:
    """``mask`` as an ``(n,)`` bool array (None stays None); one-line ``ValueError`` for
    another shape or dtype (integer indices are not a mask)."""
    if mask is None:
        return None
    arr = np.asarray(mask)
    if arr.dtype != np.bool_ or arr.shape != (n,):
        raise ValueError(
            f"{name} must be a bool array of shape ({n},), got dtype {arr.dtype} "
            f"and shape {arr.shape}"
        )
    return arr


def mask_rows(values: np.ndarray, n: int, mask: np.ndarray | None, name: str) -> np.ndarray:
    """The ``(k, 3)`` rows that a masked reset of ``n`` aircraft applies (the contract of
    :meth:`Dynamics.reset`): ``values`` is ``(n, 3)`` (rows outside ``mask`` ignored) or,
    with a mask of ``k`` True rows, ``(k, 3)`` (those rows in order). One-line
    ``ValueError`` naming ``name`` and the allowed shapes otherwise."""
    arr = np.asarray(values, dtype=np.float64)
    if mask is None:
        if arr.shape != (n, 3):
            raise ValueError(f"{name} has shape {arr.shape}, expected ({n}, 3)")
        return arr
    k = int(np.count_nonzero(mask))
    if arr.shape == (n, 3):
        return arr[mask]
    if arr.shape != (k, 3):
        raise ValueError(
            f"{name} has shape {arr.shape}, expected ({n}, 3) or ({k}, 3) "
            f"(one row per aircraft, or per reset aircraft of the mask)"
        )
    return arr


class Dynamics(Protocol):
    """A batch of ``n`` independent aircraft flown by acceleration commands.

    Arrays are float64 and updated in place by :meth:`reset` and :meth:`step`:

    - ``pos_m`` (n, 3): map frame ``(x east, y north, h)`` [m]
    - ``vel_mps`` (n, 3): local ENU velocity [m/s]
    - ``acc_mps2`` (n, 3): achieved mean acceleration over the last step, ENU [m/s^2]
    - ``nz``, ``ny`` (n,): achieved normal / lateral load factor [g] (largest magnitude
      over the step, sign kept)
    - ``status`` (n,) int8: :class:`Status` after the last step

    A back end with a start envelope (JSBSim: ground, ceiling, speeds) also offers
    ``check_start(pos_m, vel_mps)`` on ``(k, 3)`` rows: the checks of :meth:`reset`,
    raising the same one-line ``ValueError`` and changing nothing (callers validate a
    whole reset before changing anything).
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

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Place aircraft ``mask`` (``(n,)`` bool; all when None) at ``pos_m`` flying
        ``vel_mps``; their status becomes OK, the other aircraft are untouched.

        ``pos_m`` [m] and ``vel_mps`` [m/s] are ``(n, 3)`` (rows outside ``mask`` are
        ignored) or, with a mask of ``k`` True rows, ``(k, 3)`` for those rows in order
        (see :func:`mask_rows`). A state the back end cannot start from raises a one-line
        ``ValueError`` before any aircraft is changed.
        """

    def step(self, accel_cmd_enu: np.ndarray) -> None:
        """Advance every aircraft one operating cycle under the ``(n, 3)`` ENU acceleration
        command [m/s^2]. Aircraft whose status is not OK may be frozen or flown on (the
        caller ignores them until their reset)."""
