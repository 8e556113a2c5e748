"""Target motion (SPEC §6): a point mass flown by a simple behaviour, in both back ends.

Each model chooses an action in ``[-1, 1]^3`` every cycle, turned into an acceleration
by the same command layer as the UCAV's (with the target's own overloads) and
integrated by the same CA model. The target always obeys the ``clip`` map rule (it is
the UCAV whose leaving the map may end an episode): at a face its outward velocity is
removed, so it slides along the face or turns off it.

Every model holds its speed (``speed_mps``; ``evasive_speed_mps`` for the evader): the
CA model's speed clamp and floor both sit at that speed. Only on the cycle it meets a map
face can a target fly slower (the outward part of its velocity is removed there); the next
cycle restores the speed along its track.

- ``random``: the paper's target: a random turn each cycle, lateral and normal command
  fractions drawn uniformly from ``[-1, 1)``, at constant speed.
- ``straight``: zero action: constant velocity at ``speed_mps``.
- ``weave``: periodic turns, lateral command ``amplitude * sin(2 pi t / period + phase)``
  with a random phase; constant speed.
- ``evasive``: turns away from the UCAV at full speed ``evasive_speed_mps`` (slower
  than the UCAV, or it could never be caught).
"""

from __future__ import annotations

import numpy as np

from fdm_explorer._jit import kernel
from fdm_explorer.command import AccelerationCommand
from fdm_explorer.config import G_MPS2, MapConfig, TargetConfig
from fdm_explorer.dynamics.kinematic import KinematicDynamics


class Target:
    """A batch of ``n`` targets of one model."""

    def __init__(self, cfg: TargetConfig, n: int, tau_s: float, map_cfg: MapConfig) -> None:
        self.cfg = cfg
        self.model = cfg.model
        self.n = n
        self.tau_s = tau_s
        self.speed_mps = cfg.evasive_speed_mps if cfg.model == "evasive" else cfg.speed_mps
        self.dyn = KinematicDynamics(n, tau_s, v_max_mps=self.speed_mps,
                                     v_min_mps=self.speed_mps,
                                     map_cfg=map_cfg, clip=True)
        self.command = AccelerationCommand(cfg.n_f, cfg.n_g)
        self.phase = np.zeros(n)
        self._action = np.zeros((n, 3))

    @property
    def pos_m(self) -> np.ndarray:
        return self.dyn.pos_m

    @property
    def vel_mps(self) -> np.ndarray:
        return self.dyn.vel_mps

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray, rng: np.random.Generator,
              mask: np.ndarray | None = None) -> None:
        self.dyn.reset(pos_m, vel_mps, mask)
        k = self.n if mask is None else int(np.count_nonzero(mask))
        phase = rng.uniform(0.0, 2.0 * np.pi, size=k)
        if mask is None:
            self.phase[:] = phase
        else:
            self.phase[mask] = phase

    def action(self, t_s: np.ndarray, ucav_pos_m: np.ndarray,
               rng: np.random.Generator) -> np.ndarray:
        """The target's action ``(n, 3)`` at times ``t_s`` (n,) given the UCAV positions."""
        a = self._action
        if self.model == "random":  # random turns; the speed is held by the CA speed limits
            rng.random(out=a)
            _to_signed(a)
        elif self.model == "straight":
            a[:] = 0.0
        elif self.model == "weave":
            a[:] = 0.0
            a[:, 0] = self.cfg.weave_amplitude * np.sin(
                2.0 * np.pi * t_s / self.cfg.weave_period_s + self.phase)
        else:  # evasive: accelerate along the away-from-UCAV direction
            away = self.pos_m - ucav_pos_m
            dist = np.linalg.norm(away, axis=1, keepdims=True)
            away = np.divide(away, dist, out=np.zeros_like(away), where=dist > 0)
            a[:] = self.command.to_action(self.cfg.evasive_gain * G_MPS2 * away, self.vel_mps)
            # flying straight at the UCAV, "away" lies behind and has no turning part: break right
            head_on = (np.abs(a[:, 0]) + np.abs(a[:, 2]) < 1e-6) & (a[:, 1] < 0)
            a[head_on, 0] = 1.0
            a[:, 1] = 1.0
        return a

    def step(self, t_s: np.ndarray, ucav_pos_m: np.ndarray, rng: np.random.Generator) -> None:
        act = self.action(t_s, ucav_pos_m, rng)
        self.dyn.step(self.command.to_enu(act, self.dyn.vel_mps))


@kernel
def _to_signed(a: np.ndarray) -> None:
    """Map uniform [0, 1) draws to [-1, 1) in place; the tangential column to 0 (the
    speed is held)."""
    for i in range(a.shape[0]):
        a[i, 0] = 2.0 * a[i, 0] - 1.0
        a[i, 1] = 0.0
        a[i, 2] = 2.0 * a[i, 2] - 1.0
