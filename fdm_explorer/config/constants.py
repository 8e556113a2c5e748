"""Constants of the configuration: gravity, the allowed names (boundary rules, target
models, observation layouts, back ends) and the limits of what a scenario may ask."""

from __future__ import annotations

#: Standard gravity used by the paper's overload bounds [m/s^2].
G_MPS2 = 9.8

BOUNDARY_RULES = ("clip", "terminate")
#: The map's corner must lie within this fraction of the Earth radius R from the map
#: centre. The kinematic model puts the map at the pole of a sphere
#: (``z = sqrt((R + h)^2 - x^2 - y^2)``, NaN once the corner reaches R + h) and refers
#: every velocity, pitch angle and overload bound to the pole's axes: at a distance r from
#: the centre the local vertical leans asin(r / R) away from them. Within 5 % of R that
#: lean stays below 2.9 deg everywhere in the map (0.1 deg for the paper's 15 km map,
#: 1.9 deg for a 300 km map on the Earth) and the square root stays far from its NaN.
MAX_CORNER_FRACTION_OF_R = 0.05
#: Most agent steps one episode may have (``duration_s / tau``): 2500 times the paper's
#: level-3 episode, ~45 s of one kinematic env and ~30 min of one JSBSim env. More is a
#: typo (a tiny tau or a huge duration), not an experiment.
MAX_EPISODE_STEPS = 1_000_000
#: Difficulty levels (SPEC §7); ``episode.level_tau_s`` gives the cycle of each.
LEVELS = ("1", "2", "3", "4")
#: Longest operating cycle [s].
MAX_TAU_S = 60.0
TARGET_MODELS = ("random", "straight", "weave", "evasive", "random-aircraft", "mixture")
#: The models a ``mixture`` target may draw from (``target.mixture``: model -> weight).
MIXTURE_COMPONENTS = ("random", "straight", "weave", "evasive")
#: Observation layouts (:mod:`fdm_explorer.sim.task`): the paper's 12 values, or those plus the
#: aircraft state a 6-DoF airframe needs.
OBSERVATIONS = ("paper", "aircraft")
#: Boundary shaping: the paper's ramp over one cycle of travel, or one scaled to the
#: aircraft's turning ability (:mod:`fdm_explorer.sim.task`).
BOUNDARY_SHAPINGS = ("cycle", "turn")
DYNAMICS = ("kinematic", "jsbsim")
