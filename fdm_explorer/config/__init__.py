"""Typed configuration: the scenario (map, episode, target) and the aircraft profiles.

Both are TOML files. A scenario lives in ``fdm_explorer/scenarios/`` (or any path);
aircraft profiles live in the repository's ``aircraft/`` folder (installed with the
package). Every value is checked at load: an unknown key, a wrong type, a value out of
range or values that do not fit together fail at once with one line naming the fields
and what is allowed, e.g.::

    ValueError: scenario 'explorer': episode.level = 7 is out of range [1, 4]

Missing keys: a scenario file may leave out any key (or whole section); it then takes
the default of the dataclasses below, which are the values of the shipped
``scenarios/explorer.toml`` (a test keeps the two equal). An aircraft profile must give
``n_f``, ``n_g`` and ``v_max_mps`` (and ``model`` in a ``[jsbsim]`` table); a missing
one fails with one line naming it. ``name`` defaults to the file's stem.

Combinations that are each in range but do not fit together are rejected too (see
:data:`MAX_CORNER_FRACTION_OF_R`, :data:`MAX_EPISODE_STEPS` and :func:`check_fits`).

Values the paper does not print (SPEC: *reconstructed*) live here, not in code.

The package: :mod:`~fdm_explorer.config.schema` (the one validator),
:mod:`~fdm_explorer.config.constants`, :mod:`~fdm_explorer.config.aircraft` (profiles) and
:mod:`~fdm_explorer.config.scenario` (scenarios, loaded and resolved); their public names
are importable from here.
"""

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
