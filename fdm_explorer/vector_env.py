"""``gymnasium.make_vec("fdm_explorer/Explorer-v0", num_envs=N)``: N episodes as one batch.

A native :class:`gymnasium.vector.VectorEnv` over the batched core (:class:`TrackingSim`),
not N copies of the single env: one numba kernel call advances every episode. Same
spaces, reward, info keys and keyword arguments as :class:`~fdm_explorer.env.ExplorerEnv`.

Autoreset is ``SAME_STEP``: a sub-environment whose episode ends is reset within the
same ``step``; the returned observation is the new episode's first one, the last
observation of the finished episode is in ``infos["final_obs"]`` and its metrics in
``infos["episode_metrics"]`` (object arrays, valid where ``infos["_final_obs"]`` /
``infos["_episode_metrics"]`` is True).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fdm_explorer.config import DYNAMICS, Scenario, load_aircraft
from fdm_explorer.env import DEFAULT_AIRCRAFT, build_scenario
from fdm_explorer.sim import TrackingSim
from fdm_explorer.task import OBS_SIZE


class ExplorerVectorEnv(VectorEnv):
    """``num_envs`` Explorer episodes stepped together (see :class:`ExplorerEnv` for the task)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, dynamics: str = "kinematic", level: int | None = None,
                 target: str | None = None, tau: float | None = None,
                 aircraft: str | None = None, scenario: str | Path | Scenario = "explorer",
                 boundary: str | None = None, render_mode: str | None = None) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"unknown dynamics {dynamics!r} (available: {', '.join(DYNAMICS)})")
        if num_envs < 1:
            raise ValueError(f"num_envs = {num_envs}: need at least 1")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported")
        self.scenario = build_scenario(scenario, level=level, tau=tau, target=target,
                                       boundary=boundary, dynamics=dynamics)
        self.profile = load_aircraft(aircraft or DEFAULT_AIRCRAFT[dynamics]
                                     or self.scenario.aircraft)
        self.num_envs = num_envs
        self.sim = TrackingSim(self.scenario, self.profile, dynamics, num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.single_observation_space = spaces.Box(self.sim.task.obs_low, self.sim.task.obs_high,
                                                   shape=(OBS_SIZE,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.render_mode = None
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs = self.sim.reset(self._rng)
        return obs, {"distance_m": self.sim.task.observe(
            self.sim.ucav.pos_m, self.sim.ucav.vel_mps, self.sim.target.pos_m,
            self.sim.target.vel_mps)[2].copy()}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        res = self.sim.step(actions)
        infos: dict[str, Any] = {"distance_m": res.distance_m, "nz": self.sim.ucav.nz.copy(),
                                 "ny": self.sim.ucav.ny.copy()}
        obs = res.obs
        if res.episode_metrics:
            done = res.terminated | res.truncated
            final_obs = np.empty(self.num_envs, dtype=object)
            metrics = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i].copy()
                metrics[i] = res.episode_metrics[int(i)]
            infos.update({"final_obs": final_obs, "_final_obs": done.copy(),
                          "episode_metrics": metrics, "_episode_metrics": done.copy()})
            obs[done] = self.sim.reset(mask=done)[done]
        return obs, res.reward, res.terminated, res.truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        close = getattr(self.sim.ucav, "close", None)
        if close is not None:
            close()
