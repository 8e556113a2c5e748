"""One tracking simulation of ``n`` concurrent episodes: dynamics + target + task.

This is the engine under the Gymnasium environment (``n = 1``) and the batched
evaluation (``n`` = many episodes at once, kinematic back end). Data flows one way:
action -> command layer -> UCAV dynamics; target behaviour -> target dynamics; both
states -> observation, reward, termination, metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fdm_explorer._jit import kernel
from fdm_explorer.command import AccelerationCommand, validate_action
from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.dynamics import TERMINATION_WORDS, Dynamics, Status, make_dynamics
from fdm_explorer.metrics import EpisodeStats
from fdm_explorer.targets import Target
from fdm_explorer.task import TrackingTask


@dataclass
class StepResult:
    """What one batched step returns; arrays have a leading axis ``n``."""

    obs: np.ndarray          # (n, 12) float32
    reward: np.ndarray       # (n,)
    terminated: np.ndarray   # (n,) bool
    truncated: np.ndarray    # (n,) bool
    distance_m: np.ndarray   # (n,)
    accel_cmd_enu: np.ndarray  # (n, 3) commanded acceleration [m/s^2]
    episode_metrics: dict[int, dict[str, Any]]  # finished episode index -> metrics


class TrackingSim:
    """``n`` UCAV-target episodes advanced together by :meth:`step`."""

    def __init__(self, scenario: Scenario, profile: AircraftProfile, dynamics: str, n: int,
                 *, dynamics_obj: Dynamics | None = None) -> None:
        self.scenario = scenario
        self.profile = profile
        self.dynamics_name = dynamics
        self.n = n
        ep = scenario.episode
        self.tau_s = ep.cycle_s
        self.max_steps = ep.max_steps
        self.ucav = dynamics_obj or make_dynamics(dynamics, n, scenario, profile)
        self.command = AccelerationCommand(profile.n_f, profile.n_g)
        self.target = Target(scenario.target, n, self.tau_s, scenario.map)
        self.task = TrackingTask(scenario.map, v_max_mps=profile.v_max_mps,
                                 target_speed_mps=self.target.speed_mps,
                                 capture_distance_m=ep.capture_distance_m,
                                 tau_s=self.tau_s, n=n)
        self.stats = EpisodeStats(n, ep.capture_distance_m, self.tau_s, ep.success_hold_ratio)
        self.check_map = not (scenario.map.boundary == "clip" and self.ucav.can_clip)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.rng = np.random.default_rng()

    # ---------------------------------------------------------------- reset

    def initial_states(self, rng: np.random.Generator, k: int,
                       speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
        """``k`` random positions in the map (off the faces by the spawn margin) and
        velocities of ``speed_mps`` with random heading and flight path within the limit."""
        m = self.scenario.map
        mg = m.spawn_margin_m
        pos = np.empty((k, 3))
        pos[:, :2] = rng.uniform(-m.half_width_m + mg, m.half_width_m - mg, size=(k, 2))
        pos[:, 2] = rng.uniform(m.h_min_m + mg, m.h_max_m - mg, size=k)
        heading = rng.uniform(-np.pi, np.pi, size=k)
        gmax = np.radians(self.scenario.episode.initial_flight_path_max_deg)
        gamma = rng.uniform(-gmax, gmax, size=k)
        vel = speed_mps * np.stack([np.cos(gamma) * np.cos(heading),
                                    np.cos(gamma) * np.sin(heading), np.sin(gamma)], axis=1)
        return pos, vel

    def reset(self, rng: np.random.Generator | None = None, mask: np.ndarray | None = None,
              *, ucav_state: tuple[np.ndarray, np.ndarray] | None = None,
              target_state: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Start new episodes for ``mask`` (all when None); returns the ``(n, 12)`` observation.

        ``ucav_state`` / ``target_state`` = ``(pos_m, vel_mps)`` for the reset episodes
        replace the random draw (used to fly the same initial states through both back ends).
        """
        if rng is not None:
            self.rng = rng
        k = self.n if mask is None else int(np.count_nonzero(mask))
        u_pos, u_vel = ucav_state or self.initial_states(self.rng, k,
                                                         self.profile.start_speed_mps)
        t_pos, t_vel = target_state or self.initial_states(self.rng, k, self.target.speed_mps)
        self.ucav.reset(u_pos, u_vel, mask)
        self.target.reset(t_pos, t_vel, self.rng, mask)
        self.stats.reset(mask)
        idx = slice(None) if mask is None else mask
        self.step_count[idx] = 0
        obs, _, _, _ = self._observe()
        return obs.copy()

    def _observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.task.observe(self.ucav.pos_m, self.ucav.vel_mps, self.target.pos_m,
                                 self.target.vel_mps)

    # ---------------------------------------------------------------- step

    def step(self, action: np.ndarray) -> StepResult:
        """Advance all ``n`` episodes one cycle. ``action`` is ``(n, 3)`` (or ``(3,)`` if n = 1).

        Raises ``ValueError`` for a non-finite or mis-shaped action (nothing is advanced).
        """
        act = validate_action(action, self.n)
        a_cmd = self.command.to_enu(act, self.ucav.vel_mps)
        self.target.step(self.step_count * self.tau_s, self.ucav.pos_m, self.rng)
        self.ucav.step(a_cmd)
        status = self.ucav.status
        if self.check_map:
            self._flag_out_of_map(status)
        obs, rel, dist, reward = self._observe()
        # BHA: the command against the line of sight after the move (authors' code)
        self.stats.update(reward, dist, a_cmd, rel, act, self.ucav.nz, self.ucav.ny,
                          self.task.on_face)
        terminated = np.empty(self.n, dtype=bool)
        truncated = np.empty(self.n, dtype=bool)
        finished: dict[int, dict[str, Any]] = {}
        if advance_rows(self.step_count, status, self.max_steps, terminated, truncated):
            for i in np.flatnonzero(terminated | truncated):
                word = TERMINATION_WORDS.get(Status(status[i]), "time_limit")
                finished[int(i)] = self.stats.episode(int(i), word)
        return StepResult(obs.copy(), reward.copy(), terminated, truncated, dist.copy(), a_cmd,
                          finished)

    def _flag_out_of_map(self, status: np.ndarray) -> None:
        m = self.scenario.map
        p = self.ucav.pos_m
        outside = ((np.abs(p[:, 0]) > m.half_width_m) | (np.abs(p[:, 1]) > m.half_width_m)
                   | (p[:, 2] < m.h_min_m) | (p[:, 2] > m.h_max_m))
        status[outside & (status == Status.OK)] = Status.OUT_OF_BOUNDS


@kernel
def advance_rows(step_count: np.ndarray, status: np.ndarray, max_steps: int,
                 terminated: np.ndarray, truncated: np.ndarray) -> bool:
    """Count the step; set terminated (status not OK) / truncated (time limit). Any done?"""
    any_done = False
    for i in range(step_count.shape[0]):
        step_count[i] += 1
        terminated[i] = status[i] != 0
        truncated[i] = (step_count[i] >= max_steps) and not terminated[i]
        any_done = any_done or terminated[i] or truncated[i]
    return any_done
