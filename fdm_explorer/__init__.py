"""fdm-explorer: UCAV moving-target tracking (Chen et al., ICIG 2019) on a kinematic or
JSBSim F-16 back end, as a Gymnasium environment.

``import fdm_explorer`` registers one id per task (:mod:`fdm_explorer.envs.ids`):
``fdm_explorer/Explorer-v0`` (the paper's, 12 observations), ``fdm_explorer/ExplorerF16-v0``
(the F-16 task on JSBSim, 19) and ``fdm_explorer/ExplorerF16Twin-v0`` (the same on the
F-16's kinematic twin)::

    import gymnasium as gym
    import fdm_explorer  # noqa: F401

    env = gym.make("fdm_explorer/Explorer-v0", level=3, target="random")
    env = gym.make("fdm_explorer/ExplorerF16-v0", render_mode="rgb_array")
    envs = gym.make_vec("fdm_explorer/Explorer-v0", num_envs=1024)  # one batched core
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_ID = "fdm_explorer/Explorer-v0"
F16_ID = "fdm_explorer/ExplorerF16-v0"
F16_TWIN_ID = "fdm_explorer/ExplorerF16Twin-v0"
#: Every registered id, the paper's first.
ENV_IDS = (ENV_ID, F16_ID, F16_TWIN_ID)

_ENTRY_POINTS = {
    ENV_ID: (
        "fdm_explorer.envs.explorer:ExplorerEnv",
        "fdm_explorer.envs.vector:ExplorerVectorEnv",
    ),
    F16_ID: ("fdm_explorer.envs.ids:ExplorerF16Env", "fdm_explorer.envs.ids:ExplorerF16VectorEnv"),
    F16_TWIN_ID: (
        "fdm_explorer.envs.ids:ExplorerF16TwinEnv",
        "fdm_explorer.envs.ids:ExplorerF16TwinVectorEnv",
    ),
}
for _id, (_entry, _vector_entry) in _ENTRY_POINTS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, vector_entry_point=_vector_entry)

__all__ = ["ENV_ID", "ENV_IDS", "F16_ID", "F16_TWIN_ID", "__version__"]
