"""Target motion (SPEC §6): a point mass flown by a simple behaviour, in both back ends.

Each model (``random``, ``straight``, ``weave``, ``evasive``, ``mixture``,
``random-aircraft``) chooses an action in ``[-1, 1]^3`` every cycle, turned into an
acceleration by the UCAV's command layer (with the target's own overloads) and integrated
by the same CA model, at the model's constant speed. The target always obeys the ``clip``
map rule (only the UCAV's leaving the map may end an episode). What each model flies is in
docs/environment.md ("Target models") and, for ``random-aircraft``, docs/f16-task.md."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fdm_explorer.config import G_MPS2, MapConfig, TargetConfig
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.core.geometry import frame_of
from fdm_explorer.core.jit import kernel
from fdm_explorer.dynamics.kinematic import KinematicDynamics
from fdm_explorer.sim.streams import row_generators

#: Turn-angle step of the escape-turn prediction [rad]: 5 deg puts the sampled arc within
#: ~1 m of the true one at the F-16 task's 1.2 km radius.
ARC_STEP_RAD = math.radians(5.0)
#: Flight path [deg] of ``random-aircraft`` leaving the floor or ceiling once levelled off.
RETURN_FLIGHT_PATH_DEG = 5.0
#: Cycles of random turns a row draws at once from its generator (one call per block).
TURN_BLOCK = 64


class Target:
    """A batch of ``n`` targets of one model."""

    def __init__(self, cfg: TargetConfig, n: int, tau_s: float, map_cfg: MapConfig) -> None:
        self.cfg = cfg
        self.model = cfg.model
        self.n = n
        self.tau_s = tau_s
        self.components = cfg.components
        speeds = [
            cfg.evasive_speed_mps if m == "evasive" else cfg.speed_mps for m in self.components
        ]
        self._speeds = np.array(speeds)
        weights = (
            np.array([cfg.mixture[m] for m in self.components])
            if cfg.model == "mixture"
            else np.ones(1)
        )
        self._cum = np.cumsum(weights) / weights.sum()
        self.kind = np.zeros(n, dtype=np.int8)  # mixture: each row's model (components index)
        self.speed_mps = float(max(speeds))
        self.dyn = KinematicDynamics(
            n, tau_s, v_max_mps=self.speed_mps, v_min_mps=self.speed_mps, map_cfg=map_cfg, clip=True
        )
        self.command = AccelerationCommand(cfg.n_f, cfg.n_g)
        self.phase = np.zeros(n)
        self._action = np.zeros((n, 3))
        self.side = np.zeros(n, dtype=np.int8)  # random-aircraft: escape turn held (+1 right)
        self.climb = np.zeros(n, dtype=np.int8)  # and the vertical guard (+1 off the floor)
        # random turns: each row's block of TURN_BLOCK cycles, drawn from its generator
        self.rngs: list[np.random.Generator | None] = [None] * n
        draws_turns = self.model in ("random", "random-aircraft") or "random" in self.components
        self.turns = np.zeros((n if draws_turns else 0, TURN_BLOCK, 3))
        self.turn_at = np.full(n, TURN_BLOCK, dtype=np.int64)
        self._all = np.arange(n)

    @property
    def pos_m(self) -> np.ndarray:
        return self.dyn.pos_m

    @property
    def vel_mps(self) -> np.ndarray:
        return self.dyn.vel_mps

    def reset(
        self, pos_m: np.ndarray, vel_mps: np.ndarray, rng: Any, mask: np.ndarray | None = None
    ) -> None:
        """Start the targets of ``mask`` (all when None) at ``(pos_m, vel_mps)`` of the reset
        rows; ``rng``: those rows' generators, or one whose spawned children they get
        (:func:`~fdm_explorer.sim.streams.row_generators`). Each
        row draws, in order: a uniform for a mixture's model, one for the weave phase
        (both drawn whatever the model), then, as it flies, its turns in blocks of
        :data:`TURN_BLOCK` cycles (random models only)."""
        rows = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        gens = row_generators(rng, rows.size)
        draws = np.array([g.random(2) for g in gens]).reshape(len(gens), 2)
        for r, g in zip(rows.tolist(), gens, strict=True):
            self.rngs[r] = g
        if self.model == "mixture":
            pos_m, vel_mps = self._draw_components(pos_m, vel_mps, draws[:, 0], mask)
        self.dyn.reset(pos_m, vel_mps, mask)
        self.side[rows] = 0
        self.climb[rows] = 0
        self.phase[rows] = (2.0 * np.pi) * draws[:, 1]
        self.turn_at[rows] = TURN_BLOCK  # the first cycle draws a new block

    def _turns(self, rows: np.ndarray) -> np.ndarray:
        """The random turns (k, 3) of ``rows`` this cycle, from each row's own blocks."""
        at = self.turn_at
        for r in rows[at[rows] >= TURN_BLOCK].tolist():
            block = self.rngs[r].random((TURN_BLOCK, 3))
            _to_signed(block)
            self.turns[r] = block
            at[r] = 0
        out = self.turns[rows, at[rows]]
        at[rows] += 1
        return out

    def _draw_components(
        self, pos_m: np.ndarray, vel_mps: np.ndarray, u: np.ndarray, mask: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``mixture``: the model of each reset row from its uniform draw ``u`` (k,), its
        speed set and the start velocities scaled to it; returns the starts of the reset
        rows."""
        pos = np.asarray(pos_m, dtype=float)
        vel = np.array(vel_mps, dtype=float)
        if mask is not None and vel.shape[0] == self.n:
            pos, vel = pos[mask], vel[mask]
        kind = np.minimum(np.searchsorted(self._cum, u, side="right"), len(self.components) - 1)
        idx = slice(None) if mask is None else mask
        self.kind[idx] = kind
        speed = self._speeds[kind]
        self.dyn.v_max[idx] = speed
        self.dyn.v_min[idx] = speed
        norm = np.linalg.norm(vel, axis=1)
        vel *= np.divide(speed, norm, out=np.ones_like(norm), where=norm > 0)[:, None]
        return pos, vel

    def start_states(self, pos_m: np.ndarray, vel_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model's starts from drawn ``(k, 3)`` states: ``random-aircraft`` turns a start
        without room to turn toward the map's centre (module docstring); every other model
        (and every start with room) is returned as drawn. Draws nothing."""
        if self.model != "random-aircraft":
            return pos_m, vel_mps
        vel = np.array(vel_mps, dtype=float)
        m = self.dyn.map
        _aircraft_starts(
            np.asarray(pos_m, dtype=float),
            vel,
            self.cfg.n_f,
            m.half_width_m,
            m.h_min_m,
            m.h_max_m,
            self.cfg.face_margin_m,
            self.cfg.face_hysteresis_m,
            self.tau_s,
        )
        return pos_m, vel

    def action(self, t_s: np.ndarray, ucav_pos_m: np.ndarray) -> np.ndarray:
        """The target's action ``(n, 3)`` at times ``t_s`` (n,) given the UCAV positions."""
        a = self._action
        if self.model == "mixture":
            return self._mixture_action(t_s, ucav_pos_m)
        if self.model == "random":  # random turns; the speed is held by the CA speed limits
            a[:] = self._turns(self._all)
        elif self.model == "random-aircraft":  # the same draws, flown within n_f, off the faces
            a[:] = self._turns(self._all)
            m = self.dyn.map
            _aircraft_rows(
                self.pos_m,
                self.vel_mps,
                a,
                self.cfg.n_f,
                m.half_width_m,
                m.h_min_m,
                m.h_max_m,
                self.cfg.face_margin_m,
                self.cfg.face_hysteresis_m,
                self.tau_s,
                self.side,
                self.climb,
            )
        elif self.model == "straight":
            a[:] = 0.0
        elif self.model == "weave":
            a[:] = 0.0
            a[:, 0] = self.cfg.weave_amplitude * np.sin(
                2.0 * np.pi * t_s / self.cfg.weave_period_s + self.phase
            )
        else:  # evasive: accelerate along the away-from-UCAV direction
            a[:] = self._evasive(slice(None), ucav_pos_m)
        return a

    def _evasive(self, rows: slice | np.ndarray, ucav_pos_m: np.ndarray) -> np.ndarray:
        """``evasive``'s action of ``rows``: full speed along the away-from-UCAV direction."""
        away = self.pos_m[rows] - ucav_pos_m[rows]
        dist = np.linalg.norm(away, axis=1, keepdims=True)
        away = np.divide(away, dist, out=np.zeros_like(away), where=dist > 0)
        a = self.command.to_action(self.cfg.evasive_gain * G_MPS2 * away, self.vel_mps[rows])
        # flying straight at the UCAV, "away" lies behind and has no turning part: break right
        head_on = (np.abs(a[:, 0]) + np.abs(a[:, 2]) < 1e-6) & (a[:, 1] < 0)
        a[head_on, 0] = 1.0
        a[:, 1] = 1.0
        return a

    def _mixture_action(self, t_s: np.ndarray, ucav_pos_m: np.ndarray) -> np.ndarray:
        """``mixture``: each row flies its drawn model (``kind``); the ``random`` rows draw
        their turns (each from its own generator)."""
        a = self._action
        a[:] = 0.0
        for j, model in enumerate(self.components):
            rows = np.flatnonzero(self.kind == j)
            if rows.size == 0 or model == "straight":
                continue
            if model == "random":
                a[rows] = self._turns(rows)
            elif model == "weave":
                a[rows, 0] = self.cfg.weave_amplitude * np.sin(
                    2.0 * np.pi * t_s[rows] / self.cfg.weave_period_s + self.phase[rows]
                )
            else:
                a[rows] = self._evasive(rows, ucav_pos_m)
        return a

    def step(self, t_s: np.ndarray, ucav_pos_m: np.ndarray) -> None:
        act = self.action(t_s, ucav_pos_m)
        self.dyn.step(self.command.to_enu(act, self.dyn.vel_mps))


@kernel
def _to_signed(a: np.ndarray) -> None:
    """Map uniform [0, 1) draws to [-1, 1) in place; the tangential column to 0 (the
    speed is held)."""
    for i in range(a.shape[0]):
        a[i, 0] = 2.0 * a[i, 0] - 1.0
        a[i, 1] = 0.0
        a[i, 2] = 2.0 * a[i, 2] - 1.0


@kernel
def escape_clearance(
    x: float,
    y: float,
    cos_p: float,
    sin_p: float,
    side: float,
    radius: float,
    half_width: float,
    lead: float = 0.0,
) -> float:
    """Least clearance [m] from the side faces (``|x|, |y| <= half_width``) of a level turn
    of ``radius`` to ``side`` (+1 right, -1 left) from ``(x, y)`` heading ``(cos_p,
    sin_p)``, flown after ``lead`` metres straight on (the levelling-off) until it heads
    at the map's centre (at most one full turn), the start included. Sampled every
    :data:`ARC_STEP_RAD` of turn."""
    best = min(half_width - abs(x), half_width - abs(y))
    x += lead * cos_p
    y += lead * sin_p
    cx = x + side * radius * sin_p  # the turn's centre: to the right of the heading is
    cy = y - side * radius * cos_p  # (sin_p, -cos_p)
    psi = math.atan2(sin_p, cos_p)
    cos_step = math.cos(ARC_STEP_RAD)
    for k in range(int(2.0 * math.pi / ARC_STEP_RAD) + 1):
        head = psi - side * k * ARC_STEP_RAD
        qx = cx - side * radius * math.sin(head)
        qy = cy + side * radius * math.cos(head)
        best = min(best, half_width - abs(qx), half_width - abs(qy))
        d = math.sqrt(qx * qx + qy * qy)
        if d < 1e-6 or -(qx * math.cos(head) + qy * math.sin(head)) >= cos_step * d:
            break
    return best


@kernel
def _level_off_run(speed: float, sin_t: float, cos_t: float, n_f: float) -> float:
    """Distance [m] flown while levelling off from flight path ``theta`` at the full normal
    command (at most ``v`` times the time it takes), before a level escape turn can start."""
    gamma = abs(math.atan2(sin_t, cos_t))
    return speed * speed * gamma / (G_MPS2 * (n_f - 1.0))


@kernel
def _floor_ceiling_near(
    h: float,
    speed: float,
    sin_t: float,
    cos_t: float,
    n_f: float,
    h_lo: float,
    h_hi: float,
    margin: float,
    tau: float,
) -> int:
    """Would a full pull-out after one more cycle of the worst normal command end within
    ``margin`` of the floor ``h_lo`` (1) or the ceiling ``h_hi`` (-1)? 0: neither."""
    if speed <= 0.0:
        return 0
    gamma = math.atan2(sin_t, cos_t)
    d_gamma = G_MPS2 * (n_f - cos_t) * tau / speed  # one cycle of the full normal command
    r_v = speed * speed / (G_MPS2 * (n_f - 1.0))  # pull-out radius (at least the real one)
    h_next = h + speed * tau * sin_t
    g_dn = gamma - d_gamma
    low = h_next - (r_v * (1.0 - math.cos(g_dn)) if g_dn < 0.0 else 0.0)
    g_up = gamma + d_gamma
    high = h_next + (r_v * (1.0 - math.cos(g_up)) if g_up > 0.0 else 0.0)
    if low < h_lo + margin:
        return 1
    if high > h_hi - margin:
        return -1
    return 0


@kernel
def _aircraft_rows(
    pos: np.ndarray,
    vel: np.ndarray,
    act: np.ndarray,
    n_f: float,
    half_width: float,
    h_lo: float,
    h_hi: float,
    margin: float,
    hyst: float,
    tau: float,
    side: np.ndarray,
    climb: np.ndarray,
) -> None:
    """Row kernel of ``random-aircraft`` (module docstring): ``act`` holds the random draws
    in [-1, 1) (lateral, 0, normal) and becomes the flown action; ``side`` is the escape
    turn held per row (0 none, +1 right, -1 left) and ``climb`` the vertical guard held
    (0 none, +1 away from the floor, -1 away from the ceiling), both updated in place."""
    ret = math.radians(RETURN_FLIGHT_PATH_DEG)
    lat_max = G_MPS2 * math.sqrt(n_f * n_f - 1.0)
    f_max = G_MPS2 * n_f
    for i in range(pos.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        sin_t, cos_t, sin_p, cos_p = frame_of(vx, vy, vz)
        nor_max = G_MPS2 * (n_f - cos_t)
        x, y, h = pos[i, 0], pos[i, 1], pos[i, 2]
        radius = speed * speed / lat_max
        c_on = margin + 2.0 * speed * tau
        lead = _level_off_run(speed, sin_t, cos_t, n_f)
        right = escape_clearance(x, y, cos_p, sin_p, 1.0, radius, half_width, lead)
        left = escape_clearance(x, y, cos_p, sin_p, -1.0, radius, half_width, lead)
        best = max(right, left)
        if side[i] == 0:
            if best < c_on:
                side[i] = 1 if right >= left else -1
        elif best >= c_on + hyst:
            side[i] = 0
        near = _floor_ceiling_near(h, speed, sin_t, cos_t, n_f, h_lo, h_hi, margin, tau)
        if near != 0:
            climb[i] = near
        elif climb[i] == 1 and h - h_lo >= margin + hyst:
            climb[i] = 0
        elif climb[i] == -1 and h_hi - h >= margin + hyst:
            climb[i] = 0
        guarded = climb[i] != 0 or side[i] != 0
        if guarded and speed > 0.0:  # level off (dead-beat), then climb or descend gently away
            gamma = math.atan2(sin_t, cos_t)
            want = climb[i] * ret
            a_nor = min(max((want - gamma) * speed / tau, -nor_max), nor_max)
        else:
            a_nor = act[i, 2] * nor_max
        if side[i] != 0 and speed > 0.0:  # the held turn, until heading at the centre
            s = float(side[i])
            err = math.atan2(-y, -x) - math.atan2(sin_p, cos_p)  # centre's bearing - heading
            turn = (-s * err) % (2.0 * math.pi)  # still to turn on this side
            if turn > 2.0 * math.pi - 2.0 * lat_max * tau / speed:
                turn -= 2.0 * math.pi  # just past it: come back
            if x == 0.0 and y == 0.0:
                turn = 0.0
            a_lat = min(max(s * turn * speed / tau, -lat_max), lat_max)
        else:
            a_lat = act[i, 0] * lat_max
        # perpendicular specific force (lateral, normal with gravity) within n_f g: a guard
        # keeps its normal part and gives the lateral what is left; a free draw is scaled
        f_nor = a_nor + G_MPS2 * cos_t
        f2 = a_lat * a_lat + f_nor * f_nor
        if f2 > f_max * f_max:
            if guarded:
                f_nor = min(max(f_nor, -f_max), f_max)
                room = math.sqrt(max(f_max * f_max - f_nor * f_nor, 0.0))
                a_lat = min(max(a_lat, -room), room)
            else:
                k = f_max / math.sqrt(f2)
                a_lat *= k
                f_nor *= k
            a_nor = f_nor - G_MPS2 * cos_t
        act[i, 0] = min(max(a_lat / lat_max, -1.0), 1.0)
        act[i, 1] = 0.0
        act[i, 2] = min(max(a_nor / nor_max, -1.0), 1.0)


@kernel
def _aircraft_starts(
    pos: np.ndarray,
    vel: np.ndarray,
    n_f: float,
    half_width: float,
    h_lo: float,
    h_hi: float,
    margin: float,
    hyst: float,
    tau: float,
) -> None:
    """``random-aircraft`` starts, in place: a start whose better escape turn is within the
    release clearance heads at the map's centre; one near the floor or ceiling starts
    level."""
    lat_max = G_MPS2 * math.sqrt(n_f * n_f - 1.0)
    for i in range(pos.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        sin_t, cos_t, sin_p, cos_p = frame_of(vx, vy, vz)
        x, y = pos[i, 0], pos[i, 1]
        changed = False
        if _floor_ceiling_near(pos[i, 2], speed, sin_t, cos_t, n_f, h_lo, h_hi, margin, tau) != 0:
            sin_t, cos_t = 0.0, 1.0
            changed = True
        radius = speed * speed / lat_max
        lead = _level_off_run(speed, sin_t, cos_t, n_f)
        best = max(
            escape_clearance(x, y, cos_p, sin_p, 1.0, radius, half_width, lead),
            escape_clearance(x, y, cos_p, sin_p, -1.0, radius, half_width, lead),
        )
        d = math.sqrt(x * x + y * y)
        if best < margin + 2.0 * speed * tau + hyst and d > 0.0:
            cos_p, sin_p = -x / d, -y / d
            changed = True
        if not changed:
            continue
        vel[i, 0] = speed * cos_t * cos_p
        vel[i, 1] = speed * cos_t * sin_p
        vel[i, 2] = speed * sin_t


@kernel
def escape_clearances(
    pos: np.ndarray, vel: np.ndarray, n_f: float, half_width: float, lag_s: float, out: np.ndarray
) -> None:
    """Batched :func:`escape_clearance` at load factor ``n_f``: ``out[i] = (right, left)``,
    the least side-face clearance [m] of each full-rate level escape turn of aircraft ``i``
    (levelling off first, and flying straight on for ``lag_s`` of response before the
    turn), e.g. for a guidance law that knows the map."""
    lat_max = G_MPS2 * math.sqrt(n_f * n_f - 1.0)
    for i in range(pos.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        sin_t, cos_t, sin_p, cos_p = frame_of(vx, vy, vz)
        radius = speed * speed / lat_max
        lead = _level_off_run(speed, sin_t, cos_t, n_f) + speed * lag_s
        out[i, 0] = escape_clearance(
            pos[i, 0], pos[i, 1], cos_p, sin_p, 1.0, radius, half_width, lead
        )
        out[i, 1] = escape_clearance(
            pos[i, 0], pos[i, 1], cos_p, sin_p, -1.0, radius, half_width, lead
        )
