"""Typed configuration: the scenario (map, episode, target) and the aircraft profiles.

Both are TOML files: a scenario in ``fdm_explorer/scenarios/`` (or any path), aircraft
profiles in the repository's ``aircraft/`` folder. Every value is checked at load; an
unknown key, a wrong type, a value out of range or values that do not fit together
(:func:`check_fits`) fail at once with one line naming the fields, e.g.
``ValueError: scenario 'explorer': episode.level = 7 is out of range [1, 4]``. A scenario
may leave out any key (the dataclasses' defaults are ``scenarios/explorer.toml``'s); a
profile must give ``n_f``, ``n_g`` and ``v_max_mps``. Values the paper does not print
(SPEC: *reconstructed*) live here, not in code; the public names of :mod:`.schema`,
:mod:`.constants`, :mod:`.aircraft` and :mod:`.scenario` are importable from here."""

from fdm_explorer.config.aircraft import (
    PROTECTION_KEYS,
    ROLL_PULL_KEYS,
    AircraftProfile,
    JsbsimSettings,
    KinematicEnvelope,
    aircraft_dirs,
    available_aircraft,
    load_aircraft,
)
from fdm_explorer.config.constants import (
    BOUNDARY_RULES,
    BOUNDARY_SHAPINGS,
    DYNAMICS,
    G_MPS2,
    LEVELS,
    MAX_CORNER_FRACTION_OF_R,
    MAX_EPISODE_STEPS,
    MAX_TAU_S,
    MIXTURE_COMPONENTS,
    OBSERVATIONS,
    TARGET_MODELS,
)
from fdm_explorer.config.resolve import DEFAULT_AIRCRAFT, build_scenario, resolve
from fdm_explorer.config.scenario import (
    EpisodeConfig,
    MapConfig,
    OriginConfig,
    Scenario,
    TargetConfig,
    TaskConfig,
    check_fits,
    load_scenario,
    to_table,
)
from fdm_explorer.config.schema import (
    build,
    check_value,
    range_text,
    spec,
)

__all__ = [
    "DEFAULT_AIRCRAFT",
    "build_scenario",
    "resolve",
    "AircraftProfile",
    "BOUNDARY_RULES",
    "BOUNDARY_SHAPINGS",
    "DYNAMICS",
    "EpisodeConfig",
    "G_MPS2",
    "JsbsimSettings",
    "KinematicEnvelope",
    "LEVELS",
    "MAX_CORNER_FRACTION_OF_R",
    "MAX_EPISODE_STEPS",
    "MAX_TAU_S",
    "MIXTURE_COMPONENTS",
    "MapConfig",
    "OBSERVATIONS",
    "OriginConfig",
    "PROTECTION_KEYS",
    "ROLL_PULL_KEYS",
    "Scenario",
    "TARGET_MODELS",
    "TargetConfig",
    "TaskConfig",
    "aircraft_dirs",
    "available_aircraft",
    "build",
    "check_fits",
    "check_value",
    "load_aircraft",
    "load_scenario",
    "range_text",
    "spec",
    "to_table",
]
