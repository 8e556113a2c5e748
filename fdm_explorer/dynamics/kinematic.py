"""The paper's point-mass model (SPEC §4): constant acceleration over each cycle.

State ``X = [p, v, a]`` per aircraft (local axes x east, y north, z up), advanced by
``X_{k+1} = Phi_CA X_k``; the speed is then kept in ``[v_min, v_max]`` and the effective
acceleration ``(v_{k+1} - v_k) / tau`` replaces the command. With ``clip=True`` (the
paper's map rule) positions are clamped to the map and a clamped axis's velocity rebuilt
from the clamped displacement (then kept in the speed range); without it the caller checks
the map (``terminate``). A profile with a ``[kinematic]`` envelope first limits each
command to what that aircraft can do (:mod:`fdm_explorer.dynamics.envelope`). One call
advances ``n`` aircraft (arrays (n, 3)); docs/environment.md gives the rules in full."""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer.config import G_MPS2, KinematicEnvelope, MapConfig
from fdm_explorer.core.geometry import frame_of, z_from_h
from fdm_explorer.core.jit import kernel
from fdm_explorer.dynamics.base import Status
from fdm_explorer.dynamics.envelope import envelope_rows, roll_pull_rows, straight_roll_state

#: Relative tolerance of the start-speed check (speeds built as v * unit vector).
SPEED_RTOL = 1e-9


def ca_transition(tau_s: float) -> np.ndarray:
    """The 9x9 matrix ``Phi_CA`` acting on ``[p, v, a]`` (reference for tests)."""
    eye = np.eye(3)
    zero = np.zeros((3, 3))
    return np.block(
        [[eye, tau_s * eye, 0.5 * tau_s**2 * eye], [zero, eye, tau_s * eye], [zero, zero, eye]]
    )


class KinematicDynamics:
    """``n`` point-mass aircraft under the CA model, speed clamp and the map rule."""

    can_clip = True

    def __init__(
        self,
        n: int,
        tau_s: float,
        *,
        v_max_mps: float | np.ndarray,
        v_min_mps: float | np.ndarray = 0.0,
        map_cfg: MapConfig,
        clip: bool | None = None,
        envelope: KinematicEnvelope | None = None,
    ) -> None:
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
        self.p_ec = np.zeros((n, 3))  # Earth-centred position [m]
        self.pos_m = np.zeros((n, 3))  # map frame (x, y, h) [m]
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
                prot = (
                    (
                        e.v_protect_lead_s,
                        e.v_protect_band_mps,
                        e.nz_max_at_v_min_g,
                        e.gamma_protect_band_mps,
                        math.radians(e.gamma_max_at_v_min_deg),  # type: ignore[arg-type]
                        e.gamma_recovery_time_s,
                        math.radians(e.gamma_push_rate_max_deg_s),  # type: ignore[arg-type]
                    )
                    if e.protected
                    else (-1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0)
                )
                self._roll_par = np.array(
                    [
                        math.radians(e.roll_rate_dps),  # type: ignore[arg-type]
                        math.radians(e.roll_rate_at_n_max_dps),  # type: ignore[arg-type]
                        e.roll_gain_per_s,
                        e.roll_unload_power,
                        e.nz_lag_s,
                        e.nz_rate_gps,
                        e.push_max_g,
                        1.0 if t_lag <= 0.0 else 1.0 - math.exp(-self.tau_s / t_lag),  # type: ignore[operator]
                        *prot,
                    ]
                )
                self._roll_state = np.zeros((n, 5))  # lift direction, load, f_tan
                tabs = (self._env_nmax, self._env_fmax, self._env_fmin)
                if e.altitude_m is None:  # one set of tables: an altitude axis of one
                    self._rp_alt = np.zeros(1)
                    tabs = tuple(t[None] for t in tabs)  # type: ignore[assignment]
                else:
                    self._rp_alt = np.array(e.altitude_m)
                self._rp_nmax, self._rp_fmax, self._rp_fmin = tabs

    def check_start(
        self, pos_m: np.ndarray, vel_mps: np.ndarray, rows: np.ndarray | None = None
    ) -> None:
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
            raise ValueError(
                f"start speed {speed[j]:g} m/s of aircraft {int(r[j])} is outside "
                f"the profile's [v_min_mps, v_max_mps] = [{lo[j]:g}, {hi[j]:g}] m/s"
            )

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray, mask: np.ndarray | None = None) -> None:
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
                self._roll_state[idx] = straight_roll_state(vel)
        self.nz[idx] = 1.0
        self.ny[idx] = 0.0
        self.status[idx] = Status.OK

    def step(self, accel_cmd_enu: np.ndarray) -> None:
        if self.envelope is not None and self.envelope.roll_pull:
            roll_pull_rows(
                accel_cmd_enu,
                self.vel_mps,
                self.pos_m[:, 2],
                self._rp_alt,
                self._env_speed,
                self._env_load,
                self._rp_nmax,
                self._rp_fmax,
                self._rp_fmin,
                self._roll_par,
                self.tau_s,
                self.v_min,
                self._roll_state,
                self._a_reached,
            )
            accel_cmd_enu = self._a_reached
        elif self.envelope is not None:
            envelope_rows(
                accel_cmd_enu,
                self.vel_mps,
                self._env_speed,
                self._env_load,
                self._env_nmax,
                self._env_fmax,
                self._env_fmin,
                self._env_alpha,
                self._a_reached,
            )
            accel_cmd_enu = self._a_reached
        ca_step_rows(
            self.p_ec,
            self.vel_mps,
            self.acc_mps2,
            accel_cmd_enu,
            self.v_min,
            self.v_max,
            self.tau_s,
            self.radius_m,
            self._clip_lim,
            self.pos_m,
            self.nz,
            self.ny,
        )


@kernel
def speed_in_band(
    vx: float, vy: float, vz: float, lo: float, hi: float
) -> tuple[float, float, float]:
    """``(vx, vy, vz)`` rescaled along its direction into speeds ``[lo, hi]`` (a zero
    vector stays zero): a zero component, such as the outward part at a face, stays zero."""
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if s > hi:
        k = hi / s
    elif lo > s > 0.0:
        k = lo / s
    else:
        return vx, vy, vz
    return vx * k, vy * k, vz * k


@kernel
def ca_step_rows(
    p_ec: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    a_cmd: np.ndarray,
    v_min: np.ndarray,
    v_max: np.ndarray,
    tau: float,
    radius: float,
    clip_lim: np.ndarray,
    pos_m: np.ndarray,
    nz: np.ndarray,
    ny: np.ndarray,
) -> None:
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
                # the clipped displacement over tau can be longer than the new velocity's
                # component (the mean of the old and new velocity moved it)
                v1x, v1y, v1z = speed_in_band(v1x, v1y, v1z, v_min[i], v_max[i])
                ax = (v1x - v0x) / tau
                ay = (v1y - v0y) / tau
                az = (v1z - v0z) / tau
                px, py, pz, h = cx, cy, cz, ch
        p_ec[i, 0], p_ec[i, 1], p_ec[i, 2] = px, py, pz
        pos_m[i, 0], pos_m[i, 1], pos_m[i, 2] = px, py, h
        vel[i, 0], vel[i, 1], vel[i, 2] = v1x, v1y, v1z
        acc[i, 0], acc[i, 1], acc[i, 2] = ax, ay, az
