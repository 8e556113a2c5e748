"""The native batched vector env as a stable-baselines3 ``VecEnv``.

SB3 steps a ``VecEnv`` of its own making (``DummyVecEnv`` of N copies, ``SubprocVecEnv``);
:class:`SB3VecEnv` hands it the project's :class:`~fdm_explorer.envs.vector.ExplorerVectorEnv`
instead, so one numba kernel call advances all N training episodes. It follows SB3's
conventions: ``reset()`` returns the observations only, ``step`` returns ``done =
terminated | truncated`` and a list of per-env ``info`` dicts, and an ending episode's
info carries ``terminal_observation``, ``TimeLimit.truncated`` (so the time limit is
bootstrapped, not treated as a terminal state) and Monitor's ``episode`` record
(``r``, ``l``, ``t``) beside the project's ``episode_metrics``.

``SB3VecEnv.make(n, workers=k)`` with ``k`` > 1 steps the n envs in ``k`` processes
(:class:`~fdm_explorer.envs.parallel.ParallelVectorEnv`, same interface): worth it for JSBSim.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from fdm_explorer.envs.parallel import ParallelVectorEnv
from fdm_explorer.envs.vector import ExplorerVectorEnv


class SB3VecEnv(VecEnv):
    """``ExplorerVectorEnv`` (same-step autoreset) behind SB3's ``VecEnv`` API.

    ``seed(s)`` (what ``SAC(..., seed=s)`` calls) seeds the next ``reset()`` of the whole
    batch. ``get_attr``/``env_method`` reach the one underlying vector env.
    """

    def __init__(self, env: ExplorerVectorEnv | ParallelVectorEnv) -> None:
        if env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs autoreset_mode SAME_STEP, got {env.autoreset_mode}")
        self.env = env
        self._actions: np.ndarray | None = None
        #: Called by :meth:`step` between handing the actions to the worker processes and
        #: waiting for their results (overlapped collection: SAC's pending updates); None:
        #: nothing. Only a :class:`ParallelVectorEnv` steps meanwhile.
        self.between_steps: Any = None
        self._t0 = time.time()
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    @classmethod
    def make(
        cls, num_envs: int, workers: int = 1, processes: bool = False, **env_kwargs: Any
    ) -> SB3VecEnv:
        """Build the vector env with ``ExplorerVectorEnv``'s keyword arguments, in this
        process (``workers`` 1, ``processes`` False) or split over ``workers`` processes
        (``processes``: one worker process even for ``workers`` 1, so that this process
        can work while it steps, :attr:`between_steps`)."""
        if workers == 1 and not processes:
            return cls(ExplorerVectorEnv(num_envs=num_envs, **env_kwargs))
        return cls(ParallelVectorEnv(num_envs, workers=workers, **env_kwargs))

    def rng_state(self) -> Any:
        """The sub-environments' random-generator states, one each, in order (the same
        layout in this process and over workers)."""
        return self.env.get_rng_state()

    def set_rng_state(self, state: Any) -> None:
        """Restore :meth:`rng_state`; one-line ``ValueError`` if it is of another layout.
        The next ``reset()`` draws from it: a seed still pending (what SB3's ``load`` sets,
        the run's seed) is dropped, or a resumed run would fly that seed's episodes."""
        self.env.set_rng_state(state)
        self._reset_seeds()  # the restored state, not a pending seed, draws next

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, info = self.env.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"distance_m": float(d)} for d in info["distance_m"]]
        return obs

    def step(self, actions: np.ndarray) -> VecEnvStepReturn:
        """SB3's step (``step_async``, ``step_wait``) with :attr:`between_steps` run while
        the workers fly the actions."""
        self.step_async(actions)
        if self.between_steps is not None:
            self.between_steps()
        return self.step_wait()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        if isinstance(self.env, ParallelVectorEnv):
            self.env.step_send(self._actions)  # the workers start flying now

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("SB3VecEnv.step_wait called without step_async")
        if isinstance(self.env, ParallelVectorEnv):
            obs, reward, terminated, truncated, infos = self.env.step_recv()
        else:
            obs, reward, terminated, truncated, infos = self.env.step(self._actions)
        self._actions = None
        done = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            elapsed = round(time.time() - self._t0, 6)
            for i in np.flatnonzero(done):
                m = infos["episode_metrics"][i]
                out[i] = {
                    "terminal_observation": infos["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "episode": {"r": m["episode_return"], "l": m["steps"], "t": elapsed},
                    "episode_metrics": m,
                }
        return obs, reward.astype(np.float32), done, out

    def close(self) -> None:
        self.env.close()

    def _count(self, indices: VecEnvIndices) -> int:
        if indices is None:
            return self.num_envs
        if isinstance(indices, int):
            return 1
        return len(list(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * self._count(indices)
        return [getattr(self.env, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs
