"""``gymnasium.make_vec("fdm_explorer/Explorer-v0", num_envs=N)``: N episodes as one batch.

A native :class:`gymnasium.vector.VectorEnv` over the batched core (:class:`TrackingSim`),
not N copies of the single env: one numba kernel call advances every episode (one
FGFDMExec per sub-environment for ``dynamics="jsbsim"``). Same spaces, reward and keyword
arguments as :class:`~fdm_explorer.envs.explorer.ExplorerEnv`, plus ``autoreset_mode``
(``SAME_STEP`` by default, ``NEXT_STEP``, ``DISABLED``) and ``fast_reset`` (JSBSim: resets
from cached trims, default False). ``reset(seed=s)`` seeds sub-environment ``j`` with
``s + j``; ``options`` take ``reset_mask`` and ``(n, 3)`` start states. The modes, info
keys and reset options are in docs/environment.md."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fdm_explorer.config import DEFAULT_AIRCRAFT, DYNAMICS, Scenario, build_scenario, load_aircraft
from fdm_explorer.dynamics.base import ResetNeeded
from fdm_explorer.sim.engine import STATE_OPTIONS, TrackingSim, check_option_keys
from fdm_explorer.sim.streams import check_row_states, check_seed, gym_generators

#: Most sub-environments per back end: ~1.3 kB each for the point mass (1.3 GB), one
#: ~0.5 MB FGFDMExec each for JSBSim (5 GB, and ~600 agent steps/s shared among them).
MAX_NUM_ENVS = {"kinematic": 1_000_000, "jsbsim": 10_000}

#: ``reset(options=...)`` keys of the vector env.
VECTOR_RESET_OPTIONS = ("reset_mask", *STATE_OPTIONS)


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    """``mode`` as an :class:`AutoresetMode` (the enum or its value); one-line error else."""
    if isinstance(mode, AutoresetMode):
        return mode
    try:
        return AutoresetMode(mode)
    except ValueError:
        allowed = ", ".join(f"AutoresetMode.{m.name} ({m.value!r})" for m in AutoresetMode)
        raise ValueError(f"autoreset_mode {mode!r} is not supported (allowed: {allowed})") from None


def check_env_seed(seed: Any, n: int) -> int | list[int]:
    """A vector env's ``reset(seed=...)``: a non-negative int (sub-environment ``j`` gets
    ``seed + j``, as Gymnasium's vector envs do) or a list of ``n`` of them."""
    if isinstance(seed, (list, tuple)):
        if len(seed) != n:
            raise ValueError(f"reset seed: a list of {len(seed)} seeds for {n} sub-environments")
        return [check_seed(s, "reset seed") for s in seed]  # type: ignore[misc]
    return check_seed(seed, "reset seed")  # type: ignore[return-value]


class ExplorerVectorEnv(VectorEnv):
    """``num_envs`` Explorer episodes stepped together (see :class:`ExplorerEnv` for the task
    and the module docstring for autoreset modes, info keys and reset options)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        dynamics: str = "kinematic",
        level: int | None = None,
        target: str | None = None,
        tau: float | None = None,
        aircraft: str | None = None,
        scenario: str | Path | Scenario = "explorer",
        boundary: str | None = None,
        render_mode: str | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.SAME_STEP,
        fast_reset: bool = False,
    ) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"unknown dynamics {dynamics!r} (available: {', '.join(DYNAMICS)})")
        limit = MAX_NUM_ENVS[dynamics]
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or not 1 <= num_envs <= limit
        ):
            raise ValueError(
                f"num_envs = {num_envs!r} must be an integer in [1, {limit:,}] "
                f"for dynamics {dynamics!r}"
            )
        num_envs = int(num_envs)
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.scenario = build_scenario(
            scenario, level=level, tau=tau, target=target, boundary=boundary, dynamics=dynamics
        )
        self.profile = load_aircraft(
            aircraft or DEFAULT_AIRCRAFT[dynamics] or self.scenario.aircraft
        )
        self.num_envs = num_envs
        self.sim = TrackingSim(self.scenario, self.profile, dynamics, num_envs)
        if fast_reset and hasattr(self.sim.ucav, "fast_reset"):
            # JSBSim: resets trimmed from cached cell trims (dynamics/jsbsim_trim.py), the
            # full trim's episodes within docs/jsbsim.md's tolerance; the point mass has
            # no trim, and nothing to change
            self.sim.ucav.fast_reset = True
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.single_observation_space = spaces.Box(
            self.sim.task.obs_low,
            self.sim.task.obs_high,
            shape=(self.sim.task.obs_size,),
            dtype=np.float32,
        )
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.render_mode = None
        self._ended = np.zeros(num_envs, dtype=bool)  # DISABLED: ended, not yet reset
        self._autoreset = np.zeros(num_envs, dtype=bool)  # NEXT_STEP: reset at next step

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start new episodes (all, or ``options["reset_mask"]``); see the module docstring."""
        opts = check_option_keys(options, VECTOR_RESET_OPTIONS)
        mask = self._check_reset_mask(opts.pop("reset_mask")) if "reset_mask" in opts else None
        mask, ucav, tgt = self.sim.check_reset(mask, **opts)
        rows = range(self.num_envs) if mask is None else np.flatnonzero(mask).tolist()
        gens = None if seed is None else gym_generators(check_env_seed(seed, self.num_envs), rows)
        obs = self.sim.reset(gens, mask, ucav_state=ucav, target_state=tgt)
        sel = slice(None) if mask is None else mask
        self._ended[sel] = False
        self._autoreset[sel] = False
        return obs, {"distance_m": self._distance_m()}

    def get_rng_state(self) -> list[Any]:
        """Each sub-environment's random-generator state (None before its first reset), for
        checkpoints: the next episodes of a restored env are the ones this env would fly."""
        return [None if g is None else g.bit_generator.state for g in self.sim.rngs]

    def set_rng_state(self, states: list[Any]) -> None:
        """Restore :meth:`get_rng_state`; one-line ``ValueError`` for another layout."""
        check_row_states(states, self.num_envs)
        gens: list[np.random.Generator | None] = []
        for st in states:
            if st is None:
                gens.append(None)
                continue
            g = np.random.default_rng()
            g.bit_generator.state = st
            gens.append(g)
        self.sim.rngs[:] = gens
        self.sim.target.rngs[:] = gens

    def _check_reset_mask(self, mask: Any) -> np.ndarray:
        """Gymnasium's ``reset_mask`` rules, as one-line ``ValueError``s."""
        n = self.num_envs
        if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            got = (
                f"dtype {mask.dtype} and shape {mask.shape}"
                if isinstance(mask, np.ndarray)
                else type(mask).__name__
            )
            raise ValueError(
                f"reset option 'reset_mask' must be a numpy bool array of shape ({n},), got {got}"
            )
        if not mask.any():
            raise ValueError(f"reset option 'reset_mask' = {mask} must have at least one True")
        return mask

    def _distance_m(self) -> np.ndarray:
        """UCAV-target distance (n,) [m] of the current states, as a step reports it."""
        s = self.sim
        return s.task.observe(s.ucav.pos_m, s.ucav.vel_mps, s.target.pos_m, s.target.vel_mps)[
            2
        ].copy()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every sub-environment one cycle (``actions`` (n, 3)); autoreset as the
        mode says. Raises ``ValueError`` for a bad action (nothing advances) and
        ``ResetNeeded`` before ``reset()`` (DISABLED: while an ended one is not reset)."""
        self._check_can_step()
        res = self.sim.step(actions)
        obs, reward, terminated, truncated = res.obs, res.reward, res.terminated, res.truncated
        restart = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if restart is not None and restart.any():
            # the episodes that ended at the last step start now (their step was discarded)
            obs[restart] = self.sim.reset(mask=restart)[restart]
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
            self._autoreset[restart] = False
            res.distance_m[restart] = self._distance_m()[restart]
        infos: dict[str, Any] = {
            "distance_m": res.distance_m,
            "nz": self.sim.ucav.nz.copy(),
            "ny": self.sim.ucav.ny.copy(),
        }
        done = terminated | truncated
        if done.any():
            metrics = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                metrics[i] = res.episode_metrics[int(i)]
            infos.update({"episode_metrics": metrics, "_episode_metrics": done.copy()})
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = np.empty(self.num_envs, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = obs[i].copy()
                infos.update({"final_obs": final_obs, "_final_obs": done.copy()})
                obs[done] = self.sim.reset(mask=done)[done]
            elif self.autoreset_mode == AutoresetMode.NEXT_STEP:
                self._autoreset |= done
            else:
                self._ended |= done
        return obs, reward, terminated, truncated, infos

    def _check_can_step(self) -> None:
        if not self.sim.started.all():
            rows = np.flatnonzero(~self.sim.started).tolist()
            raise ResetNeeded(
                f"ExplorerVectorEnv.step: sub-environments {rows} were never "
                "reset: call reset() first"
            )
        if self._ended.any():
            rows = np.flatnonzero(self._ended).tolist()
            raise ResetNeeded(
                f"ExplorerVectorEnv.step: sub-environments {rows} have ended "
                "their episodes (autoreset_mode DISABLED): call "
                "reset(options={'reset_mask': mask}) for them first"
            )

    def close_extras(self, **kwargs: Any) -> None:
        close = getattr(self.sim.ucav, "close", None)
        if close is not None:
            close()
