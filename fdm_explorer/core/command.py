"""The acceleration command layer (SPEC §3), shared by every dynamics back end.

A policy's action ``a`` in ``[-1, 1]^3`` is the fraction ``(lateral, tangential, normal)``
of the overload-derived bounds of the aircraft's constraint frame::

    a_max_lat(theta) = g * sqrt(n_f^2 - 1)       (X_c, lateral)
    a_max_tan(theta) = g * (n_g - sin(theta))    (Y_c, along the velocity)
    a_max_nor(theta) = g * (n_f - cos(theta))    (Z_c, upward normal)

    a_c = a * a_max(theta),    a_enu = C a_c

Components outside ``[-1, 1]`` are clipped. A NaN/inf action, or one of the wrong
shape, raises ``ValueError`` naming the problem: it is never integrated.
"""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer.config import G_MPS2
from fdm_explorer.core.geometry import frame_angles, frame_of, local_to_constraint
from fdm_explorer.core.jit import kernel

ACTION_NAMES = ("lateral", "tangential", "normal")


def validate_action(action: np.ndarray | list | tuple, n: int) -> np.ndarray:
    """Return ``action`` as a float64 ``(n, 3)`` array clipped to ``[-1, 1]``.

    Raises ``ValueError`` for a wrong shape or a non-finite component, naming it.
    A ``(3,)`` action is accepted when ``n == 1``.
    """
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"action = {action!r} is not an array of numbers (lateral, "
            "tangential, normal) in [-1, 1]"
        ) from None
    if a.shape == (n, 3) or (n == 1 and a.shape == (3,)):
        out = np.empty((n, 3))
        if _clip_rows(a.reshape(n, 3), out):
            return out
    if a.shape != (n, 3):
        if n == 1 and a.shape == (3,):
            a = a.reshape(1, 3)
        else:
            want = "(3,)" if n == 1 else f"({n}, 3)"
            raise ValueError(
                f"action has shape {a.shape}, expected {want} "
                f"(lateral, tangential, normal) in [-1, 1]"
            )
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        name = ACTION_NAMES[bad[-1]]
        where = f"action[{bad[0]}]" if n > 1 else "action"
        raise ValueError(
            f"{where} has a non-finite {name} component ({a[tuple(bad)]}); "
            "actions must be finite numbers in [-1, 1]"
        )
    return np.clip(a, -1.0, 1.0)


@kernel
def _clip_rows(action: np.ndarray, out: np.ndarray) -> bool:
    """Clip ``action`` into ``out``; False (and ``out`` unspecified) if any value is not finite."""
    for i in range(action.shape[0]):
        for j in range(3):
            x = action[i, j]
            if not math.isfinite(x):
                return False
            out[i, j] = min(max(x, -1.0), 1.0)
    return True


@kernel
def accel_enu_rows(
    action: np.ndarray, vel_enu: np.ndarray, n_f: np.ndarray, n_g: np.ndarray, out: np.ndarray
) -> None:
    """Row kernel of the command layer: ``out[i] = C_i (action[i] * a_max_i)``.

    ``n_f``/``n_g`` hold one overload pair per row.
    """
    for i in range(action.shape[0]):
        st, ct, sp, cp = frame_of(vel_enu[i, 0], vel_enu[i, 1], vel_enu[i, 2])
        lat = action[i, 0] * G_MPS2 * math.sqrt(n_f[i] * n_f[i] - 1.0)
        tan = action[i, 1] * G_MPS2 * (n_g[i] - st)
        nor = action[i, 2] * G_MPS2 * (n_f[i] - ct)
        horiz = tan * ct - nor * st
        out[i, 0] = lat * sp + horiz * cp
        out[i, 1] = horiz * sp - lat * cp
        out[i, 2] = tan * st + nor * ct


def accel_bounds(
    sin_theta: np.ndarray, cos_theta: np.ndarray, n_f: float | np.ndarray, n_g: float | np.ndarray
) -> np.ndarray:
    """Per-axis acceleration bounds ``(N, 3)`` [m/s^2]: (lateral, tangential, normal)."""
    out = np.empty((sin_theta.shape[0], 3))
    out[:, 0] = G_MPS2 * np.sqrt(np.square(n_f) - 1.0)
    out[:, 1] = G_MPS2 * (n_g - sin_theta)
    out[:, 2] = G_MPS2 * (n_f - cos_theta)
    return out


class AccelerationCommand:
    """Turns actions into overload-limited local-frame accelerations for one aircraft type.

    ``n_f``/``n_g`` may be scalars or ``(N,)`` arrays (one limit per aircraft).
    """

    def __init__(self, n_f: float | np.ndarray, n_g: float | np.ndarray) -> None:
        n_f_arr = np.asarray(n_f, dtype=float)
        n_g_arr = np.asarray(n_g, dtype=float)
        if np.any(n_f_arr < 1.0) or np.any(n_g_arr <= 1.0):
            raise ValueError(
                f"overloads must be n_f >= 1 and n_g > 1 (so that a_max_tan > 0), "
                f"got n_f={n_f}, n_g={n_g}"
            )
        self.n_f = n_f
        self.n_g = n_g
        self._rows: tuple[int, np.ndarray, np.ndarray] | None = None

    def _row_limits(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        if self._rows is None or self._rows[0] != m:
            self._rows = (
                m,
                np.broadcast_to(np.asarray(self.n_f, dtype=float), (m,)).copy(),
                np.broadcast_to(np.asarray(self.n_g, dtype=float), (m,)).copy(),
            )
        return self._rows[1], self._rows[2]

    def bounds(self, vel_enu: np.ndarray) -> np.ndarray:
        """The bounds ``(N, 3)`` [m/s^2] for aircraft flying ``vel_enu``."""
        st, ct, _, _ = frame_angles(vel_enu)
        return accel_bounds(st, ct, self.n_f, self.n_g)

    def to_enu(self, action: np.ndarray, vel_enu: np.ndarray) -> np.ndarray:
        """``(N, 3)`` clipped action -> ``(N, 3)`` local-frame acceleration [m/s^2].

        The action must already be validated (:func:`validate_action`).
        """
        n_f, n_g = self._row_limits(action.shape[0])
        out = np.empty((action.shape[0], 3))
        accel_enu_rows(action, vel_enu, n_f, n_g, out)
        return out

    def to_action(
        self, accel_enu: np.ndarray, vel_enu: np.ndarray, *, keep_turn_direction: bool = False
    ) -> np.ndarray:
        """Inverse: a desired local-frame acceleration -> the action that best gives it.

        Each component is clipped to [-1, 1]; with ``keep_turn_direction`` the
        (lateral, normal) pair is instead scaled down together, so a saturated turn keeps
        the direction asked for (the tangential component is still clipped alone).
        """
        st, ct, sp, cp = frame_angles(vel_enu)
        a_c = local_to_constraint(accel_enu, st, ct, sp, cp)
        act = a_c / accel_bounds(st, ct, self.n_f, self.n_g)
        if keep_turn_direction:
            big = np.maximum(np.maximum(np.abs(act[:, 0]), np.abs(act[:, 2])), 1.0)
            act[:, 0] /= big
            act[:, 2] /= big
        return np.clip(act, -1.0, 1.0)


def accel_command_enu(
    action: np.ndarray, vel_enu: np.ndarray, n_f: float, n_g: float
) -> np.ndarray:
    """Functional form: validate ``action`` (N, 3), then return ``a_enu`` (N, 3) [m/s^2]."""
    vel = np.atleast_2d(np.asarray(vel_enu, dtype=float))
    a = validate_action(action, vel.shape[0])
    return AccelerationCommand(n_f, n_g).to_enu(a, vel)
