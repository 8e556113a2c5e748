"""The paper's point-mass model (SPEC §4): constant acceleration over each cycle.

State ``X = [p, v, a]`` per aircraft, in the paper's Earth-centred Cartesian form (the
map at the pole of a sphere of radius R; local axes x east, y north, z up), and::

    X_{k+1} = Phi_CA X_k,   Phi_CA = [[I, tau I, tau^2/2 I], [0, I, tau I], [0, 0, I]]

After the velocity update the speed is kept in ``[v_min, v_max]``: above v_max the
velocity is rescaled (the paper's rule); below v_min (0 in the paper's profile) the part
across the old velocity is kept and the along-track part restored, so the speed floor
never inflates a turn beyond the overload bounds. The effective acceleration
``a = (v_{k+1} - v_k) / tau`` replaces the command, so position, velocity and
acceleration satisfy ``Phi_CA`` exactly away from the map faces.

With ``clip=True`` (the paper's map rule) x, y are then clamped to the map and h to the
altitude band, and, as in the authors' code, the velocity of each clamped axis is rebuilt
from the clamped displacement, ``v_{k+1} = (p_{k+1, clipped} - p_k) / tau``: its outward
part disappears, so an aircraft slides along a face or turns off it within one cycle; it
never sticks to it. The stored acceleration becomes ``(v_{k+1} - v_k) / tau`` (the face
included); the load factors ``nz``/``ny`` are those of the flown command, before the face.
Without clipping the caller checks the map (rule ``terminate``).

Position update: the paper's ``Phi_CA`` moves the position by ``v_k tau + a tau^2 / 2``
(the mean of the old and new velocity times tau); the authors' code moves it by
``v_{k+1} tau``. The two differ by ``|v_{k+1} - v_k| tau / 2 <= v_max tau`` per cycle
(reached only by a full reversal; for an overload-limited command it is at most
``|a| tau^2 / 2``, under 11.3 m at level 3 with the paper's 8 g box). The project keeps
the paper's form.

A profile with a ``[kinematic]`` envelope (:class:`~fdm_explorer.config.KinematicEnvelope`,
e.g. ``f16-twin``, the F-16's kinematic twin) first limits each command to what that
aircraft can do (:func:`envelope_rows`): its load factor to ``n_max(v)``, its tangential
specific force to what thrust and drag allow at that speed and load factor, and the
acceleration then follows the limited command through a first-order lag. The paper's
profile has none: the command goes to ``Phi_CA`` as it is.

With the envelope's roll-before-pull keys (``KinematicEnvelope.roll_pull``, the F-16's twin)
the lag is replaced by :func:`roll_pull_rows`, the response of an aircraft that turns its
lift: the perpendicular specific force is a load factor ``n`` along a lift direction
``d`` across the velocity (``d`` carried from cycle to cycle, made perpendicular to each
new velocity). Over ``ROLL_PULL_SUBSTEPS`` substeps of the cycle ``d`` rolls about the
velocity toward the command's direction at ``roll_gain_per_s`` x the bank error, at most
the roll rate (``roll_rate_dps`` at 1 g down to ``roll_rate_at_n_max_dps`` at
``n_max(v)``), while the load target above 1 g is unloaded by ``cos(bank error) **
roll_unload_power`` (roll, then pull); ``n`` follows it through ``nz_lag_s``, slewed at
most ``nz_rate_gps``; a downward force of at most ``push_max_g`` is pushed (negative
``n``) instead of rolled inverted. The tangential specific force, limited as above at the
load reached, follows through ``tangential_lag_s`` in the velocity frame. The flown
acceleration is the substeps' mean. With ``altitude_m`` the tables are interpolated
linearly in the height (the F-16's sustained pull falls by ~2 g from 1 to 7.5 km); with
the protection keys the autopilot's speed floor acts on the command first (near v_min, on
the speed predicted ahead, the load ceiling ramps down and a climb above the flight-path
limit is pushed down). A lag of the whole ENU vector (the plain model) keeps
the old direction of a turning aircraft's centripetal force, which tilts forward: at 7 g
and 300 m/s with a 1 s lag ~15 m/s^2 of spurious thrust, what made the first twin
~50 m/s too fast after 10 s of manoeuvres (``scripts/make_twin.py``).

One call advances ``n`` independent aircraft (arrays of shape (n, 3)); a single
environment is the case n = 1 of the same code.
"""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer.config import G_MPS2, KinematicEnvelope, MapConfig
from fdm_explorer.core.geometry import frame_of, z_from_h
from fdm_explorer.core.jit import kernel
from fdm_explorer.dynamics.base import Status

#: Relative tolerance of the start-speed check (speeds built as v * unit vector).
SPEED_RTOL = 1e-9


def ca_transition(tau_s: float) -> np.ndarray:
    """The 9x9 matrix ``Phi_CA`` acting on ``[p, v, a]`` (reference for tests)."""
    eye = np.eye(3)
    zero = np.zeros((3, 3))
    return np.block([[eye, tau_s * eye, 0.5 * tau_s**2 * eye],
                     [zero, eye, tau_s * eye],
                     [zero, zero, eye]])


class KinematicDynamics:
    """``n`` point-mass aircraft under the CA model, speed clamp and the map rule."""

    can_clip = True

    def __init__(self, n: int, tau_s: float, *, v_max_mps: float | np.ndarray,
                 v_min_mps: float | np.ndarray = 0.0, map_cfg: MapConfig,
                 clip: bool | None = None, envelope: KinematicEnvelope | None = None) -> None:
        if n < 1:
            raise ValueError(f"n = {n} aircraft: need at least 1")
        if not tau_s > 0:
            raise ValueError(f"tau_s = {tau_s} must be > 0")
        self.n = n
        self.tau_s = float(tau_s)
        self.v_max = np.broadcast_to(np.asarray(v_max_mps, dtype=float), (n,)).copy()
        self.v_min = np.broadcast_to(np.asarray(v_min_mps, dtype=float), (n,)).copy()
        self.map = map_cfg
        self.clip = (map_cfg.boundary == "clip") if clip is None else clip
        self.radius_m = map_cfg.earth_radius_m
        self.p_ec = np.zeros((n, 3))    # Earth-centred position [m]
        self.pos_m = np.zeros((n, 3))   # map frame (x, y, h) [m]
        self.vel_mps = np.zeros((n, 3))
        self.acc_mps2 = np.zeros((n, 3))
        self.nz = np.ones(n)
        self.ny = np.zeros(n)
        self.status = np.zeros(n, dtype=np.int8)
        lim = (map_cfg.half_width_m, map_cfg.h_min_m, map_cfg.h_max_m)
        self._clip_lim = np.tile(lim if self.clip else (np.nan,) * 3, (n, 1))
        self.envelope = envelope
        if envelope is not None:
            self._env_speed = np.array(envelope.speed_mps)
            self._env_load = np.array(envelope.load_g)
            self._env_nmax = np.array(envelope.n_max_g)
            self._env_fmax = np.array(envelope.f_tan_max_mps2)
            self._env_fmin = np.array(envelope.f_tan_min_mps2)
            lag = envelope.response_lag_s
            self._env_alpha = 1.0 if lag <= 0.0 else 1.0 - math.exp(-self.tau_s / lag)
            self._a_reached = np.zeros((n, 3))  # the lagged acceleration [m/s^2]
            self._a_env = np.zeros((n, 3))
            if envelope.roll_pull:
                e = envelope
                t_lag = e.tangential_lag_s
                prot = (e.v_protect_lead_s, e.v_protect_band_mps, e.nz_max_at_v_min_g,
                        e.gamma_protect_band_mps, math.radians(e.gamma_max_at_v_min_deg),
                        e.gamma_recovery_time_s, math.radians(e.gamma_push_rate_max_deg_s)
                        ) if e.protected else (-1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0)
                self._roll_par = np.array([
                    math.radians(e.roll_rate_dps), math.radians(e.roll_rate_at_n_max_dps),
                    e.roll_gain_per_s, e.roll_unload_power, e.nz_lag_s, e.nz_rate_gps,
                    e.push_max_g, 1.0 if t_lag <= 0.0 else 1.0 - math.exp(-self.tau_s / t_lag),
                    *prot])
                self._roll_state = np.zeros((n, 5))  # lift direction, load, f_tan
                tabs = (self._env_nmax, self._env_fmax, self._env_fmin)
                if e.altitude_m is None:  # one set of tables: an altitude axis of one
                    self._rp_alt = np.zeros(1)
                    tabs = tuple(t[None] for t in tabs)
                else:
                    self._rp_alt = np.array(e.altitude_m)
                self._rp_nmax, self._rp_fmax, self._rp_fmin = tabs

    def check_start(self, pos_m: np.ndarray, vel_mps: np.ndarray,
                    rows: np.ndarray | None = None) -> None:
        """One-line ``ValueError`` unless the speed of every ``(k, 3)`` start velocity is in
        ``[v_min, v_max]`` of its row (``rows``, default 0..k-1): a faster or slower start
        would be clamped silently at the first step. Changes nothing."""
        vel = np.asarray(vel_mps, dtype=np.float64).reshape(-1, 3)
        r = np.arange(vel.shape[0]) if rows is None else np.asarray(rows)
        speed = np.linalg.norm(vel, axis=1)
        lo, hi = self.v_min[r], self.v_max[r]
        bad = np.flatnonzero((speed < lo * (1.0 - SPEED_RTOL)) | (speed > hi * (1.0 + SPEED_RTOL)))
        if bad.size:
            j = int(bad[0])
            raise ValueError(f"start speed {speed[j]:g} m/s of aircraft {int(r[j])} is outside "
                             f"the profile's [v_min_mps, v_max_mps] = [{lo[j]:g}, {hi[j]:g}] m/s")

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray,
              mask: np.ndarray | None = None) -> None:
        idx = slice(None) if mask is None else mask
        pos = np.asarray(pos_m, dtype=float)
        pos = pos if mask is None else pos[mask] if pos.shape[0] == self.n else pos
        vel = np.asarray(vel_mps, dtype=float)
        vel = vel if mask is None else vel[mask] if vel.shape[0] == self.n else vel
        self.pos_m[idx] = pos
        self.p_ec[idx, 0] = pos[:, 0]
        self.p_ec[idx, 1] = pos[:, 1]
        self.p_ec[idx, 2] = z_from_h(pos[:, 0], pos[:, 1], pos[:, 2], self.radius_m)
        self.vel_mps[idx] = vel
        self.acc_mps2[idx] = 0.0
        if self.envelope is not None:
            self._a_reached[idx] = 0.0  # straight flight
            if self.envelope.roll_pull:
                self._roll_state[idx] = _straight_roll_state(vel)
        self.nz[idx] = 1.0
        self.ny[idx] = 0.0
        self.status[idx] = Status.OK

    def step(self, accel_cmd_enu: np.ndarray) -> None:
        if self.envelope is not None and self.envelope.roll_pull:
            roll_pull_rows(accel_cmd_enu, self.vel_mps, self.pos_m[:, 2], self._rp_alt,
                           self._env_speed, self._env_load, self._rp_nmax, self._rp_fmax,
                           self._rp_fmin, self._roll_par, self.tau_s, self.v_min,
                           self._roll_state, self._a_reached)
            accel_cmd_enu = self._a_reached
        elif self.envelope is not None:
            envelope_rows(accel_cmd_enu, self.vel_mps, self._env_speed, self._env_load,
                          self._env_nmax, self._env_fmax, self._env_fmin, self._env_alpha,
                          self._a_reached)
            accel_cmd_enu = self._a_reached
        ca_step_rows(self.p_ec, self.vel_mps, self.acc_mps2, accel_cmd_enu, self.v_min,
                     self.v_max, self.tau_s, self.radius_m, self._clip_lim, self.pos_m,
                     self.nz, self.ny)


def _straight_roll_state(vel: np.ndarray) -> np.ndarray:
    """Roll-before-pull state of straight flight at ``vel`` (k, 3): the lift direction the
    world up across the velocity, carrying ``g cos(gamma)``; the tangential force
    ``g sin(gamma)`` (zero acceleration)."""
    v = np.asarray(vel, dtype=float).reshape(-1, 3)
    u = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    up = np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u
    norm = np.linalg.norm(up, axis=1)
    d = np.where(norm[:, None] > 1e-9, up / np.maximum(norm, 1e-300)[:, None],
                 np.array([1.0, 0.0, 0.0]))
    return np.column_stack([d, norm, u[:, 2] * G_MPS2])


@kernel
def _interp_index(grid: np.ndarray, x: float) -> tuple[int, float]:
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
def _bilinear(table: np.ndarray, i: int, wi: float, j: int, wj: float) -> float:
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
def envelope_rows(a_cmd: np.ndarray, vel: np.ndarray, speeds: np.ndarray, loads: np.ndarray,
                  n_max: np.ndarray, f_max: np.ndarray, f_min: np.ndarray, alpha: float,
                  a_reached: np.ndarray) -> None:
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
            si, sw = _interp_index(speeds, speed)
            m = speeds.shape[0]
            n_top = n_max[si] * (1.0 - sw) + (n_max[si + 1] * sw if m > 1 and sw > 0.0 else 0.0)
            if n > n_top and n > 0.0:
                k = n_top / n
                px, py, pz = px * k, py * k, pz * k
                n = n_top
            li, lw = _interp_index(loads, n)
            hi = _bilinear(f_max, si, sw, li, lw)
            lo = _bilinear(f_min, si, sw, li, lw)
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
def roll_pull_rows(a_cmd: np.ndarray, vel: np.ndarray, height: np.ndarray, alts: np.ndarray,
                   speeds: np.ndarray, loads: np.ndarray, n_max: np.ndarray, f_max: np.ndarray,
                   f_min: np.ndarray, par: np.ndarray, tau: float, v_min: np.ndarray,
                   state: np.ndarray, a_out: np.ndarray) -> None:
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
    ``a_out[i]``: the mean acceleration (ENU [m/s^2]) over the agent step."""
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
        si, sw = _interp_index(speeds, speed)
        ai, aw = _interp_index(alts, height[i])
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
                n_aim = 1.0 + (n_t - 1.0) * (ce ** power if ce > 0.0 else 0.0)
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
        li, lw = _interp_index(loads, abs(n))
        hi = _bilinear(f_max[ai], si, sw, li, lw)
        lo = _bilinear(f_min[ai], si, sw, li, lw)
        if aw > 0.0:
            hi = hi * (1.0 - aw) + _bilinear(f_max[ai + 1], si, sw, li, lw) * aw
            lo = lo * (1.0 - aw) + _bilinear(f_min[ai + 1], si, sw, li, lw) * aw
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


@kernel
def ca_step_rows(p_ec: np.ndarray, vel: np.ndarray, acc: np.ndarray, a_cmd: np.ndarray,
                 v_min: np.ndarray, v_max: np.ndarray, tau: float, radius: float,
                 clip_lim: np.ndarray, pos_m: np.ndarray, nz: np.ndarray,
                 ny: np.ndarray) -> None:
    """Row kernel: CA update, speed clamp, load factors and the clip map rule, in place.

    ``clip_lim[i] = (half_width, h_min, h_max)`` for rows that clip, NaN for rows that don't.
    """
    for i in range(p_ec.shape[0]):
        v0x, v0y, v0z = vel[i, 0], vel[i, 1], vel[i, 2]
        v1x = v0x + tau * a_cmd[i, 0]
        v1y = v0y + tau * a_cmd[i, 1]
        v1z = v0z + tau * a_cmd[i, 2]
        speed = math.sqrt(v1x * v1x + v1y * v1y + v1z * v1z)
        s0 = math.sqrt(v0x * v0x + v0y * v0y + v0z * v0z)
        if speed > v_max[i]:  # the paper's rule: rescale onto v_max
            k = v_max[i] / speed
            v1x *= k
            v1y *= k
            v1z *= k
        elif speed < v_min[i] and s0 > 0.0:
            # speed floor: keep the turn (the part across the old velocity) and give the
            # along-track part what brings the speed back to v_min; rescaling would inflate
            # the turn beyond the overload bounds
            ux, uy, uz = v0x / s0, v0y / s0, v0z / s0
            along = v1x * ux + v1y * uy + v1z * uz
            px, py, pz = v1x - along * ux, v1y - along * uy, v1z - along * uz
            perp = math.sqrt(px * px + py * py + pz * pz)
            if perp >= v_min[i]:
                k = v_min[i] / perp
                v1x, v1y, v1z = px * k, py * k, pz * k
            else:
                along = math.sqrt(v_min[i] * v_min[i] - perp * perp)
                v1x, v1y, v1z = px + along * ux, py + along * uy, pz + along * uz
        elif speed < v_min[i] and speed > 0.0:
            k = v_min[i] / speed
            v1x *= k
            v1y *= k
            v1z *= k
        ax = (v1x - v0x) / tau
        ay = (v1y - v0y) / tau
        az = (v1z - v0z) / tau
        px = p_ec[i, 0] + 0.5 * tau * (v0x + v1x)
        py = p_ec[i, 1] + 0.5 * tau * (v0y + v1y)
        pz = p_ec[i, 2] + 0.5 * tau * (v0z + v1z)
        # achieved load factors: specific force (a - g) on the command frame's X_c, Z_c
        st, ct, sp, cp = frame_of(v0x, v0y, v0z)
        fz = az + G_MPS2
        ny[i] = (ax * sp - ay * cp) / G_MPS2
        nz[i] = (fz * ct - (ax * cp + ay * sp) * st) / G_MPS2
        h = math.sqrt(px * px + py * py + pz * pz) - radius
        hw = clip_lim[i, 0]
        if hw == hw:  # not NaN: this row clips to the map
            cx = min(max(px, -hw), hw)
            cy = min(max(py, -hw), hw)
            ch = min(max(h, clip_lim[i, 1]), clip_lim[i, 2])
            if cx != px or cy != py or ch != h:
                cz = math.sqrt((radius + ch) ** 2 - cx * cx - cy * cy)
                # authors' code: the velocity of a clipped axis is the clipped displacement
                # over the cycle, so its outward part is gone (slide along the face or turn
                # off it at once, never stick to it)
                if cx != px:
                    v1x = (cx - p_ec[i, 0]) / tau
                if cy != py:
                    v1y = (cy - p_ec[i, 1]) / tau
                if ch != h:
                    v1z = (cz - p_ec[i, 2]) / tau
                ax = (v1x - v0x) / tau
                ay = (v1y - v0y) / tau
                az = (v1z - v0z) / tau
                px, py, pz, h = cx, cy, cz, ch
        p_ec[i, 0], p_ec[i, 1], p_ec[i, 2] = px, py, pz
        pos_m[i, 0], pos_m[i, 1], pos_m[i, 2] = px, py, h
        vel[i, 0], vel[i, 1], vel[i, 2] = v1x, v1y, v1z
        acc[i, 0], acc[i, 1], acc[i, 2] = ax, ay, az
