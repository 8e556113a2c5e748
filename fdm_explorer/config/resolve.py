"""Scenario resolution, in one place: a scenario (name, TOML path or object) with the
keyword overrides the env, the vector env, the evaluation and the CLI share, and the
aircraft profile that flies it, checked to fit together."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fdm_explorer.config.aircraft import AircraftProfile, load_aircraft
from fdm_explorer.config.constants import DYNAMICS
from fdm_explorer.config.scenario import Scenario, check_fits, load_scenario

DEFAULT_AIRCRAFT = {"kinematic": None, "jsbsim": "f16"}  # None: the scenario's profile


def build_scenario(
    scenario: str | Path | Scenario = "explorer",
    *,
    level: int | None = None,
    tau: float | None = None,
    target: str | None = None,
    boundary: str | None = None,
    dynamics: str = "kinematic",
) -> Scenario:
    """Load a scenario and apply the keyword overrides shared by the env and the CLI.

    ``None`` keeps the scenario's value. ``tau`` [s] overrides the level's cycle. The
    map rule: ``boundary=None`` keeps the scenario's, except that for ``dynamics="jsbsim"``
    a scenario saying ``clip`` flies ``terminate`` (a real aircraft cannot be clipped to
    the map; the returned scenario says ``terminate``); an explicit ``boundary="clip"``
    with ``"jsbsim"`` is a ``ValueError``. Every value is validated (one-line errors).
    """
    if dynamics not in DYNAMICS:
        raise ValueError(f"unknown dynamics {dynamics!r} (available: {', '.join(DYNAMICS)})")
    if boundary == "clip" and dynamics == "jsbsim":
        raise ValueError(
            "boundary 'clip' is not available with dynamics 'jsbsim' (a real "
            "aircraft cannot be clipped to the map): use 'terminate' or leave "
            "boundary unset"
        )
    if isinstance(scenario, Scenario):
        sc = scenario
    elif isinstance(scenario, (str, Path)):
        sc = load_scenario(scenario)
    else:
        raise ValueError(f"scenario must be a name, a TOML path or a Scenario, got {scenario!r}")
    episode: dict[str, Any] = {}
    if level is not None:
        episode["level"] = level
    if tau is not None:
        episode["tau_s"] = tau
    changes: dict[str, Any] = {}
    if episode:
        changes["episode"] = episode
    if target is not None:
        changes["target"] = {"model": target}
    if boundary is not None:
        changes["map"] = {"boundary": boundary}
    elif dynamics == "jsbsim" and sc.map.boundary == "clip":
        changes["map"] = {"boundary": "terminate"}  # a real aircraft cannot be clipped
    return sc.replace(**changes) if changes else sc


def resolve(
    dynamics: str = "kinematic",
    level: int | None = None,
    target: str | None = None,
    tau: float | None = None,
    aircraft: str | None = None,
    scenario: str | Scenario = "explorer",
    boundary: str | None = None,
) -> tuple[Scenario, AircraftProfile]:
    """Scenario and aircraft profile exactly as the env would build them, checked to fit
    together (:func:`~fdm_explorer.config.check_fits`); ``None`` keeps the scenario's."""
    sc = build_scenario(
        scenario, level=level, tau=tau, target=target, boundary=boundary, dynamics=dynamics
    )
    prof = load_aircraft(aircraft or DEFAULT_AIRCRAFT[dynamics] or sc.aircraft)
    check_fits(sc, prof)
    return sc, prof
