"""Scenarios (``fdm_explorer/scenarios/*.toml``): the map, the origin, the episode, the
target and the task options, loaded and resolved in one place."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdm_explorer.config.aircraft import AircraftProfile
from fdm_explorer.config.constants import (
    BOUNDARY_RULES,
    BOUNDARY_SHAPINGS,
    G_MPS2,
    LEVELS,
    MAX_CORNER_FRACTION_OF_R,
    MAX_EPISODE_STEPS,
    MAX_TAU_S,
    MIXTURE_COMPONENTS,
    OBSERVATIONS,
    TARGET_MODELS,
)
from fdm_explorer.config.schema import build, read_toml, spec

# --------------------------------------------------------------------------- scenario


@dataclass(frozen=True)
class MapConfig:
    """The Explorer map (SPEC §2): a square centred on the origin and an altitude band."""

    half_width_m: float = spec(100.0, 1e6, default=7500.0)  # x, y in [-hw, hw]
    h_min_m: float = spec(0.0, 1e5, default=500.0)
    h_max_m: float = spec(0.0, 1e5, default=8000.0)
    earth_radius_m: float = spec(1e5, 1e8, default=6_371_000.0)
    boundary: str = spec(choices=BOUNDARY_RULES, default="clip")
    spawn_margin_m: float = spec(0.0, 1e5, default=500.0)  # initial states keep off the faces

    def _check(self, where: str) -> None:
        if self.h_max_m <= self.h_min_m:
            raise ValueError(
                f"{where}.h_max_m = {self.h_max_m:g} must be > h_min_m = {self.h_min_m:g}"
            )
        if 2 * self.spawn_margin_m >= min(self.width_m, self.height_m):
            raise ValueError(
                f"{where}.spawn_margin_m = {self.spawn_margin_m:g} leaves no room "
                f"to place aircraft in the map (must be < half of min(width "
                f"{self.width_m:g}, altitude band {self.height_m:g}) m)"
            )
        corner = math.sqrt(2.0) * self.half_width_m
        if corner > MAX_CORNER_FRACTION_OF_R * self.earth_radius_m:
            limit = MAX_CORNER_FRACTION_OF_R * self.earth_radius_m / math.sqrt(2.0)
            raise ValueError(
                f"{where}.half_width_m = {self.half_width_m:g} is too wide for "
                f"earth_radius_m = {self.earth_radius_m:g}: the map's corner must "
                f"be within {MAX_CORNER_FRACTION_OF_R:g} R of its centre "
                f"(half_width_m <= {limit:.0f})"
            )

    @property
    def width_m(self) -> float:
        """Side of the square map [m]."""
        return 2.0 * self.half_width_m

    @property
    def height_m(self) -> float:
        """Height of the altitude band [m]."""
        return self.h_max_m - self.h_min_m

    @property
    def diagonal_m(self) -> float:
        """Largest distance between two points of the map [m]."""
        return math.sqrt(2.0 * self.width_m**2 + self.height_m**2)


@dataclass(frozen=True)
class OriginConfig:
    """Geodetic origin of the map frame (WGS-84) for JSBSim and MAVLink."""

    lat_deg: float = spec(-89.0, 89.0, default=47.0)
    lon_deg: float = spec(-180.0, 180.0, default=8.5)
    ground_alt_m: float = spec(-500.0, 9000.0, default=0.0)


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode length and difficulty (SPEC §7). ``tau_s`` > 0 overrides the level's cycle."""

    duration_s: float = spec(0.0, 1e5, lo_open=True, default=400.0)
    level: int = spec(1, 4, default=3)
    level_tau_s: dict[str, float] = field(
        default_factory=lambda: {"1": 1.0, "2": 0.8, "3": 0.4, "4": 0.2}
    )
    tau_s: float = spec(0.0, MAX_TAU_S, default=0.0)
    capture_distance_m: float = spec(0.0, 1e6, lo_open=True, default=3000.0)
    success_hold_ratio: float = spec(0.0, 1.0, default=0.9)
    initial_flight_path_max_deg: float = spec(0.0, 89.0, default=0.0)

    def _check(self, where: str) -> None:
        keys = set(self.level_tau_s)
        if keys != set(LEVELS):
            wrong = sorted(keys - set(LEVELS)) or sorted(set(LEVELS) - keys)
            what = "unknown" if keys - set(LEVELS) else "missing"
            raise ValueError(
                f"{where}.level_tau_s: {what} level {wrong[0]!r} (give the cycle of "
                f'each level {", ".join(LEVELS)}, e.g. {{ "1" = 1.0, ... }})'
            )
        for key, tau in self.level_tau_s.items():
            if (
                isinstance(tau, bool)
                or not isinstance(tau, (int, float))
                or not 0 < tau <= MAX_TAU_S
            ):
                raise ValueError(
                    f"{where}.level_tau_s.{key} = {tau!r} is out of range (0, {MAX_TAU_S:g}] s"
                )
        tau = self.cycle_s
        source = (
            f"tau_s = {self.tau_s:g}" if self.tau_s > 0 else (f"level {self.level}: tau = {tau:g}")
        )
        if self.duration_s < tau:
            raise ValueError(
                f"{where}.duration_s = {self.duration_s:g} is shorter than one cycle ({source} s)"
            )
        steps = self.duration_s / tau
        if steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"{where}.duration_s = {self.duration_s:g} at {source} s makes "
                f"{steps:.3g} steps per episode, more than the limit "
                f"{MAX_EPISODE_STEPS:,} (use a larger tau or a shorter duration)"
            )

    @property
    def cycle_s(self) -> float:
        """The operating cycle tau [s]: ``tau_s`` if > 0, else the level's."""
        return self.tau_s if self.tau_s > 0 else float(self.level_tau_s[str(self.level)])

    @property
    def max_steps(self) -> int:
        """Agent steps per episode: ``round(duration_s / tau)``."""
        return max(1, int(round(self.duration_s / self.cycle_s)))


@dataclass(frozen=True)
class TargetConfig:
    """The target's motion model (SPEC §6); always a point mass."""

    model: str = spec(choices=TARGET_MODELS, default="random")
    speed_mps: float = spec(0.0, 2000.0, lo_open=True, default=300.0)
    evasive_speed_mps: float = spec(0.0, 2000.0, lo_open=True, default=200.0)
    n_f: float = spec(1.0, 20.0, lo_open=True, default=8.0)
    n_g: float = spec(1.0, 20.0, lo_open=True, default=8.0)
    weave_period_s: float = spec(0.0, 1e4, lo_open=True, default=40.0)
    weave_amplitude: float = spec(0.0, 1.0, default=0.5)
    evasive_gain: float = spec(0.0, 100.0, default=3.0)
    # random-aircraft: the room it keeps from the map's faces (fdm_explorer/sim/targets.py)
    face_margin_m: float = spec(0.0, 1e5, default=800.0)
    face_hysteresis_m: float = spec(0.0, 1e5, default=300.0)
    # mixture: each episode flies one of these models, drawn with these (relative) weights
    mixture: dict[str, float] = field(
        default_factory=lambda: {"random": 1.0, "weave": 1.0, "evasive": 1.0}
    )

    def _check(self, where: str) -> None:
        # every weight is checked, whatever the model: a bad value is never kept unseen
        for key, weight in self.mixture.items():
            if key not in MIXTURE_COMPONENTS:
                raise ValueError(
                    f"{where}.mixture: unknown model {key!r} (allowed: "
                    f"{', '.join(MIXTURE_COMPONENTS)})"
                )
            if (
                isinstance(weight, bool)
                or not isinstance(weight, (int, float))
                or not math.isfinite(weight)
                or weight < 0
            ):
                raise ValueError(f"{where}.mixture.{key} = {weight!r} must be a finite weight >= 0")
        if self.model != "mixture":
            return
        if not self.mixture:
            raise ValueError(
                f"{where}.mixture is empty (give each model's weight, e.g. "
                "{ random = 1.0, weave = 1.0, evasive = 1.0 })"
            )
        if not sum(self.mixture.values()) > 0:
            raise ValueError(f"{where}.mixture: every weight is 0 (at least one must be > 0)")

    @property
    def components(self) -> tuple[str, ...]:
        """The models this target flies: those of ``mixture`` with a weight > 0 for a
        mixture, else the model itself."""
        if self.model != "mixture":
            return (self.model,)
        return tuple(k for k, w in self.mixture.items() if w > 0)


@dataclass(frozen=True)
class TaskConfig:
    """Options of the learning task (:mod:`fdm_explorer.sim.task`); the defaults are the paper's.

    ``observation``: ``paper`` (12 values) or ``aircraft`` (those and 7 more: the specific
    force achieved over the last cycle, the speed in the envelope, the last action).
    ``terminal_penalty``: subtracted from the reward of the step that ends an episode
    out of bounds, crashed or diverged (0: none, the paper). ``boundary_shaping``:
    ``cycle`` (the paper's ramp over one cycle of travel) or ``turn`` (a ramp as long as
    the aircraft's turn radius at v_max, starting earlier by the room it needs to turn
    away from a face it is flying toward).
    """

    observation: str = spec(choices=OBSERVATIONS, default="paper")
    terminal_penalty: float = spec(0.0, 1e6, default=0.0)
    boundary_shaping: str = spec(choices=BOUNDARY_SHAPINGS, default="cycle")

    @property
    def is_paper(self) -> bool:
        """Every option at the paper's value."""
        return self == TaskConfig()


@dataclass(frozen=True)
class Scenario:
    """One complete task description; see ``fdm_explorer/scenarios/explorer.toml``."""

    name: str = spec(default="explorer")
    aircraft: str = spec(default="paper-ucav")
    map: MapConfig = field(default_factory=MapConfig)
    origin: OriginConfig = field(default_factory=OriginConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    task: TaskConfig = field(default_factory=TaskConfig)

    def _check(self, where: str) -> None:
        m, ep, tg = self.map, self.episode, self.target
        if ep.capture_distance_m >= m.diagonal_m:
            raise ValueError(
                f"{where} episode.capture_distance_m = {ep.capture_distance_m:g} "
                f"must be < the map's diagonal {m.diagonal_m:.0f} m (map.half_width_m"
                ", h_min_m, h_max_m): every start would be a capture"
            )
        if tg.model == "random-aircraft":
            lat = G_MPS2 * math.sqrt(tg.n_f**2 - 1.0)
            radius = tg.speed_mps**2 / lat
            room = (
                2.0 * radius
                + tg.face_margin_m
                + 2.0 * tg.speed_mps * ep.cycle_s
                + tg.face_hysteresis_m
            )
            if room >= m.half_width_m:
                raise ValueError(
                    f"{where} the random-aircraft target needs map.half_width_m > {room:.0f} m "
                    f"(two turn radii {radius:.0f} m at target.speed_mps = {tg.speed_mps:g} "
                    f"and n_f = {tg.n_f:g}, plus face_margin_m, 2 cycles of travel and "
                    f"face_hysteresis_m), got {m.half_width_m:g} m"
                )
            if 2.0 * tg.face_margin_m >= m.h_max_m - m.h_min_m:
                raise ValueError(
                    f"{where} target.face_margin_m = {tg.face_margin_m:g} must be under half "
                    f"the altitude band ({0.5 * (m.h_max_m - m.h_min_m):g} m): the "
                    "random-aircraft target keeps that far from the floor and the ceiling"
                )
        if "weave" in tg.components and tg.weave_period_s < 2.0 * ep.cycle_s:
            raise ValueError(
                f"{where} target.weave_period_s = {tg.weave_period_s:g} must be >= "
                f"2 cycles (2 tau = {2.0 * ep.cycle_s:g} s) or the weave is "
                "sampled below its Nyquist rate"
            )

    def replace(self, **sections: Mapping[str, Any]) -> Scenario:
        """Copy with some fields changed, validated: ``replace(episode={"level": 2})``."""
        table = to_table(self)
        for section, values in sections.items():
            if isinstance(table.get(section), dict):
                table[section] = {**table[section], **values}
            else:
                table[section] = values
        return build(Scenario, table, f"scenario '{self.name}':")


def check_fits(scenario: Scenario, profile: AircraftProfile) -> None:
    """Reject an aircraft that crosses too much of the map in one cycle.

    The reward's boundary term ramps over the last ``v_max * tau`` of travel before each
    face; once that ramp reaches half the altitude band or half the map width, no point of
    the map is free of it (and one cycle jumps across the band). Raises a one-line
    ``ValueError`` naming ``v_max_mps``, ``tau`` and the map size.
    """
    m = scenario.map
    ramp = profile.v_max_mps * scenario.episode.cycle_s
    room = 0.5 * min(m.width_m, m.height_m)
    if ramp >= room:
        raise ValueError(
            f"aircraft '{profile.name}' v_max_mps = {profile.v_max_mps:g} x tau = "
            f"{scenario.episode.cycle_s:g} s = {ramp:g} m of travel per cycle must be < half "
            f"the map's smallest extent ({room:g} m, scenario '{scenario.name}' map): use a "
            f"smaller tau (< {room / profile.v_max_mps:.3g} s) or a larger map"
        )


def to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as a plain nested dict (TOML/JSON-ready)."""
    return dataclasses.asdict(obj)


def load_scenario(name_or_path: str | Path = "explorer") -> Scenario:
    """Load a scenario by name (files in ``fdm_explorer/scenarios``) or by path."""
    if not isinstance(name_or_path, (str, Path)):
        raise ValueError(f"scenario must be a name or a TOML path, got {name_or_path!r}")
    path = Path(name_or_path)
    if path.suffix != ".toml":
        folder = Path(__file__).resolve().parents[1] / "scenarios"
        avail = sorted(p.stem for p in folder.glob("*.toml"))
        if str(name_or_path) not in avail:
            raise ValueError(
                f"unknown scenario {str(name_or_path)!r} (available: "
                f"{', '.join(avail)}, or the path of a .toml file)"
            )
        path = folder / f"{name_or_path}.toml"
    if not path.is_file():
        raise ValueError(f"scenario file not found: {path}")
    table = read_toml(path, "scenario")
    table.setdefault("name", path.stem)
    return build(Scenario, table, f"scenario '{table['name']}':")
