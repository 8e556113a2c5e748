"""fdm-explorer: UCAV moving-target tracking (Chen et al., ICIG 2019) on a kinematic or
JSBSim F-16 back end, as a Gymnasium environment.

``import fdm_explorer`` registers ``fdm_explorer/Explorer-v0``::

    import gymnasium as gym
    import fdm_explorer  # noqa: F401

    env = gym.make("fdm_explorer/Explorer-v0", dynamics="kinematic", level=3, target="random")
    envs = gym.make_vec("fdm_explorer/Explorer-v0", num_envs=1024)  # one batched core
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_ID = "fdm_explorer/Explorer-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="fdm_explorer.envs.explorer:ExplorerEnv",
             vector_entry_point="fdm_explorer.envs.vector:ExplorerVectorEnv")

__all__ = ["ENV_ID", "__version__"]
