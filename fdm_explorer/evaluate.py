"""Run policies over many held-out episodes and summarise them (SPEC §7).

The kinematic back end steps all episodes of a chunk as one batch (the vectorised core);
the JSBSim back end runs small chunks of FDMs. The same seed gives the same initial
states, whichever back end flies them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, Scenario, check_fits, load_aircraft
from fdm_explorer.env import DEFAULT_AIRCRAFT, build_scenario
from fdm_explorer.policies import Policy, make_baseline
from fdm_explorer.sim import TrackingSim
from fdm_explorer.task import OBS_SIZES

#: Episodes stepped together per back end.
CHUNK = {"kinematic": 1024, "jsbsim": 8}


@dataclass
class Trajectory:
    """One episode's time histories (map frame [m], ENU [m/s])."""

    time_s: list[float] = field(default_factory=list)
    ucav_pos_m: list[np.ndarray] = field(default_factory=list)
    target_pos_m: list[np.ndarray] = field(default_factory=list)
    distance_m: list[float] = field(default_factory=list)
    accel_cmd_enu: list[np.ndarray] = field(default_factory=list)
    accel_enu: list[np.ndarray] = field(default_factory=list)
    vel_before_mps: list[np.ndarray] = field(default_factory=list)
    nz: list[float] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items() if isinstance(v, list)}


def resolve(dynamics: str = "kinematic", level: int | None = None, target: str | None = None,
            tau: float | None = None, aircraft: str | None = None,
            scenario: str | Scenario = "explorer",
            boundary: str | None = None) -> tuple[Scenario, AircraftProfile]:
    """Scenario and aircraft profile exactly as the env would build them, checked to fit
    together (:func:`~fdm_explorer.config.check_fits`); ``None`` keeps the scenario's."""
    sc = build_scenario(scenario, level=level, tau=tau, target=target, boundary=boundary,
                        dynamics=dynamics)
    prof = load_aircraft(aircraft or DEFAULT_AIRCRAFT[dynamics] or sc.aircraft)
    check_fits(sc, prof)
    return sc, prof


def initial_states(scenario: Scenario, profile: AircraftProfile, episodes: int,
                   seed: int) -> dict[str, np.ndarray]:
    """The initial UCAV/target states of ``episodes`` episodes for ``seed`` (back-end free)."""
    sim = TrackingSim(scenario, profile, "kinematic", 1)
    rng = np.random.default_rng(seed)
    u_pos, u_vel = sim.initial_states(rng, episodes, profile.start_speed_mps)
    t_pos, t_vel = sim.initial_states(rng, episodes, sim.target.speed_mps)
    return {"ucav_pos": u_pos, "ucav_vel": u_vel, "target_pos": t_pos, "target_vel": t_vel}


def check_policy_fits(policy: Policy, scenario: Scenario) -> None:
    """One-line ``ValueError`` when a trained agent's observation size is not the one the
    scenario's ``task.observation`` gives (a baseline reads the first 12 values of any)."""
    want = getattr(policy, "obs_size", None)
    have = OBS_SIZES[scenario.task.observation]
    if want is not None and want != have:
        layout = next((k for k, v in OBS_SIZES.items() if v == want), "?")
        raise ValueError(
            f"agent {getattr(policy, 'name', 'sac')!r} takes {want} observations (task."
            f"observation = {layout!r}) but scenario {scenario.name!r} gives {have} "
            f"({scenario.task.observation!r}): fly it with a scenario whose [task] "
            f"observation is {layout!r} (e.g. --scenario "
            f"{'explorer-f16' if layout == 'aircraft' else 'explorer'})")


def run_episodes(policy: Policy, scenario: Scenario, profile: AircraftProfile,
                 dynamics: str, episodes: int, seed: int, *, record: int = 0,
                 chunk: int | None = None) -> tuple[list[dict[str, Any]], list[Trajectory]]:
    """Fly ``episodes`` episodes; returns their metrics and the trajectories of the first
    ``record`` of them. ``chunk`` episodes are stepped together (default per back end)."""
    check_policy_fits(policy, scenario)
    starts = initial_states(scenario, profile, episodes, seed)
    chunk = chunk or CHUNK.get(dynamics, 8)
    results: list[dict[str, Any]] = []
    trajs: list[Trajectory] = []
    for lo in range(0, episodes, chunk):
        hi = min(lo + chunk, episodes)
        n = hi - lo
        sim = TrackingSim(scenario, profile, dynamics, n)
        obs = sim.reset(np.random.default_rng([seed, lo]),
                        ucav_state=(starts["ucav_pos"][lo:hi], starts["ucav_vel"][lo:hi]),
                        target_state=(starts["target_pos"][lo:hi], starts["target_vel"][lo:hi]))
        rec = [Trajectory() for _ in range(max(0, min(record - lo, n)))]
        done: dict[int, dict[str, Any]] = {}
        while len(done) < n:
            action = policy.act(obs)
            vel_before = sim.ucav.vel_mps.copy() if rec else None
            res = sim.step(action)
            for j, tr in enumerate(rec):
                if j in done:
                    continue
                tr.time_s.append(float(sim.step_count[j] * sim.tau_s))
                tr.ucav_pos_m.append(sim.ucav.pos_m[j].copy())
                tr.target_pos_m.append(sim.target.pos_m[j].copy())
                tr.distance_m.append(float(res.distance_m[j]))
                tr.accel_cmd_enu.append(res.accel_cmd_enu[j].copy())
                tr.accel_enu.append(sim.ucav.acc_mps2[j].copy())
                tr.vel_before_mps.append(vel_before[j])
                tr.nz.append(float(sim.ucav.nz[j]))
            for i, m in res.episode_metrics.items():
                done.setdefault(i, m)
            obs = res.obs
        results.extend(done[i] for i in range(n))
        for j, tr in enumerate(rec):
            tr.metrics = done[j]
        trajs.extend(rec)
        close = getattr(sim.ucav, "close", None)
        if close is not None:
            close()
    return results, trajs


def evaluate(policy_name: str, *, dynamics: str = "kinematic", level: int | None = None,
             target: str | None = None, episodes: int = 100, seed: int = 0,
             scenario: str | Scenario = "explorer", aircraft: str | None = None,
             tau: float | None = None, boundary: str | None = None,
             policy: Policy | None = None) -> dict[str, Any]:
    """Evaluate a baseline (by name) or a given ``policy`` and return the summary dict.

    ``level``, ``target``, ``tau`` and ``boundary`` of ``None`` keep the scenario's (see
    :func:`~fdm_explorer.env.build_scenario`). The summary records what was flown:
    ``scenario``, ``dynamics``, ``aircraft``, ``level``, ``tau_s``, ``target``,
    ``boundary`` (the map rule actually used) and ``seed``.
    """
    from fdm_explorer.metrics import summarize

    sc, prof = resolve(dynamics, level, target, tau, aircraft, scenario, boundary)
    pol = policy or make_baseline(policy_name, sc, prof, seed=seed)
    eps, _ = run_episodes(pol, sc, prof, dynamics, episodes, seed)
    summary = summarize(eps)
    summary.update({"policy": policy_name, "scenario": sc.name, "dynamics": dynamics,
                    "level": sc.episode.level, "tau_s": sc.episode.cycle_s,
                    "target": sc.target.model, "boundary": sc.map.boundary, "seed": seed,
                    "aircraft": prof.name})
    return summary
