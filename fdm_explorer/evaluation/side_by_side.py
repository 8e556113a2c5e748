"""Several policies flown on the same held-out episodes, one after the other, each
summarised with what was flown (what ``fdm-explorer demo`` prints and draws).

Every policy flies the initial states of ``seed`` (:func:`~fdm_explorer.evaluation.runner.
initial_states`), one chunk per back end as :func:`~fdm_explorer.evaluation.runner.
run_episodes` flies it, in this process. With a live ``stream`` the first policy is the one
streamed: the others fly before it (so the link ends with the streamed episodes), and all
fly one episode at a time, so with the same draws of a random target.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.evaluation import runner


def flown_summary(
    episodes: Sequence[dict[str, Any]],
    policy: str,
    scenario: Scenario,
    profile: AircraftProfile,
    dynamics: str,
    seed: int,
) -> dict[str, Any]:
    """:func:`~fdm_explorer.sim.metrics.summarize` of ``episodes`` (their metrics) with what
    was flown: ``policy``, ``scenario``, ``dynamics``, ``aircraft``, ``level``, ``tau_s``
    (the operating cycle [s]), ``target``, ``boundary`` (the map rule) and ``seed``."""
    from fdm_explorer.sim.metrics import summarize

    s = summarize(episodes)
    s.update(
        policy=policy,
        scenario=scenario.name,
        dynamics=dynamics,
        aircraft=profile.name,
        level=scenario.episode.level,
        tau_s=scenario.episode.cycle_s,
        target=scenario.target.model,
        boundary=scenario.map.boundary,
        seed=seed,
    )
    return s


def fly_side_by_side(
    flown: Sequence[tuple[str, Any]],
    scenario: Scenario,
    profile: AircraftProfile,
    dynamics: str,
    episodes: int,
    seed: int,
    *,
    stream: Any = None,
) -> list[tuple[dict[str, Any], runner.Trajectory]]:
    """Fly each ``(name, policy)`` of ``flown`` (policy objects, in this process) on the same
    ``episodes`` episodes of ``seed``; returns, in the order of ``flown``, each one's
    :func:`flown_summary` and the trajectory of its episode 0. ``stream`` (a
    :class:`~fdm_explorer.ground.live.LiveStream`): the first policy's episodes are flown
    live and shown to it (see the module's note on the order)."""
    live = stream is not None
    order = list(range(1, len(flown))) + [0] if live else list(range(len(flown)))
    results: dict[int, tuple[dict[str, Any], runner.Trajectory]] = {}
    for k in order:  # the same episodes for each
        name, policy = flown[k]
        eps, trajs = runner.run_episodes(
            policy,
            scenario,
            profile,
            dynamics,
            episodes,
            seed,
            record=1,
            chunk=1 if live else None,
            stream=stream if k == 0 else None,
        )
        results[k] = (flown_summary(eps, name, scenario, profile, dynamics, seed), trajs[0])
    return [results[k] for k in range(len(flown))]
