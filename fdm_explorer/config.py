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
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_type_hints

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
TARGET_MODELS = ("random", "straight", "weave", "evasive", "random-aircraft")
#: Observation layouts (:mod:`fdm_explorer.sim.task`): the paper's 12 values, or those plus the
#: aircraft state a 6-DoF airframe needs.
OBSERVATIONS = ("paper", "aircraft")
#: Boundary shaping: the paper's ramp over one cycle of travel, or one scaled to the
#: aircraft's turning ability (:mod:`fdm_explorer.sim.task`).
BOUNDARY_SHAPINGS = ("cycle", "turn")
DYNAMICS = ("kinematic", "jsbsim")


def _spec(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
          hi_open: bool = False, choices: tuple[str, ...] | None = None,
          default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its allowed range (closed unless ``*_open``) or choices."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "choices": choices}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") or lo is None else "["
    right = ")" if meta.get("hi_open") or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def _allowed(meta: Mapping[str, Any]) -> str:
    """`` (allowed: <range>)`` for a field with a range or choices, else ``""``."""
    has = meta.get("choices") or meta.get("lo") is not None or meta.get("hi") is not None
    return f" (allowed: {_range_text(meta)})" if has else ""


def _check_value(value: Any, typ: Any, meta: Mapping[str, Any], where: str) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} = {value!r} must be a number{_allowed(meta)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} must be finite")
    elif typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} = {value!r} must be an integer{_allowed(meta)}")
    elif typ is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} = {value!r} must be a string{_allowed(meta)}")
    elif typ is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} = {value!r} must be true or false")
    choices = meta.get("choices")
    if choices and value not in choices:
        raise ValueError(f"{where} = {value!r} is not {_range_text(meta)}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if typ in (int, float):
        bad_lo = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
        bad_hi = hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
        if bad_lo or bad_hi:
            raise ValueError(f"{where} = {value!r} is out of range {_range_text(meta)}")
    return value


def build(cls: type, table: Mapping[str, Any], where: str) -> Any:
    """Build dataclass ``cls`` from a TOML table, validating every field.

    ``where`` prefixes the error messages (``"scenario 'explorer': episode"``).
    Nested dataclasses are built from sub-tables; ``dict`` fields are taken as
    given (validated by their consumer).
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"{where} must be a table, got {table!r}")
    hints = get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        sep = "." if not where.endswith(":") else " "
        name = f"{where}{sep}{f.name}"
        typ = hints[f.name]
        if f.name not in table:
            has_default = (f.default is not dataclasses.MISSING
                           or f.default_factory is not dataclasses.MISSING)
            if has_default:
                continue
            raise ValueError(f"{name} is missing{_allowed(f.metadata)}")
        value = table[f.name]
        typ = next((t for t in get_args(typ) if dataclasses.is_dataclass(t)), typ)
        if dataclasses.is_dataclass(typ):
            kwargs[f.name] = build(typ, value, name)
        elif typ in (float, int, str, bool):
            kwargs[f.name] = _check_value(value, typ, f.metadata, name)
        else:  # free-form table, validated by the component that owns it
            if not isinstance(value, Mapping):
                raise ValueError(f"{name} must be a table")
            kwargs[f.name] = dict(value)
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        check(where)
    return obj


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML table of ``path``; an unreadable file or a syntax or encoding error becomes
    a one-line ``ValueError`` naming it."""
    try:
        with path.open("rb") as fh:
            return dict(tomllib.load(fh))
    except OSError as exc:
        raise ValueError(f"{what} file {path} cannot be read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} file {path}: not valid TOML ({exc})") from None


# --------------------------------------------------------------------------- aircraft


@dataclass(frozen=True)
class JsbsimSettings:
    """Which JSBSim model flies this profile, and at what rate."""

    model: str = _spec()
    fdm_rate_hz: float = _spec(1.0, 10_000.0, default=120.0)
    # highest start altitude above mean sea level [m]; 0: none (the back end's own limit)
    ceiling_m: float = _spec(0.0, 1e5, default=0.0)


@dataclass(frozen=True)
class KinematicEnvelope:
    """A point mass's real envelope (the ``[kinematic]`` table of a profile, e.g. the F-16's
    kinematic twin ``f16-twin``), applied by the kinematic back end to every command.

    The tangential specific force (thrust minus drag along the velocity) is limited to
    ``[f_tan_min(v, n), f_tan_max(v, n)]`` [m/s^2], bilinear in the speed ``v`` and the
    load factor ``n`` (clamped to the grids' ends), instead of the paper's ``+-n_g g``
    box; the load factor to ``n_max(v)`` [g]; and the acceleration reached follows the
    limited command through a first-order lag ``response_lag_s`` [s] (0: none).

    Roll before pull (optional, all of :data:`ROLL_PULL_KEYS` or none): the perpendicular
    specific force is no longer lagged as a vector but flown as an aircraft flies it, a
    load factor along a lift direction about the velocity. The lift direction rolls onto the
    commanded one at ``roll_gain_per_s`` x the bank error, at most ``roll_rate_dps`` at 1 g
    falling linearly to ``roll_rate_at_n_max_dps`` at ``n_max(v)`` (the F-16's roll authority
    shrinks under load); while it rolls, the commanded load above 1 g is unloaded by
    ``cos(bank error) ** roll_unload_power``; the load factor follows its target through a
    first-order lag ``nz_lag_s`` [s] slew-limited to ``nz_rate_gps`` [g/s]; a small
    downward force (at most ``push_max_g``) is pushed with negative load instead of rolled
    inverted; the tangential specific force follows through ``tangential_lag_s`` [s].
    ``response_lag_s`` then is only the turn onset a planner assumes (what
    ``pursuit-bound`` plans with).

    Altitudes (optional, roll before pull only): with ``altitude_m`` (a strictly increasing
    grid [m]) ``n_max_g`` holds one row per altitude and each ``f_tan`` table one
    [speed][load] table per altitude, interpolated linearly in the height (clamped to the
    grid's ends): the F-16's sustained load factor at 280 m/s falls from ~7.5 g at 1.5 km
    to ~5.6 g at 7 km.

    Energy protection (optional, roll before pull only, all of :data:`PROTECTION_KEYS` or
    none): the JSBSim autopilot's speed floor, on the speed predicted
    ``v_protect_lead_s`` ahead (decelerating only, at the last cycle's rate). The load
    ceiling ramps down to ``nz_max_at_v_min_g`` over the ``v_protect_band_mps`` above the
    profile's v_min, and the flight-path angle is limited: the limit ramps from +90 deg at
    ``v_min + gamma_protect_band_mps`` to ``gamma_max_at_v_min_deg`` at v_min, and above it
    the command's upward force is cut so that the flight path turns down at
    ``(gamma - limit) / gamma_recovery_time_s``, at most ``gamma_push_rate_max_deg_s``
    (without it a slow agent's climb carries the twin through the ceiling).
    """

    response_lag_s: float
    speed_mps: tuple[float, ...]
    load_g: tuple[float, ...]
    n_max_g: tuple                # one per speed ([altitude][speed] with altitude_m)
    f_tan_max_mps2: tuple         # [speed][load] ([altitude][speed][load] with altitude_m)
    f_tan_min_mps2: tuple
    # roll before pull (None: the whole-vector lag)
    roll_rate_dps: float | None = None
    roll_rate_at_n_max_dps: float | None = None
    roll_gain_per_s: float | None = None
    roll_unload_power: float | None = None
    nz_lag_s: float | None = None
    nz_rate_gps: float | None = None
    push_max_g: float | None = None
    tangential_lag_s: float | None = None
    # altitudes of the tables (None: one set of tables for every altitude)
    altitude_m: tuple[float, ...] | None = None
    # energy protection of the autopilot (None: none)
    v_protect_lead_s: float | None = None
    v_protect_band_mps: float | None = None
    nz_max_at_v_min_g: float | None = None
    gamma_protect_band_mps: float | None = None
    gamma_max_at_v_min_deg: float | None = None
    gamma_recovery_time_s: float | None = None
    gamma_push_rate_max_deg_s: float | None = None

    @property
    def protected(self) -> bool:
        """Whether the energy protection is on (its keys are given)."""
        return self.v_protect_lead_s is not None

    @property
    def roll_pull(self) -> bool:
        """Whether the roll-before-pull response model is on (its keys are given)."""
        return self.roll_rate_dps is not None

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str) -> KinematicEnvelope:
        """Validate a ``[kinematic]`` table; one-line ``ValueError`` naming the key."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ValueError(f"{where} kinematic: unknown key {unknown[0]!r} (known: "
                             f"{', '.join(names)})")
        missing = [k for k in names if k not in table and k not in ROLL_PULL_KEYS
                   and k not in PROTECTION_KEYS and k != "altitude_m"]
        if missing:
            raise ValueError(f"{where} kinematic: missing key {missing[0]!r}")

        def numbers(key: str, value: Any, length: int | None = None) -> tuple[float, ...]:
            ok = isinstance(value, list) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in value)
            if not ok or not value or (length is not None and len(value) != length):
                size = f"{length} " if length is not None else ""
                raise ValueError(f"{where} kinematic.{key} must be a list of {size}finite "
                                 f"numbers, got {value!r}")
            return tuple(float(x) for x in value)

        lag = table["response_lag_s"]
        if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not 0 <= lag <= 10:
            raise ValueError(f"{where} kinematic.response_lag_s = {lag!r} must be a number "
                             "in [0, 10] s")
        speeds = numbers("speed_mps", table["speed_mps"])
        loads = numbers("load_g", table["load_g"])
        for key, grid in (("speed_mps", speeds), ("load_g", loads)):
            if any(b <= a for a, b in zip(grid, grid[1:], strict=False)):
                raise ValueError(f"{where} kinematic.{key} must increase strictly, got "
                                 f"{list(grid)}")
        def one_altitude(at: str, n_max_row: Any, f_max: Any, f_min: Any) -> tuple:
            """n_max(v) and the two [speed][load] tables at one altitude (``at``: the index
            the keys are named with, "" without altitudes)."""
            n_max = numbers(f"n_max_g{at}", n_max_row, len(speeds))
            tables = []
            for key, rows in (("f_tan_max_mps2", f_max), ("f_tan_min_mps2", f_min)):
                if not isinstance(rows, list) or len(rows) != len(speeds):
                    raise ValueError(f"{where} kinematic.{key}{at} must have one row per speed "
                                     f"({len(speeds)}), got {rows!r}")
                tables.append(tuple(numbers(f"{key}{at}[{i}]", r, len(loads))
                                    for i, r in enumerate(rows)))
            if any(lo > hi for rlo, rhi in zip(tables[1], tables[0], strict=True)
                   for lo, hi in zip(rlo, rhi, strict=True)):
                raise ValueError(f"{where} kinematic: f_tan_min_mps2{at} must be <= "
                                 f"f_tan_max_mps2{at}")
            return n_max, tables[0], tables[1]

        roll = {k: table[k] for k in ROLL_PULL_KEYS if k in table}
        if roll and len(roll) < len(ROLL_PULL_KEYS):
            absent = next(k for k in ROLL_PULL_KEYS if k not in table)
            raise ValueError(f"{where} kinematic: missing key {absent!r} (roll before pull "
                             f"needs all of {', '.join(ROLL_PULL_KEYS)})")
        alts = None
        if table.get("altitude_m") is not None:
            alts = numbers("altitude_m", table["altitude_m"])
            if any(b <= a for a, b in zip(alts, alts[1:], strict=False)):
                raise ValueError(f"{where} kinematic.altitude_m must increase strictly, got "
                                 f"{list(alts)}")
            if not all(k in table for k in ROLL_PULL_KEYS):
                raise ValueError(f"{where} kinematic.altitude_m needs the roll-before-pull "
                                 f"keys ({', '.join(ROLL_PULL_KEYS)})")
            for key in ("n_max_g", "f_tan_max_mps2", "f_tan_min_mps2"):
                got = table[key]
                if not isinstance(got, list) or len(got) != len(alts):
                    size = f"{len(got)}" if isinstance(got, list) else repr(got)
                    raise ValueError(f"{where} kinematic.{key} must have one table per "
                                     f"altitude ({len(alts)}) with altitude_m, got {size}")
            per = [one_altitude(f"[{a}]", table["n_max_g"][a], table["f_tan_max_mps2"][a],
                                table["f_tan_min_mps2"][a]) for a in range(len(alts))]
            n_max, f_max, f_min = (tuple(p[i] for p in per) for i in range(3))
        else:
            n_max, f_max, f_min = one_altitude("", table["n_max_g"], table["f_tan_max_mps2"],
                                               table["f_tan_min_mps2"])
        for key, value in roll.items():
            lo, hi = ROLL_PULL_KEYS[key]
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not lo <= value <= hi):
                raise ValueError(f"{where} kinematic.{key} = {value!r} must be a number in "
                                 f"[{lo:g}, {hi:g}]")
        if roll and roll["roll_rate_at_n_max_dps"] > roll["roll_rate_dps"]:
            raise ValueError(f"{where} kinematic.roll_rate_at_n_max_dps must be <= "
                             "roll_rate_dps")
        prot = {k: table[k] for k in PROTECTION_KEYS if k in table}
        if prot and len(prot) < len(PROTECTION_KEYS):
            absent = next(k for k in PROTECTION_KEYS if k not in table)
            raise ValueError(f"{where} kinematic: missing key {absent!r} (the energy "
                             f"protection needs all of {', '.join(PROTECTION_KEYS)})")
        if prot and not roll:
            raise ValueError(f"{where} kinematic: the energy protection needs the "
                             f"roll-before-pull keys ({', '.join(ROLL_PULL_KEYS)})")
        for key, value in prot.items():
            lo, hi = PROTECTION_KEYS[key]
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not lo <= value <= hi):
                raise ValueError(f"{where} kinematic.{key} = {value!r} must be a number in "
                                 f"[{lo:g}, {hi:g}]")
        return cls(float(lag), speeds, loads, n_max, f_max, f_min,
                   **{k: float(v) for k, v in roll.items()}, altitude_m=alts,
                   **{k: float(v) for k, v in prot.items()})


#: The energy-protection keys of a ``[kinematic]`` table (:class:`KinematicEnvelope`; the
#: JSBSim autopilot's gains of the same names) and their allowed ranges (all or none).
PROTECTION_KEYS: dict[str, tuple[float, float]] = {
    "v_protect_lead_s": (0.0, 60.0),          # speed predicted this far ahead [s]
    "v_protect_band_mps": (0.1, 1000.0),      # load ceiling ramps over this above v_min
    "nz_max_at_v_min_g": (0.0, 20.0),         # ... down to this at v_min [g]
    "gamma_protect_band_mps": (0.1, 1000.0),  # climb limit ramps over this above v_min
    "gamma_max_at_v_min_deg": (-90.0, 90.0),  # ... down to this at v_min [deg]
    "gamma_recovery_time_s": (0.01, 60.0),    # above it d(gamma)/dt = -(excess) / this
    "gamma_push_rate_max_deg_s": (0.1, 360.0),  # fastest nose-down rate asked [deg/s]
}

#: The roll-before-pull keys of a ``[kinematic]`` table (:class:`KinematicEnvelope`) and
#: their allowed ranges (all given or none).
ROLL_PULL_KEYS: dict[str, tuple[float, float]] = {
    "roll_rate_dps": (1.0, 720.0),           # most roll rate at 1 g [deg/s]
    "roll_rate_at_n_max_dps": (0.0, 720.0),  # ... at n_max(v) [deg/s]
    "roll_gain_per_s": (0.1, 100.0),         # roll rate per rad of bank error [1/s]
    "roll_unload_power": (0.0, 20.0),        # unload above 1 g x cos(bank error)**power
    "nz_lag_s": (0.0, 10.0),                 # first-order lag of the load factor [s]
    "nz_rate_gps": (0.1, 1000.0),            # slew-rate limit of the load factor [g/s]
    "push_max_g": (0.0, 20.0),               # most negative load pushed, not rolled [g]
    "tangential_lag_s": (0.0, 10.0),         # first-order lag of the tangential force [s]
}


@dataclass(frozen=True)
class AircraftProfile:
    """Limits of one aircraft (SPEC §3, §4). Loaded from ``aircraft/<name>.toml``."""

    name: str = _spec()
    n_f: float = _spec(1.0, 20.0, lo_open=True)          # normal overload limit [g]
    n_g: float = _spec(1.0, 20.0, lo_open=True)          # radial (tangential) overload [g]
    v_max_mps: float = _spec(0.0, 2000.0, lo_open=True)  # maximum speed [m/s]
    v_min_mps: float = _spec(0.0, 2000.0, default=0.0)   # minimum speed [m/s]
    initial_speed_mps: float = _spec(0.0, 2000.0, default=0.0)  # 0 -> v_max
    description: str = _spec(default="")
    jsbsim: JsbsimSettings | None = None
    autopilot: dict[str, float] = field(default_factory=dict)
    kinematic: dict[str, Any] = field(default_factory=dict)  # KinematicEnvelope, if any

    def _check(self, where: str) -> None:
        if self.kinematic:
            KinematicEnvelope.from_table(self.kinematic, where)
        if self.v_min_mps > self.v_max_mps:
            raise ValueError(f"{where} v_min_mps = {self.v_min_mps:g} must be <= "
                             f"v_max_mps = {self.v_max_mps:g}")
        if self.initial_speed_mps and not (
                self.v_min_mps <= self.initial_speed_mps <= self.v_max_mps):
            raise ValueError(f"{where} initial_speed_mps = {self.initial_speed_mps:g} must be in "
                             f"[v_min_mps, v_max_mps] = [{self.v_min_mps:g}, {self.v_max_mps:g}]")

    @property
    def envelope(self) -> KinematicEnvelope | None:
        """The ``[kinematic]`` envelope (None: the paper's box)."""
        if not self.kinematic:
            return None
        return KinematicEnvelope.from_table(self.kinematic, f"aircraft '{self.name}':")

    @property
    def start_speed_mps(self) -> float:
        """Initial speed: ``initial_speed_mps`` or, when 0, ``v_max_mps`` (authors' code)."""
        return self.initial_speed_mps or self.v_max_mps


def aircraft_dirs() -> list[Path]:
    """Folders searched for aircraft profiles: the checkout's ``aircraft/``, then the copy a
    wheel installs as ``fdm_explorer/aircraft/``."""
    here = Path(__file__).resolve().parent
    return [d for d in (here.parent / "aircraft", here / "aircraft") if d.is_dir()]


def available_aircraft() -> list[str]:
    return sorted({p.stem for d in aircraft_dirs() for p in d.glob("*.toml")})


def load_aircraft(name_or_path: str | Path) -> AircraftProfile:
    """Load an aircraft profile by name (``paper-ucav``, ``f16``) or by path to a TOML file."""
    if not isinstance(name_or_path, (str, Path)):
        raise ValueError(f"aircraft must be a profile name or a TOML path, got {name_or_path!r}")
    path = Path(name_or_path)
    if path.suffix != ".toml":
        if str(name_or_path) not in available_aircraft():
            raise ValueError(f"unknown aircraft profile {str(name_or_path)!r} (available: "
                             f"{', '.join(available_aircraft())}, or the path of a .toml file)")
        path = next(d / f"{name_or_path}.toml" for d in aircraft_dirs()
                    if (d / f"{name_or_path}.toml").is_file())
    if not path.is_file():
        raise ValueError(f"aircraft profile file not found: {path}")
    table = _read_toml(path, "aircraft profile")
    table.setdefault("name", path.stem)
    return build(AircraftProfile, table, f"aircraft '{path.stem}':")


# --------------------------------------------------------------------------- scenario


@dataclass(frozen=True)
class MapConfig:
    """The Explorer map (SPEC §2): a square centred on the origin and an altitude band."""

    half_width_m: float = _spec(100.0, 1e6, default=7500.0)   # x, y in [-hw, hw]
    h_min_m: float = _spec(0.0, 1e5, default=500.0)
    h_max_m: float = _spec(0.0, 1e5, default=8000.0)
    earth_radius_m: float = _spec(1e5, 1e8, default=6_371_000.0)
    boundary: str = _spec(choices=BOUNDARY_RULES, default="clip")
    spawn_margin_m: float = _spec(0.0, 1e5, default=500.0)  # initial states keep off the faces

    def _check(self, where: str) -> None:
        if self.h_max_m <= self.h_min_m:
            raise ValueError(f"{where}.h_max_m = {self.h_max_m:g} must be > "
                             f"h_min_m = {self.h_min_m:g}")
        if 2 * self.spawn_margin_m >= min(self.width_m, self.height_m):
            raise ValueError(f"{where}.spawn_margin_m = {self.spawn_margin_m:g} leaves no room "
                             f"to place aircraft in the map (must be < half of min(width "
                             f"{self.width_m:g}, altitude band {self.height_m:g}) m)")
        corner = math.sqrt(2.0) * self.half_width_m
        if corner > MAX_CORNER_FRACTION_OF_R * self.earth_radius_m:
            limit = MAX_CORNER_FRACTION_OF_R * self.earth_radius_m / math.sqrt(2.0)
            raise ValueError(f"{where}.half_width_m = {self.half_width_m:g} is too wide for "
                             f"earth_radius_m = {self.earth_radius_m:g}: the map's corner must "
                             f"be within {MAX_CORNER_FRACTION_OF_R:g} R of its centre "
                             f"(half_width_m <= {limit:.0f})")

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

    lat_deg: float = _spec(-89.0, 89.0, default=47.0)
    lon_deg: float = _spec(-180.0, 180.0, default=8.5)
    ground_alt_m: float = _spec(-500.0, 9000.0, default=0.0)


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode length and difficulty (SPEC §7). ``tau_s`` > 0 overrides the level's cycle."""

    duration_s: float = _spec(0.0, 1e5, lo_open=True, default=400.0)
    level: int = _spec(1, 4, default=3)
    level_tau_s: dict[str, float] = field(
        default_factory=lambda: {"1": 1.0, "2": 0.8, "3": 0.4, "4": 0.2})
    tau_s: float = _spec(0.0, MAX_TAU_S, default=0.0)
    capture_distance_m: float = _spec(0.0, 1e6, lo_open=True, default=3000.0)
    success_hold_ratio: float = _spec(0.0, 1.0, default=0.9)
    initial_flight_path_max_deg: float = _spec(0.0, 89.0, default=0.0)

    def _check(self, where: str) -> None:
        keys = set(self.level_tau_s)
        if keys != set(LEVELS):
            wrong = sorted(keys - set(LEVELS)) or sorted(set(LEVELS) - keys)
            what = "unknown" if keys - set(LEVELS) else "missing"
            raise ValueError(f"{where}.level_tau_s: {what} level {wrong[0]!r} (give the cycle of "
                             f"each level {', '.join(LEVELS)}, e.g. {{ \"1\" = 1.0, ... }})")
        for key, tau in self.level_tau_s.items():
            if (isinstance(tau, bool) or not isinstance(tau, (int, float))
                    or not 0 < tau <= MAX_TAU_S):
                raise ValueError(f"{where}.level_tau_s.{key} = {tau!r} is out of range "
                                 f"(0, {MAX_TAU_S:g}] s")
        tau = self.cycle_s
        source = f"tau_s = {self.tau_s:g}" if self.tau_s > 0 else (
            f"level {self.level}: tau = {tau:g}")
        if self.duration_s < tau:
            raise ValueError(f"{where}.duration_s = {self.duration_s:g} is shorter than one "
                             f"cycle ({source} s)")
        steps = self.duration_s / tau
        if steps > MAX_EPISODE_STEPS:
            raise ValueError(f"{where}.duration_s = {self.duration_s:g} at {source} s makes "
                             f"{steps:.3g} steps per episode, more than the limit "
                             f"{MAX_EPISODE_STEPS:,} (use a larger tau or a shorter duration)")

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

    model: str = _spec(choices=TARGET_MODELS, default="random")
    speed_mps: float = _spec(0.0, 2000.0, lo_open=True, default=300.0)
    evasive_speed_mps: float = _spec(0.0, 2000.0, lo_open=True, default=200.0)
    n_f: float = _spec(1.0, 20.0, lo_open=True, default=8.0)
    n_g: float = _spec(1.0, 20.0, lo_open=True, default=8.0)
    weave_period_s: float = _spec(0.0, 1e4, lo_open=True, default=40.0)
    weave_amplitude: float = _spec(0.0, 1.0, default=0.5)
    evasive_gain: float = _spec(0.0, 100.0, default=3.0)
    # random-aircraft: the room it keeps from the map's faces (fdm_explorer/sim/targets.py)
    face_margin_m: float = _spec(0.0, 1e5, default=800.0)
    face_hysteresis_m: float = _spec(0.0, 1e5, default=300.0)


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

    observation: str = _spec(choices=OBSERVATIONS, default="paper")
    terminal_penalty: float = _spec(0.0, 1e6, default=0.0)
    boundary_shaping: str = _spec(choices=BOUNDARY_SHAPINGS, default="cycle")

    @property
    def is_paper(self) -> bool:
        """Every option at the paper's value."""
        return self == TaskConfig()


@dataclass(frozen=True)
class Scenario:
    """One complete task description; see ``fdm_explorer/scenarios/explorer.toml``."""

    name: str = _spec(default="explorer")
    aircraft: str = _spec(default="paper-ucav")
    map: MapConfig = field(default_factory=MapConfig)
    origin: OriginConfig = field(default_factory=OriginConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    task: TaskConfig = field(default_factory=TaskConfig)

    def _check(self, where: str) -> None:
        m, ep, tg = self.map, self.episode, self.target
        if ep.capture_distance_m >= m.diagonal_m:
            raise ValueError(f"{where} episode.capture_distance_m = {ep.capture_distance_m:g} "
                             f"must be < the map's diagonal {m.diagonal_m:.0f} m (map.half_width_m"
                             ", h_min_m, h_max_m): every start would be a capture")
        if tg.model == "random-aircraft":
            lat = G_MPS2 * math.sqrt(tg.n_f**2 - 1.0)
            radius = tg.speed_mps**2 / lat
            room = 2.0 * radius + tg.face_margin_m + 2.0 * tg.speed_mps * ep.cycle_s \
                + tg.face_hysteresis_m
            if room >= m.half_width_m:
                raise ValueError(
                    f"{where} the random-aircraft target needs map.half_width_m > {room:.0f} m "
                    f"(two turn radii {radius:.0f} m at target.speed_mps = {tg.speed_mps:g} "
                    f"and n_f = {tg.n_f:g}, plus face_margin_m, 2 cycles of travel and "
                    f"face_hysteresis_m), got {m.half_width_m:g} m")
            if 2.0 * tg.face_margin_m >= m.h_max_m - m.h_min_m:
                raise ValueError(
                    f"{where} target.face_margin_m = {tg.face_margin_m:g} must be under half "
                    f"the altitude band ({0.5 * (m.h_max_m - m.h_min_m):g} m): the "
                    "random-aircraft target keeps that far from the floor and the ceiling")
        if tg.model == "weave" and tg.weave_period_s < 2.0 * ep.cycle_s:
            raise ValueError(f"{where} target.weave_period_s = {tg.weave_period_s:g} must be >= "
                             f"2 cycles (2 tau = {2.0 * ep.cycle_s:g} s) or the weave is "
                             "sampled below its Nyquist rate")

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
            f"smaller tau (< {room / profile.v_max_mps:.3g} s) or a larger map")


def to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as a plain nested dict (TOML/JSON-ready)."""
    return dataclasses.asdict(obj)


def load_scenario(name_or_path: str | Path = "explorer") -> Scenario:
    """Load a scenario by name (files in ``fdm_explorer/scenarios``) or by path."""
    if not isinstance(name_or_path, (str, Path)):
        raise ValueError(f"scenario must be a name or a TOML path, got {name_or_path!r}")
    path = Path(name_or_path)
    if path.suffix != ".toml":
        folder = Path(__file__).resolve().parent / "scenarios"
        avail = sorted(p.stem for p in folder.glob("*.toml"))
        if str(name_or_path) not in avail:
            raise ValueError(f"unknown scenario {str(name_or_path)!r} (available: "
                             f"{', '.join(avail)}, or the path of a .toml file)")
        path = folder / f"{name_or_path}.toml"
    if not path.is_file():
        raise ValueError(f"scenario file not found: {path}")
    table = _read_toml(path, "scenario")
    table.setdefault("name", path.stem)
    return build(Scenario, table, f"scenario '{table['name']}':")
