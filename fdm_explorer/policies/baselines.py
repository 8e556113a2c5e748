"""Guidance baselines with the same action contract as a learned policy.

Every policy maps observations ``(n, 12)`` to actions ``(n, 3)`` in ``[-1, 1]^3`` (a
``(12,)`` observation gives a ``(3,)`` action) and offers stable-baselines3's ``predict``
signature, so evaluation treats SAC and the baselines alike. They read only the
observation and turn a desired acceleration into an action through the inverse of the
shared command layer; under ``terminate`` they aim at the target held inside the map and
turn away from a face they are too close to (:meth:`_Base.escape`). The policies
(``random``, ``uniform``, ``pursuit``, ``pn``, ``pursuit-speed``, ``pursuit-bound``) are
described in docs/results.md and, for ``pursuit-bound``, docs/f16-task.md."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from fdm_explorer.config import G_MPS2, AircraftProfile, Scenario
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.core.geometry import frame_angles
from fdm_explorer.sim.targets import escape_clearances

BASELINES = ("random", "uniform", "pursuit", "pn", "pursuit-speed", "pursuit-bound")
#: What ``compare-dynamics`` flies unless told otherwise: the paper's random reference and
#: the guidance laws (``uniform`` adds little beside ``random``).
COMPARE_POLICIES = ("random", "pursuit", "pn", "pursuit-speed", "pursuit-bound")


class Policy(Protocol):
    """What evaluation needs of a policy."""

    name: str

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``(n, 12)`` observations -> ``(n, 3)`` actions in [-1, 1]."""


class _Base:
    name = "base"

    def __init__(
        self, scenario: Scenario, profile: AircraftProfile, seed: int | None = None
    ) -> None:
        m = scenario.map
        self.scale_rel = np.array([m.width_m, m.width_m, m.height_m])
        self.v_max = profile.v_max_mps
        self.v_min = profile.v_min_mps
        self.tau_s = scenario.episode.cycle_s
        self.d_th = scenario.episode.capture_distance_m
        self.command = AccelerationCommand(profile.n_f, profile.n_g)
        self.rng = np.random.default_rng(seed)
        self.row_rngs: list[np.random.Generator] | None = None  # seed_rows
        self.h_min = m.h_min_m
        self.keep_inside = m.boundary == "terminate"
        self.box_lo = np.array([-m.half_width_m, -m.half_width_m, m.h_min_m])
        self.box_hi = np.array([m.half_width_m, m.half_width_m, m.h_max_m])
        self.max_margin = 0.4 * (self.box_hi - self.box_lo)
        self.turn_accel = G_MPS2 * (profile.n_f - 1.0)

    def seed_rows(self, gens: list[np.random.Generator]) -> None:
        """Give each row of the batch its own generator (an evaluation's episode streams,
        :mod:`fdm_explorer.sim.streams`): a random policy's draws for row ``j`` then come
        from ``gens[j]`` alone, so an episode's actions do not depend on the rows beside it.
        """
        self.row_rngs = list(gens)

    def draw(self, method: str, n: int) -> np.ndarray:
        """``n`` rows of 3 draws of the generator method ``method`` (``"standard_normal"``,
        ``"random"``): one per row from its own generator after :meth:`seed_rows`, else
        from the policy's one generator."""
        rows = self.row_rngs
        if rows is None:
            return getattr(self.rng, method)((n, 3))
        if len(rows) != n:
            raise ValueError(
                f"policy {self.name!r}: a batch of {n} observations, but "
                f"seed_rows gave {len(rows)} generators"
            )
        return np.array([getattr(g, method)(3) for g in rows])

    def decode(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(rel_m, own_pos_m, ucav_vel_mps, target_vel_mps)`` from observations ``(n, 12)``."""
        o = np.asarray(obs, dtype=float)
        rel = o[:, 0:3] * self.scale_rel
        own = (o[:, 6:9] - [0.5, 0.5, 0.0]) * self.scale_rel + [0.0, 0.0, self.h_min]
        vel = o[:, 9:12] * self.v_max
        tvel = o[:, 3:6] * self.v_max + vel
        return rel, own, vel, tvel

    def inside(self, own: np.ndarray, point_rel: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """``point_rel`` (relative to the UCAV at ``own``) held inside the map by the turn
        margin of the current speed (unchanged under the ``clip`` rule)."""
        if not self.keep_inside:
            return point_rel
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        margin = np.minimum(speed**2 / self.turn_accel + speed * self.tau_s, self.max_margin)
        aim = np.clip(own + point_rel, self.box_lo + margin, self.box_hi - margin) - own
        horiz = np.hypot(aim[:, 0], aim[:, 1])
        lim = self.max_elevation_tan * horiz
        aim[:, 2] = np.clip(aim[:, 2], -lim, lim)
        return aim

    max_elevation_tan = float(np.tan(np.radians(30.0)))
    escape_buffer_m = 300.0

    def escape(self, own: np.ndarray, vel: np.ndarray, accel: np.ndarray) -> np.ndarray:
        """Override ``accel`` where a face is too close to turn away from later.

        A face at distance ``s`` approached at angle ``alpha`` from its normal needs
        ``r (1 - sin alpha)`` to turn away with radius ``r = v^2 / (g (n_f - 1))``; when
        ``s`` is within that plus two cycles of travel and a buffer, the UCAV turns at
        full rate toward the middle of the map, perpendicular to its velocity.
        """
        if not self.keep_inside:
            return accel
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        v_hat = np.divide(vel, speed, out=np.zeros_like(vel), where=speed > 0)
        radius = speed[:, 0] ** 2 / self.turn_accel
        urgent = np.zeros(len(vel), dtype=bool)
        for axis in range(3):
            for sign, dist in (
                (1.0, self.box_hi[axis] - own[:, axis]),
                (-1.0, own[:, axis] - self.box_lo[axis]),
            ):
                cos_a = np.clip(sign * v_hat[:, axis], 0.0, 1.0)
                need = radius * (1.0 - np.sqrt(1.0 - cos_a**2))
                urgent |= (cos_a > 0.0) & (
                    dist < 1.5 * need + 2.0 * speed[:, 0] * self.tau_s + self.escape_buffer_m
                )
        if not urgent.any():
            return accel
        # turn toward the middle of the map (handles corners: one face's escape never
        # points at the next face), perpendicular to the velocity
        inward = 0.5 * (self.box_lo + self.box_hi) - own[urgent]
        vu = v_hat[urgent]
        away = inward - np.sum(inward * vu, axis=1, keepdims=True) * vu
        norm = np.linalg.norm(away, axis=1, keepdims=True)
        right = np.stack([vu[:, 1], -vu[:, 0], np.zeros(len(vu))], axis=1)
        away = np.where(norm > 1e-6, away / np.maximum(norm, 1e-12), right)
        out = accel.copy()
        out[urgent] = away * (10.0 * self.turn_accel)  # saturates: a full-rate turn
        return out

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        single = o.ndim == 1
        a = self._act(o.reshape(1, -1) if single else o)
        return a[0] if single else a

    def _act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def predict(
        self,
        obs: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """stable-baselines3 signature."""
        return self.act(obs).astype(np.float32), None

    # shared guidance pieces -------------------------------------------------

    def turn_toward(self, direction: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """Acceleration (n, 3) perpendicular to ``vel`` that turns it onto ``direction``
        within one cycle (dead-beat), before the overload limits."""
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        v_hat = np.divide(vel, speed, out=np.zeros_like(vel), where=speed > 0)
        d_norm = np.linalg.norm(direction, axis=1, keepdims=True)
        d_hat = np.divide(direction, d_norm, out=np.zeros_like(direction), where=d_norm > 0)
        cos = np.clip(np.sum(v_hat * d_hat, axis=1, keepdims=True), -1.0, 1.0)
        perp = d_hat - cos * v_hat
        p_norm = np.linalg.norm(perp, axis=1, keepdims=True)
        # target straight behind: any perpendicular will do; pick the horizontal right.
        # Keeping inside the map, any aim behind is turned to in the horizontal plane
        # (toward its side): a vertical loop would leave the 7.5 km altitude band.
        behind = (p_norm[:, 0] < 1e-9) & (cos[:, 0] < 0)
        if self.keep_inside:
            flat = (cos[:, 0] < 0) & ~behind
            if flat.any():
                right = np.stack(
                    [v_hat[flat, 1], -v_hat[flat, 0], np.zeros(int(flat.sum()))], axis=1
                )
                side = np.where(np.sum(right * d_hat[flat], axis=1, keepdims=True) < 0, -1.0, 1.0)
                perp[flat] = side * right
                p_norm[flat] = np.linalg.norm(perp[flat], axis=1, keepdims=True)
        if behind.any():
            perp[behind] = np.stack(
                [v_hat[behind, 1], -v_hat[behind, 0], np.zeros(int(behind.sum()))], axis=1
            )
            p_norm[behind] = np.linalg.norm(perp[behind], axis=1, keepdims=True)
        perp = np.divide(perp, p_norm, out=np.zeros_like(perp), where=p_norm > 1e-12)
        angle = np.arccos(cos)
        return perp * (speed * angle / self.tau_s)

    def full_thrust(self, accel: np.ndarray, vel: np.ndarray) -> np.ndarray:
        a = self.command.to_action(accel, vel, keep_turn_direction=self.keep_inside)
        a[:, 1] = 1.0
        return a


class RandomPolicy(_Base):
    """The authors' benchmark agent: a random direction at the full magnitude of the box."""

    name = "random"

    def _act(self, obs: np.ndarray) -> np.ndarray:
        _, _, vel, _ = self.decode(obs)
        # isotropic direction u of the physical acceleration (constraint frame); the ray
        # t u leaves the box |a_j| <= b_j at t = min_j b_j / |u_j|, i.e. at the action
        # (u_j / b_j) / max_k |u_k / b_k|
        u = self.draw("standard_normal", obs.shape[0])
        frac = u / self.command.bounds(vel)
        big = np.max(np.abs(frac), axis=1, keepdims=True)
        return frac / np.maximum(big, 1e-300)


class UniformPolicy(_Base):
    """Each action component uniform in [-1, 1] (not the paper's reference)."""

    name = "uniform"

    def _act(self, obs: np.ndarray) -> np.ndarray:
        return -1.0 + 2.0 * self.draw("random", obs.shape[0])  # uniform in [-1, 1)


class PursuitPolicy(_Base):
    name = "pursuit"

    def _act(self, obs: np.ndarray) -> np.ndarray:
        rel, own, vel, _ = self.decode(obs)
        accel = self.turn_toward(self.inside(own, rel, vel), vel)
        return self.full_thrust(self.escape(own, vel, accel), vel)


class ProportionalNavigation(_Base):
    name = "pn"
    gain = 4.0
    cone_cos = np.cos(np.radians(60.0))

    def _act(self, obs: np.ndarray) -> np.ndarray:
        rel, own, vel, tvel = self.decode(obs)
        rel = self.inside(own, rel, vel)
        v_rel = tvel - vel
        r2 = np.sum(rel * rel, axis=1, keepdims=True)
        r = np.sqrt(r2)
        los = np.divide(rel, r, out=np.zeros_like(rel), where=r > 0)
        omega = np.divide(np.cross(rel, v_rel), r2, out=np.zeros_like(rel), where=r2 > 0)
        closing = -np.sum(los * v_rel, axis=1, keepdims=True)
        accel = self.gain * np.maximum(closing, 0.0) * np.cross(omega, los)
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        look = np.sum(los * vel, axis=1) / np.maximum(speed[:, 0], 1e-9)
        outside = look < self.cone_cos
        if outside.any():
            accel[outside] = self.turn_toward(rel[outside], vel[outside])
        return self.full_thrust(self.escape(own, vel, accel), vel)


class PursuitSpeedPolicy(_Base):
    name = "pursuit-speed"
    hold_fraction = 0.3  # settle at 30 % of the capture distance
    speed_gain_per_s = 0.05  # extra speed [m/s] per metre beyond the hold distance
    max_lead_s = 10.0

    def _act(self, obs: np.ndarray) -> np.ndarray:
        rel, own, vel, tvel = self.decode(obs)
        d = np.linalg.norm(rel, axis=1, keepdims=True)
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        t_go = np.minimum(d / np.maximum(speed, 1.0), self.max_lead_s)
        accel = self.turn_toward(self.inside(own, rel + tvel * t_go, vel), vel)
        accel = self.escape(own, vel, accel)
        a = self.command.to_action(accel, vel, keep_turn_direction=self.keep_inside)
        t_speed = np.linalg.norm(tvel, axis=1)
        want = t_speed + self.speed_gain_per_s * (d[:, 0] - self.hold_fraction * self.d_th)
        want = np.clip(want, self.v_min, self.v_max)
        bound_tan = self.command.bounds(vel)[:, 1]
        a[:, 1] = np.clip((want - speed[:, 0]) / (bound_tan * self.tau_s), -1.0, 1.0)
        return a


class PursuitBoundPolicy(PursuitSpeedPolicy):
    """Lead pursuit with speed control that keeps inside the map (module docstring)."""

    name = "pursuit-bound"
    sustain_margin_g = 0.5  # the load factor it plans its turns at: n_f - this
    blend_start_m = 1400.0  # begin blending toward the escape turn at this clearance...
    blend_full_m = 900.0  # ...and fly it fully at this one (both + 2 cycles of travel)
    side_tie_m = 300.0  # turns clearing within this of each other: the pursuit's side
    vertical_margin_m = 700.0  # level off when a pull-out would end this close to h limits
    climb_away_deg = 5.0  # then climb (descend) away at this flight path
    cruise_speed_mps = 360.0  # speed held at most (the target's speed near a face)
    response_lag_s = 1.0  # straight flight before a turn bites (a profile's own lag first)

    def __init__(
        self, scenario: Scenario, profile: AircraftProfile, seed: int | None = None
    ) -> None:
        super().__init__(scenario, profile, seed)
        self.n_plan = max(1.05, profile.n_f - self.sustain_margin_g)
        self.half_width = scenario.map.half_width_m
        self.h_lo, self.h_hi = scenario.map.h_min_m, scenario.map.h_max_m
        self.plan_lat = G_MPS2 * np.sqrt(self.n_plan**2 - 1.0)
        # the airframe's response: the twin's fitted lag; a 6-DoF jet's roll-in (~1 s)
        envelope = profile.envelope
        self.lag_s = envelope.response_lag_s if envelope is not None else self.response_lag_s

    def _act(self, obs: np.ndarray) -> np.ndarray:
        rel, own, vel, tvel = self.decode(obs)
        n = obs.shape[0]
        d = np.linalg.norm(rel, axis=1, keepdims=True)
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        t_go = np.minimum(d / np.maximum(speed, 1.0), self.max_lead_s)
        accel = self.turn_toward(self.inside(own, rel + tvel * t_go, vel), vel)
        st, ct, sp, cp = frame_angles(vel)
        right = np.stack([sp, -cp, np.zeros(n)], axis=1)  # horizontal right of the heading
        # the escape turn: its clearance and side (+1 right); ties go the pursuit's way
        clear = np.empty((n, 2))
        escape_clearances(own, vel, self.n_plan, self.half_width, self.lag_s, clear)
        best = clear.max(axis=1)
        side = np.where(clear[:, 0] >= clear[:, 1], 1.0, -1.0)
        pursuit_side = np.where(np.sum(accel * right, axis=1) >= 0.0, 1.0, -1.0)
        side = np.where(np.abs(clear[:, 0] - clear[:, 1]) < self.side_tie_m, pursuit_side, side)
        travel = 2.0 * speed[:, 0] * self.tau_s
        w = np.clip(
            (self.blend_start_m + travel - best) / (self.blend_start_m - self.blend_full_m),
            0.0,
            1.0,
        )
        if not self.keep_inside:  # under clip a face costs nothing: pursuit-speed's law
            w[:] = 0.0
        # heading at the map's centre already: the escape is to fly on straight
        to_c = -own[:, :2]
        dist_c = np.linalg.norm(to_c, axis=1)
        head = np.stack([cp, sp], axis=1)
        at_centre = np.sum(head * to_c, axis=1) >= np.cos(np.radians(10.0)) * dist_c
        gamma = np.arctan2(st, ct)
        up = np.stack([-st * cp, -st * sp, ct], axis=1)  # the constraint frame's normal
        a_esc = (side * np.where(at_centre, 0.0, self.plan_lat))[:, None] * right + (
            np.clip(-gamma * speed[:, 0] / self.tau_s, -self.turn_accel, self.turn_accel)
        )[:, None] * up
        accel = (1.0 - w)[:, None] * accel + w[:, None] * a_esc
        a = self.command.to_action(accel, vel, keep_turn_direction=self.keep_inside)
        # floor and ceiling: level off, then climb or descend away
        climb = self._vertical(own[:, 2], speed[:, 0], st, ct)
        if climb.any() and self.keep_inside:
            k = climb != 0
            want = climb[k] * np.radians(self.climb_away_deg)
            a_nor = np.clip((want - gamma[k]) * speed[k, 0] / self.tau_s, -1e9, 1e9)
            a[k, 2] = np.clip(a_nor / self.command.bounds(vel[k])[:, 2], -1.0, 1.0)
        # speed: pursuit-speed's, at most the cruise speed, the target's near a face
        t_speed = np.linalg.norm(tvel, axis=1)
        cruise = self.cruise_speed_mps if self.keep_inside else self.v_max
        cap = (1.0 - w) * cruise + w * np.minimum(t_speed, cruise)
        want = t_speed + self.speed_gain_per_s * (d[:, 0] - self.hold_fraction * self.d_th)
        want = np.clip(np.minimum(want, cap), self.v_min, self.v_max)
        bound_tan = self.command.bounds(vel)[:, 1]
        a[:, 1] = np.clip((want - speed[:, 0]) / (bound_tan * self.tau_s), -1.0, 1.0)
        return a

    def _vertical(
        self, h: np.ndarray, speed: np.ndarray, st: np.ndarray, ct: np.ndarray
    ) -> np.ndarray:
        """+1 where a pull-out at the planning load factor (after one cycle) would end
        within ``vertical_margin_m`` of the floor, -1 of the ceiling, else 0."""
        gamma = np.arctan2(st, ct)
        r_v = speed**2 / (G_MPS2 * (self.n_plan - 1.0))
        h_next = h + speed * self.tau_s * st
        low = h_next - np.where(gamma < 0, r_v * (1.0 - np.cos(gamma)), 0.0)
        high = h_next + np.where(gamma > 0, r_v * (1.0 - np.cos(gamma)), 0.0)
        out = np.zeros(h.shape[0])
        out[high > self.h_hi - self.vertical_margin_m] = -1.0
        out[low < self.h_lo + self.vertical_margin_m] = 1.0
        return out


_POLICIES = {
    cls.name: cls
    for cls in (
        RandomPolicy,
        UniformPolicy,
        PursuitPolicy,
        ProportionalNavigation,
        PursuitSpeedPolicy,
        PursuitBoundPolicy,
    )
}


def make_baseline(
    name: str, scenario: Scenario, profile: AircraftProfile, seed: int | None = None
) -> _Base:
    """A baseline policy by name (see :data:`BASELINES`)."""
    try:
        cls = _POLICIES[name]
    except KeyError:
        raise ValueError(f"unknown policy {name!r} (available: {', '.join(BASELINES)})") from None
    return cls(scenario, profile, seed)
