"""The kinematic twin's envelope: what a point mass that stands for a real aircraft can
fly, per agent step, before the CA update of :mod:`fdm_explorer.dynamics.kinematic`.

A profile with a ``[kinematic]`` envelope (:class:`~fdm_explorer.config.KinematicEnvelope`,
e.g. ``f16-twin``) first limits each command to what that aircraft can do
(:func:`envelope_rows`: load factor ``n_max(v)``, tangential specific force within thrust
and drag), then flies the response: a first-order lag, or with the roll-before-pull keys
:func:`roll_pull_rows`, a lift direction rolled about the velocity and a load factor
built along it over ``ROLL_PULL_SUBSTEPS`` substeps (the flown acceleration is their
mean). Tables per altitude and the autopilot's energy protection apply when given. The
keys are in docs/f16-task.md ("The F-16's kinematic twin against JSBSim")."""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer.config import G_MPS2
from fdm_explorer.core.jit import kernel


def straight_roll_state(vel: np.ndarray) -> np.ndarray:
    """Roll-before-pull state of straight flight at ``vel`` (k, 3): the lift direction the
    world up across the velocity, carrying ``g cos(gamma)``; the tangential force
    ``g sin(gamma)`` (zero acceleration)."""
    v = np.asarray(vel, dtype=float).reshape(-1, 3)
    u = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    up = np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u
    norm = np.linalg.norm(up, axis=1)
    d = np.where(
        norm[:, None] > 1e-9, up / np.maximum(norm, 1e-300)[:, None], np.array([1.0, 0.0, 0.0])
    )
    return np.column_stack([d, norm, u[:, 2] * G_MPS2])


@kernel
def interp_index(grid: np.ndarray, x: float) -> tuple[int, float]:
    """``(i, w)`` with ``x ~ grid[i] (1 - w) + grid[i + 1] w``, clamped to the grid's ends."""
    m = grid.shape[0]
    if m == 1 or x <= grid[0]:
        return 0, 0.0
    if x >= grid[m - 1]:
        return m - 2, 1.0
    i = 0
    while grid[i + 1] < x:
        i += 1
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


@kernel
def bilinear(table: np.ndarray, i: int, wi: float, j: int, wj: float) -> float:
    if table.shape[0] == 1:
        i, wi = 0, 0.0
    if table.shape[1] == 1:
        j, wj = 0, 0.0
    a = table[i, j] * (1.0 - wj) + (table[i, j + 1] * wj if wj > 0.0 else 0.0)
    if wi <= 0.0:
        return a
    b = table[i + 1, j] * (1.0 - wj) + (table[i + 1, j + 1] * wj if wj > 0.0 else 0.0)
    return a * (1.0 - wi) + b * wi


@kernel
def envelope_rows(
    a_cmd: np.ndarray,
    vel: np.ndarray,
    speeds: np.ndarray,
    loads: np.ndarray,
    n_max: np.ndarray,
    f_max: np.ndarray,
    f_min: np.ndarray,
    alpha: float,
    a_reached: np.ndarray,
) -> None:
    """Row kernel of the envelope (module docstring): the command ``a_cmd`` (ENU [m/s^2])
    limited to the load factor ``n_max(v)`` and the tangential specific force
    ``[f_min(v, n), f_max(v, n)]``, then ``a_reached += alpha (limited - a_reached)``."""
    for i in range(a_cmd.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        ax, ay, az = a_cmd[i, 0], a_cmd[i, 1], a_cmd[i, 2]
        if speed > 0.0:
            ux, uy, uz = vx / speed, vy / speed, vz / speed
            # specific force f = a - g_vec, g_vec = (0, 0, -g): across and along the velocity
            fx, fy, fz = ax, ay, az + G_MPS2
            f_tan = fx * ux + fy * uy + fz * uz
            px, py, pz = fx - f_tan * ux, fy - f_tan * uy, fz - f_tan * uz
            n = math.sqrt(px * px + py * py + pz * pz) / G_MPS2
            si, sw = interp_index(speeds, speed)
            m = speeds.shape[0]
            n_top = n_max[si] * (1.0 - sw) + (n_max[si + 1] * sw if m > 1 and sw > 0.0 else 0.0)
            if n > n_top and n > 0.0:
                k = n_top / n
                px, py, pz = px * k, py * k, pz * k
                n = n_top
            li, lw = interp_index(loads, n)
            hi = bilinear(f_max, si, sw, li, lw)
            lo = bilinear(f_min, si, sw, li, lw)
            f_tan = min(max(f_tan, lo), hi)
            ax = px + f_tan * ux
            ay = py + f_tan * uy
            az = pz + f_tan * uz - G_MPS2
        a_reached[i, 0] += alpha * (ax - a_reached[i, 0])
        a_reached[i, 1] += alpha * (ay - a_reached[i, 1])
        a_reached[i, 2] += alpha * (az - a_reached[i, 2])


#: Substeps of the roll-before-pull response per agent step (its roll and load dynamics).
ROLL_PULL_SUBSTEPS = 8


@kernel
def roll_pull_rows(
    a_cmd: np.ndarray,
    vel: np.ndarray,
    height: np.ndarray,
    alts: np.ndarray,
    speeds: np.ndarray,
    loads: np.ndarray,
    n_max: np.ndarray,
    f_max: np.ndarray,
    f_min: np.ndarray,
    par: np.ndarray,
    tau: float,
    v_min: np.ndarray,
    state: np.ndarray,
    a_out: np.ndarray,
) -> None:
    """Row kernel of the roll-before-pull response (module docstring, ``KinematicEnvelope``).

    The tables have a leading altitude dimension (``n_max[altitude, speed]``,
    ``f_max[altitude, speed, load]`` on the grid ``alts``; one altitude: the same tables at
    every height), interpolated linearly in ``height`` [m].

    ``state[i] = (d_x, d_y, d_z, n, f_tan)``: the unit lift direction (across the velocity),
    the load factor along it [g] and the tangential specific force [m/s^2] reached.
    ``par = (roll_rate_1g, roll_rate_nmax [rad/s], roll_gain [1/s], unload_power,
    nz_lag [s], nz_rate [g/s], push_max [g], tangential alpha per agent step, then the
    energy protection: lead [s] (< 0: none), load band [m/s], load at v_min [g], climb
    band [m/s], climb limit at v_min [rad], recovery time [s], push rate [rad/s])``;
    ``v_min`` [m/s] per row.
    ``a_out[i]``: the mean acceleration (ENU [m/s^2]) over the agent step.

    One function on purpose: a numba row kernel (the twin's hot loop, every agent step of
    every env), whose substeps carry a dozen scalars each; cut into calls it would pass them
    back and forth through arrays."""
    rate_1g, rate_top, gain, power = par[0], par[1], par[2], par[3]
    nz_lag, nz_rate, push_max, alpha_t = par[4], par[5], par[6], par[7]
    lead, n_band, n_at_vmin, g_band = par[8], par[9], par[10], par[11]
    gam_at_vmin, gam_time, push_rate = par[12], par[13], par[14]
    m_sub = ROLL_PULL_SUBSTEPS
    dt = tau / m_sub
    k_nz = 1.0 if nz_lag <= 0.0 else 1.0 - math.exp(-dt / nz_lag)
    for i in range(a_cmd.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed <= 0.0:
            a_out[i, 0], a_out[i, 1], a_out[i, 2] = a_cmd[i, 0], a_cmd[i, 1], a_cmd[i, 2]
            continue
        ux, uy, uz = vx / speed, vy / speed, vz / speed
        fx, fy, fz = a_cmd[i, 0], a_cmd[i, 1], a_cmd[i, 2] + G_MPS2
        f_tan = fx * ux + fy * uy + fz * uz
        px, py, pz = fx - f_tan * ux, fy - f_tan * uy, fz - f_tan * uz
        p_norm = math.sqrt(px * px + py * py + pz * pz)
        n_cmd = p_norm / G_MPS2
        si, sw = interp_index(speeds, speed)
        ai, aw = interp_index(alts, height[i])
        m = speeds.shape[0]
        row = n_max[ai]
        n_top = row[si] * (1.0 - sw) + (row[si + 1] * sw if m > 1 and sw > 0.0 else 0.0)
        if aw > 0.0:
            row = n_max[ai + 1]
            n_up = row[si] * (1.0 - sw) + (row[si + 1] * sw if m > 1 and sw > 0.0 else 0.0)
            n_top = n_top * (1.0 - aw) + n_up * aw
        # the lift direction reached, made perpendicular to the new velocity
        dx, dy, dz, n = state[i, 0], state[i, 1], state[i, 2], state[i, 3]
        along = dx * ux + dy * uy + dz * uz
        dx, dy, dz = dx - along * ux, dy - along * uy, dz - along * uz
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        # world up across the velocity (the normal axis of the command frame)
        wx, wy, wz = -uz * ux, -uz * uy, 1.0 - uz * uz
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if dn < 0.5:  # lost (a velocity turned onto the old lift direction): wings level
            if wn > 1e-9:
                dx, dy, dz = wx / wn, wy / wn, wz / wn
            else:
                dx, dy, dz = 1.0, 0.0, 0.0
                along = ux
                dx, dy, dz = dx - along * ux, -along * uy, -along * uz
                dn = math.sqrt(dx * dx + dy * dy + dz * dz)
                dx, dy, dz = dx / dn, dy / dn, dz / dn
        else:
            dx, dy, dz = dx / dn, dy / dn, dz / dn
        if lead >= 0.0 and wn > 1e-9:
            # energy protection (the autopilot's): on the speed predicted ahead
            trend = state[i, 4] - G_MPS2 * uz  # the last cycle's dv/dt
            above = speed + lead * (trend if trend < 0.0 else 0.0) - v_min[i]
            if above < n_band:
                low = min(n_at_vmin, n_top)
                n_top = low + (n_top - low) * (above / n_band if above > 0.0 else 0.0)
            if above < g_band:
                frac = above / g_band if above > 0.0 else 0.0
                gam_lim = gam_at_vmin + (0.5 * math.pi - gam_at_vmin) * frac
                gam = math.asin(uz if uz < 1.0 else 1.0)
                rate = max((gam_lim - gam) / gam_time, -push_rate)
                f_nor = (px * wx + py * wy + pz * wz) / wn
                f_nor_max = speed * rate + G_MPS2 * wn  # wn = cos(gamma)
                if f_nor > f_nor_max:
                    cut = (f_nor - f_nor_max) / wn
                    px, py, pz = px - cut * wx, py - cut * wy, pz - cut * wz
                    p_norm = math.sqrt(px * px + py * py + pz * pz)
                    n_cmd = p_norm / G_MPS2
        # the target: direction and signed load (a small downward force is pushed)
        if n_cmd <= 1e-9:
            tx, ty, tz, n_t = dx, dy, dz, 0.0
        else:
            tx, ty, tz = px / p_norm, py / p_norm, pz / p_norm
            n_t = min(n_cmd, n_top)
            ref = (px * wx + py * wy + pz * wz) if wn > 0.25 else (px * dx + py * dy + pz * dz)
            if ref < 0.0 and n_cmd <= push_max:
                tx, ty, tz, n_t = -tx, -ty, -tz, -n_t
        # u x d: the direction the lift direction rolls toward (positive bank error)
        cx, cy, cz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx
        err = math.atan2(tx * cx + ty * cy + tz * cz, tx * dx + ty * dy + tz * dz)
        mx = my = mz = 0.0
        for _ in range(m_sub):
            load = (abs(n) - 1.0) / (n_top - 1.0) if n_top > 1.0 else 1.0
            load = 0.0 if load < 0.0 else 1.0 if load > 1.0 else load
            rmax = rate_1g + (rate_top - rate_1g) * load
            droll = gain * err
            droll = (-rmax if droll < -rmax else rmax if droll > rmax else droll) * dt
            if abs(droll) > abs(err):
                droll = err
            err -= droll
            c, s_ = math.cos(droll), math.sin(droll)
            dx, dy, dz = dx * c + cx * s_, dy * c + cy * s_, dz * c + cz * s_
            cx, cy, cz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx
            # roll, then pull: the load above 1 g unloaded while the bank error is large
            ce = math.cos(err)
            if n_t > 1.0:
                n_aim = 1.0 + (n_t - 1.0) * (ce**power if ce > 0.0 else 0.0)
            else:
                n_aim = n_t
            dn_step = k_nz * (n_aim - n)
            lim = nz_rate * dt
            n += -lim if dn_step < -lim else lim if dn_step > lim else dn_step
            n = -n_top if n < -n_top else n_top if n > n_top else n  # lift ends at n_max(v)
            mx += n * dx
            my += n * dy
            mz += n * dz
        mx, my, mz = mx * G_MPS2 / m_sub, my * G_MPS2 / m_sub, mz * G_MPS2 / m_sub
        # tangential: limited by thrust and drag at this speed and load, then lagged
        li, lw = interp_index(loads, abs(n))
        hi = bilinear(f_max[ai], si, sw, li, lw)
        lo = bilinear(f_min[ai], si, sw, li, lw)
        if aw > 0.0:
            hi = hi * (1.0 - aw) + bilinear(f_max[ai + 1], si, sw, li, lw) * aw
            lo = lo * (1.0 - aw) + bilinear(f_min[ai + 1], si, sw, li, lw) * aw
        f_t = state[i, 4]
        f_t += alpha_t * (min(max(f_tan, lo), hi) - f_t)
        state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4] = dx, dy, dz, n, f_t
        # kinematic acceleration: across (gravity's part included) and along the velocity
        mz -= G_MPS2 - G_MPS2 * uz * uz
        mx += G_MPS2 * uz * ux
        my += G_MPS2 * uz * uy
        a_t = f_t - G_MPS2 * uz
        # the CA step moves the velocity along the chord, v + tau a: a turn's acceleration
        # across it would add |a_p|^2 tau / (2 v) of speed (3 m/s^2 at 7 g and 300 m/s, more
        # than the F-16's thrust leaves there); take it off along the velocity so that the
        # speed changes by tau a_t as on the arc
        a_p2 = mx * mx + my * my + mz * mz
        s_t = speed + tau * a_t
        if s_t > 0.0 and s_t * s_t > a_p2 * tau * tau:
            a_t = (math.sqrt(s_t * s_t - a_p2 * tau * tau) - speed) / tau
        a_out[i, 0] = mx + a_t * ux
        a_out[i, 1] = my + a_t * uy
        a_out[i, 2] = mz + a_t * uz
