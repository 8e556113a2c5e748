"""Frames and geometry (SPEC §2).

Frames used across the package:

- **map frame**: origin at the map centre, ``x`` east and ``y`` north [m], ``h`` height
  above the (spherical) ground [m]. Positions handed between components are
  ``pos_m = (x, y, h)``.
- **local frame** (``_enu``): east, north, up axes at the aircraft; velocities and
  accelerations are expressed in it.
- **Earth-centred form** of the paper: the map sits at the pole of a sphere of radius
  ``R``; ``z = sqrt((R + h)^2 - x^2 - y^2)`` and ``h = |(x, y, z)| - R``.
- **constraint frame** ``(X_c, Y_c, Z_c)`` of an aircraft, built from its unit
  velocity: ``X_c`` lateral (to the right, horizontal), ``Y_c`` along the velocity,
  ``Z_c`` the upward normal in the vertical plane. ``C`` holds those axes as columns:
  ``a_enu = C @ a_c`` and ``a_c = C.T @ a_enu``.
- **geodetic**: WGS-84 latitude/longitude/altitude through a configurable origin,
  converted with pymap3d (ENU <-> geodetic).

Arrays are batched: a leading axis ``N`` of independent aircraft.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from fdm_explorer.config import OriginConfig
from fdm_explorer.core.jit import kernel

#: Below this speed [m/s] the velocity direction is undefined and the frame of level
#: flight heading east (x) is used instead.
MIN_SPEED_FOR_DIRECTION_MPS = 1e-6


@kernel
def frame_of(vx: float, vy: float, vz: float) -> tuple[float, float, float, float]:
    """``(sin_theta, cos_theta, sin_phi, cos_phi)`` of one velocity (scalar kernel form of
    :func:`frame_angles`, used inside the compiled row loops)."""
    horiz = math.sqrt(vx * vx + vy * vy)
    speed = math.sqrt(horiz * horiz + vz * vz)
    if speed > MIN_SPEED_FOR_DIRECTION_MPS:
        sin_t = vz / speed
        cos_t = horiz / speed
    else:
        sin_t = 0.0
        cos_t = 1.0
    if horiz > MIN_SPEED_FOR_DIRECTION_MPS:
        sin_p = vy / horiz
        cos_p = vx / horiz
    else:
        sin_p = 0.0
        cos_p = 1.0
    return sin_t, cos_t, sin_p, cos_p


def frame_angles(vel_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(sin_theta, cos_theta, sin_phi, cos_phi)`` of the constraint frame, shape ``(N,)`` each.

    ``theta = asin(v^_z)`` is the flight-path (pitch) angle and ``phi = atan2(v^_y, v^_x)``
    the heading angle. A zero velocity gives theta = phi = 0; a vertical one phi = 0.
    """
    vx, vy, vz = vel_enu[:, 0], vel_enu[:, 1], vel_enu[:, 2]
    horiz = np.hypot(vx, vy)
    speed = np.hypot(horiz, vz)
    ok = speed > MIN_SPEED_FOR_DIRECTION_MPS
    inv_speed = np.divide(1.0, speed, out=np.zeros_like(speed), where=ok)
    sin_t = vz * inv_speed
    cos_t = np.where(ok, horiz * inv_speed, 1.0)
    level = horiz > MIN_SPEED_FOR_DIRECTION_MPS
    inv_h = np.divide(1.0, horiz, out=np.zeros_like(horiz), where=level)
    cos_p = np.where(level, vx * inv_h, 1.0)
    sin_p = vy * inv_h
    return sin_t, cos_t, sin_p, cos_p


def constraint_frame(vel_enu: np.ndarray) -> np.ndarray:
    """The matrix ``C`` (N, 3, 3) whose columns are ``X_c, Y_c, Z_c`` in the local frame."""
    st, ct, sp, cp = frame_angles(np.atleast_2d(vel_enu))
    c = np.zeros((st.shape[0], 3, 3))
    c[:, 0, 0], c[:, 0, 1], c[:, 0, 2] = sp, cp * ct, -cp * st
    c[:, 1, 0], c[:, 1, 1], c[:, 1, 2] = -cp, sp * ct, -sp * st
    c[:, 2, 1], c[:, 2, 2] = st, ct
    return c


def constraint_to_local(
    a_c: np.ndarray,
    sin_t: np.ndarray,
    cos_t: np.ndarray,
    sin_p: np.ndarray,
    cos_p: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``C @ a_c`` for a batch, from the frame angles (no 3x3 matrices built)."""
    lat, tan, nor = a_c[:, 0], a_c[:, 1], a_c[:, 2]
    if out is None:
        out = np.empty_like(a_c)
    horiz = tan * cos_t - nor * sin_t  # along-heading horizontal part
    out[:, 0] = lat * sin_p + horiz * cos_p
    out[:, 1] = horiz * sin_p - lat * cos_p
    out[:, 2] = tan * sin_t + nor * cos_t
    return out


def local_to_constraint(
    a_enu: np.ndarray, sin_t: np.ndarray, cos_t: np.ndarray, sin_p: np.ndarray, cos_p: np.ndarray
) -> np.ndarray:
    """``C.T @ a_enu`` for a batch: (lateral, tangential, normal) components."""
    ax, ay, az = a_enu[:, 0], a_enu[:, 1], a_enu[:, 2]
    horiz = ax * cos_p + ay * sin_p
    out = np.empty_like(a_enu)
    out[:, 0] = ax * sin_p - ay * cos_p
    out[:, 1] = horiz * cos_t + az * sin_t
    out[:, 2] = az * cos_t - horiz * sin_t
    return out


# ------------------------------------------------------------------ Earth curvature


def z_from_h(x_m: np.ndarray, y_m: np.ndarray, h_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Earth-centred ``z`` of a point at height ``h`` above the sphere (paper, map at the pole)."""
    return np.sqrt((radius_m + h_m) ** 2 - x_m**2 - y_m**2)


def h_from_xyz(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Height above the sphere of an Earth-centred point: ``|(x, y, z)| - R``."""
    return np.sqrt(x_m**2 + y_m**2 + z_m**2) - radius_m


# ------------------------------------------------------------------ geodetic


def map_to_geodetic(
    x_m: np.ndarray, y_m: np.ndarray, h_m: np.ndarray, origin: OriginConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map frame -> WGS-84 ``(lat_deg, lon_deg, alt_m)``.

    ``x, y`` are the east/north coordinates (pymap3d ENU) of the ground point under
    the aircraft, and ``alt = origin.ground_alt_m + h``. The ground point is found on
    the ellipsoid height of the origin by two fixed-point corrections of the ENU up
    coordinate (sub-millimetre inside any map of this package).
    """
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    up = np.zeros_like(x)
    for _ in range(3):
        lat, lon, alt = pymap3d.enu2geodetic(
            x, y, up, origin.lat_deg, origin.lon_deg, origin.ground_alt_m
        )
        up = up - (np.asarray(alt) - origin.ground_alt_m)
    return np.asarray(lat), np.asarray(lon), origin.ground_alt_m + np.asarray(h_m, dtype=float)


def geodetic_to_map(
    lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray, origin: OriginConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS-84 -> map frame ``(x_m, y_m, h_m)``, the inverse of :func:`map_to_geodetic`."""
    e, n, _ = pymap3d.geodetic2enu(
        lat_deg, lon_deg, origin.ground_alt_m, origin.lat_deg, origin.lon_deg, origin.ground_alt_m
    )
    return np.asarray(e), np.asarray(n), np.asarray(alt_m, dtype=float) - origin.ground_alt_m


def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """North-east-down -> east-north-up (last axis)."""
    v = np.asarray(v_ned, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """East-north-up -> north-east-down (last axis); its own inverse up to naming."""
    return ned_to_enu(v_enu)
