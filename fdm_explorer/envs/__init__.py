"""The Gymnasium environments on :class:`fdm_explorer.sim.engine.TrackingSim`: the env
(``explorer.ExplorerEnv``, registered as ``fdm_explorer/Explorer-v0``), its batched vector
env (``vector``) and the JSBSim worker processes (``parallel``).
"""
