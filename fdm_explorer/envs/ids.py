"""The registered task ids: one per task, each giving the observation its agents expect.

- ``fdm_explorer/Explorer-v0``: the paper's task (``explorer``), 12 observations, kinematic
  by default, every argument of :class:`~fdm_explorer.envs.explorer.ExplorerEnv`;
- ``fdm_explorer/ExplorerF16-v0``: the F-16 task (``explorer-f16``) on JSBSim, 19
  observations (``aircraft``);
- ``fdm_explorer/ExplorerF16Twin-v0``: the same task on the kinematic twin ``f16-twin``.

The F-16 ids fix the back end and the observation: a ``dynamics`` or scenario that
contradicts them is refused in one line naming the id that fits (:func:`check_task`).
:func:`env_id_for` names the id an agent of a back end and observation layout flies on."""

from __future__ import annotations

from typing import Any

from fdm_explorer import ENV_ID, F16_ID, F16_TWIN_ID
from fdm_explorer.envs.explorer import ExplorerEnv
from fdm_explorer.envs.vector import ExplorerVectorEnv

#: id -> (dynamics, scenario) it makes by default.
TASK_DEFAULTS = {
    ENV_ID: ("kinematic", "explorer"),
    F16_ID: ("jsbsim", "explorer-f16"),
    F16_TWIN_ID: ("kinematic", "explorer-f16"),
}
#: The ids that fix their back end and observation (the others take any).
FIXED_IDS = (F16_ID, F16_TWIN_ID)


def env_id_for(dynamics: str, observation: str) -> str:
    """The registered id of the task on ``dynamics`` with the ``observation`` layout
    (``"paper"``: 12 values, ``"aircraft"``: 19)."""
    if observation == "aircraft":
        return F16_ID if dynamics == "jsbsim" else F16_TWIN_ID
    return ENV_ID


def check_task(env_id: str, dynamics: str, observation: str) -> None:
    """One-line ``ValueError`` when ``dynamics`` or the scenario's observation layout
    contradicts the fixed id ``env_id``, naming the id that fits them."""
    if env_id not in FIXED_IDS:
        return
    want_dyn = TASK_DEFAULTS[env_id][0]
    if dynamics != want_dyn:
        raise ValueError(
            f"{env_id} flies dynamics={want_dyn!r}: dynamics={dynamics!r} "
            f"contradicts it (use {env_id_for(dynamics, observation)})"
        )
    if observation != "aircraft":
        raise ValueError(
            f"{env_id} gives the 19-value 'aircraft' observation: a scenario "
            f"of task.observation = {observation!r} contradicts it (use "
            f"{ENV_ID} with that scenario)"
        )


def _task_kwargs(env_id: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    dynamics, scenario = TASK_DEFAULTS[env_id]
    out = {"dynamics": dynamics, "scenario": scenario, **kwargs}
    if out["dynamics"] != dynamics:  # before building anything (JSBSim is slow to load)
        check_task(env_id, out["dynamics"], "aircraft")
    return out


class ExplorerF16Env(ExplorerEnv):
    """``fdm_explorer/ExplorerF16-v0``: the F-16 task (``explorer-f16``) on JSBSim."""

    env_id = F16_ID

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**_task_kwargs(self.env_id, kwargs))
        check_task(self.env_id, self.sim.dynamics_name, self.scenario.task.observation)


class ExplorerF16TwinEnv(ExplorerF16Env):
    """``fdm_explorer/ExplorerF16Twin-v0``: the F-16 task on the F-16's kinematic twin."""

    env_id = F16_TWIN_ID


class ExplorerF16VectorEnv(ExplorerVectorEnv):
    """``gym.make_vec("fdm_explorer/ExplorerF16-v0", num_envs=N)``: N episodes in a batch."""

    env_id = F16_ID

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        super().__init__(num_envs, **_task_kwargs(self.env_id, kwargs))
        check_task(self.env_id, self.sim.dynamics_name, self.scenario.task.observation)


class ExplorerF16TwinVectorEnv(ExplorerF16VectorEnv):
    """``gym.make_vec("fdm_explorer/ExplorerF16Twin-v0", num_envs=N)``."""

    env_id = F16_TWIN_ID
