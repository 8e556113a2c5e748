"""The initial states an evaluation drew before episodes nested (issue 25): all of a run's
episodes at once from ``default_rng(seed)``. Kept so that the regression tests of the
violent JSBSim episodes found then (their dives and pull-outs are in these starts) fly the
same starts still; their target's and a random policy's later draws are today's."""

from __future__ import annotations

import numpy as np

from fdm_explorer.sim.engine import TrackingSim


def _draw(sim: TrackingSim, rng: np.random.Generator, k: int, speed_mps: float):
    m = sim.scenario.map
    mg = m.spawn_margin_m
    pos = np.empty((k, 3))
    pos[:, :2] = rng.uniform(-m.half_width_m + mg, m.half_width_m - mg, size=(k, 2))
    pos[:, 2] = rng.uniform(m.h_min_m + mg, m.h_max_m - mg, size=k)
    heading = rng.uniform(-np.pi, np.pi, size=k)
    gmax = np.radians(sim.scenario.episode.initial_flight_path_max_deg)
    gamma = rng.uniform(-gmax, gmax, size=k)
    vel = speed_mps * np.stack(
        [np.cos(gamma) * np.cos(heading), np.cos(gamma) * np.sin(heading), np.sin(gamma)], axis=1
    )
    return pos, vel


def legacy_initial_states(scenario, profile, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """``{"ucav_pos", "ucav_vel", "target_pos", "target_vel"}`` as the old evaluation drew
    them for ``episodes`` episodes of ``seed``."""
    sim = TrackingSim(scenario, profile, "kinematic", 1)
    rng = np.random.default_rng(seed)
    u_pos, u_vel = _draw(sim, rng, episodes, profile.start_speed_mps)
    t_pos, t_vel = sim.target.start_states(*_draw(sim, rng, episodes, sim.target.speed_mps))
    return {"ucav_pos": u_pos, "ucav_vel": u_vel, "target_pos": t_pos, "target_vel": t_vel}
