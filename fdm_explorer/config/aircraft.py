"""Aircraft profiles (``aircraft/*.toml``): the overload limits and speeds every back end
flies to, the JSBSim model and the kinematic twin's envelope."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdm_explorer.config.schema import build, read_toml, spec

# --------------------------------------------------------------------------- aircraft


@dataclass(frozen=True)
class JsbsimSettings:
    """Which JSBSim model flies this profile, and at what rate."""

    model: str = spec()
    fdm_rate_hz: float = spec(1.0, 10_000.0, default=120.0)
    # highest start altitude above mean sea level [m]; 0: none (the back end's own limit)
    ceiling_m: float = spec(0.0, 1e5, default=0.0)


@dataclass(frozen=True)
class KinematicEnvelope:
    """A point mass's real envelope (the ``[kinematic]`` table of a profile, e.g. the F-16's
    kinematic twin ``f16-twin``), applied by the kinematic back end to every command.

    The tangential specific force is limited to ``[f_tan_min(v, n), f_tan_max(v, n)]``
    [m/s^2] (bilinear in speed and load factor) and the load factor to ``n_max(v)`` [g],
    instead of the paper's box; the response follows through ``response_lag_s`` [s]. Optional
    groups, all keys or none: roll before pull (:data:`ROLL_PULL_KEYS`), tables per altitude
    (``altitude_m``) and the autopilot's energy protection (:data:`PROTECTION_KEYS`). Each
    key's meaning is in docs/f16-task.md ("The F-16's kinematic twin against JSBSim")."""

    response_lag_s: float
    speed_mps: tuple[float, ...]
    load_g: tuple[float, ...]
    n_max_g: tuple  # one per speed ([altitude][speed] with altitude_m)
    f_tan_max_mps2: tuple  # [speed][load] ([altitude][speed][load] with altitude_m)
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
            raise ValueError(
                f"{where} kinematic: unknown key {unknown[0]!r} (known: {', '.join(names)})"
            )
        missing = [
            k
            for k in names
            if k not in table
            and k not in ROLL_PULL_KEYS
            and k not in PROTECTION_KEYS
            and k != "altitude_m"
        ]
        if missing:
            raise ValueError(f"{where} kinematic: missing key {missing[0]!r}")
        lag = table["response_lag_s"]
        if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not 0 <= lag <= 10:
            raise ValueError(
                f"{where} kinematic.response_lag_s = {lag!r} must be a number in [0, 10] s"
            )
        speeds = _numbers(where, "speed_mps", table["speed_mps"])
        loads = _numbers(where, "load_g", table["load_g"])
        for key, grid in (("speed_mps", speeds), ("load_g", loads)):
            _increasing(where, key, grid)
        roll = _group(where, table, ROLL_PULL_KEYS, "roll before pull")
        alts, (n_max, f_max, f_min) = _envelope_tables(where, table, speeds, loads)
        if roll and roll["roll_rate_at_n_max_dps"] > roll["roll_rate_dps"]:
            raise ValueError(f"{where} kinematic.roll_rate_at_n_max_dps must be <= roll_rate_dps")
        prot = _group(where, table, PROTECTION_KEYS, "the energy protection")
        if prot and not roll:
            raise ValueError(
                f"{where} kinematic: the energy protection needs the "
                f"roll-before-pull keys ({', '.join(ROLL_PULL_KEYS)})"
            )
        return cls(float(lag), speeds, loads, n_max, f_max, f_min, **roll, altitude_m=alts, **prot)


#: The energy-protection keys of a ``[kinematic]`` table (:class:`KinematicEnvelope`; the
#: JSBSim autopilot's gains of the same names) and their allowed ranges (all or none).
PROTECTION_KEYS: dict[str, tuple[float, float]] = {
    "v_protect_lead_s": (0.0, 60.0),  # speed predicted this far ahead [s]
    "v_protect_band_mps": (0.1, 1000.0),  # load ceiling ramps over this above v_min
    "nz_max_at_v_min_g": (0.0, 20.0),  # ... down to this at v_min [g]
    "gamma_protect_band_mps": (0.1, 1000.0),  # climb limit ramps over this above v_min
    "gamma_max_at_v_min_deg": (-90.0, 90.0),  # ... down to this at v_min [deg]
    "gamma_recovery_time_s": (0.01, 60.0),  # above it d(gamma)/dt = -(excess) / this
    "gamma_push_rate_max_deg_s": (0.1, 360.0),  # fastest nose-down rate asked [deg/s]
}

#: The roll-before-pull keys of a ``[kinematic]`` table (:class:`KinematicEnvelope`) and
#: their allowed ranges (all given or none).
ROLL_PULL_KEYS: dict[str, tuple[float, float]] = {
    "roll_rate_dps": (1.0, 720.0),  # most roll rate at 1 g [deg/s]
    "roll_rate_at_n_max_dps": (0.0, 720.0),  # ... at n_max(v) [deg/s]
    "roll_gain_per_s": (0.1, 100.0),  # roll rate per rad of bank error [1/s]
    "roll_unload_power": (0.0, 20.0),  # unload above 1 g x cos(bank error)**power
    "nz_lag_s": (0.0, 10.0),  # first-order lag of the load factor [s]
    "nz_rate_gps": (0.1, 1000.0),  # slew-rate limit of the load factor [g/s]
    "push_max_g": (0.0, 20.0),  # most negative load pushed, not rolled [g]
    "tangential_lag_s": (0.0, 10.0),  # first-order lag of the tangential force [s]
}


@dataclass(frozen=True)
class AircraftProfile:
    """Limits of one aircraft (SPEC §3, §4). Loaded from ``aircraft/<name>.toml``."""

    name: str = spec()
    n_f: float = spec(1.0, 20.0, lo_open=True)  # normal overload limit [g]
    n_g: float = spec(1.0, 20.0, lo_open=True)  # radial (tangential) overload [g]
    v_max_mps: float = spec(0.0, 2000.0, lo_open=True)  # maximum speed [m/s]
    v_min_mps: float = spec(0.0, 2000.0, default=0.0)  # minimum speed [m/s]
    initial_speed_mps: float = spec(0.0, 2000.0, default=0.0)  # 0 -> v_max
    description: str = spec(default="")
    jsbsim: JsbsimSettings | None = None
    autopilot: dict[str, float] = field(default_factory=dict)
    kinematic: dict[str, Any] = field(default_factory=dict)  # KinematicEnvelope, if any

    def _check(self, where: str) -> None:
        if self.kinematic:
            KinematicEnvelope.from_table(self.kinematic, where)
        if self.v_min_mps > self.v_max_mps:
            raise ValueError(
                f"{where} v_min_mps = {self.v_min_mps:g} must be <= v_max_mps = {self.v_max_mps:g}"
            )
        if self.initial_speed_mps and not (
            self.v_min_mps <= self.initial_speed_mps <= self.v_max_mps
        ):
            raise ValueError(
                f"{where} initial_speed_mps = {self.initial_speed_mps:g} must be in "
                f"[v_min_mps, v_max_mps] = [{self.v_min_mps:g}, {self.v_max_mps:g}]"
            )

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
    here = Path(__file__).resolve().parents[1]  # fdm_explorer/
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
            raise ValueError(
                f"unknown aircraft profile {str(name_or_path)!r} (available: "
                f"{', '.join(available_aircraft())}, or the path of a .toml file)"
            )
        path = next(
            d / f"{name_or_path}.toml"
            for d in aircraft_dirs()
            if (d / f"{name_or_path}.toml").is_file()
        )
    if not path.is_file():
        raise ValueError(f"aircraft profile file not found: {path}")
    table = read_toml(path, "aircraft profile")
    table.setdefault("name", path.stem)
    return build(AircraftProfile, table, f"aircraft '{path.stem}':")


# ----------------------------------------------------------- the [kinematic] table's parts


def _numbers(where: str, key: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    """``value`` as a non-empty list of finite numbers (of ``length`` when given)."""
    ok = isinstance(value, list) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value
    )
    if not ok or not value or (length is not None and len(value) != length):
        size = f"{length} " if length is not None else ""
        raise ValueError(
            f"{where} kinematic.{key} must be a list of {size}finite numbers, got {value!r}"
        )
    return tuple(float(x) for x in value)


def _increasing(where: str, key: str, grid: tuple[float, ...]) -> None:
    if any(b <= a for a, b in zip(grid, grid[1:], strict=False)):
        raise ValueError(f"{where} kinematic.{key} must increase strictly, got {list(grid)}")


def _one_altitude(
    where: str,
    at: str,
    speeds: tuple[float, ...],
    loads: tuple[float, ...],
    n_max_row: Any,
    f_max: Any,
    f_min: Any,
) -> tuple:
    """n_max(v) and the two [speed][load] tables at one altitude (``at``: the index the
    keys are named with, "" without altitudes)."""
    n_max = _numbers(where, f"n_max_g{at}", n_max_row, len(speeds))
    tables = []
    for key, rows in (("f_tan_max_mps2", f_max), ("f_tan_min_mps2", f_min)):
        if not isinstance(rows, list) or len(rows) != len(speeds):
            raise ValueError(
                f"{where} kinematic.{key}{at} must have one row per speed "
                f"({len(speeds)}), got {rows!r}"
            )
        tables.append(
            tuple(_numbers(where, f"{key}{at}[{i}]", r, len(loads)) for i, r in enumerate(rows))
        )
    if any(
        lo > hi
        for rlo, rhi in zip(tables[1], tables[0], strict=True)
        for lo, hi in zip(rlo, rhi, strict=True)
    ):
        raise ValueError(f"{where} kinematic: f_tan_min_mps2{at} must be <= f_tan_max_mps2{at}")
    return n_max, tables[0], tables[1]


def _envelope_tables(
    where: str, table: Mapping[str, Any], speeds: tuple[float, ...], loads: tuple[float, ...]
) -> tuple[tuple[float, ...] | None, tuple]:
    """``(altitudes or None, (n_max, f_tan_max, f_tan_min))``: one set of tables, or one
    per altitude of ``altitude_m`` (which needs the roll-before-pull keys)."""
    if table.get("altitude_m") is None:
        return None, _one_altitude(
            where,
            "",
            speeds,
            loads,
            table["n_max_g"],
            table["f_tan_max_mps2"],
            table["f_tan_min_mps2"],
        )
    alts = _numbers(where, "altitude_m", table["altitude_m"])
    _increasing(where, "altitude_m", alts)
    if not all(k in table for k in ROLL_PULL_KEYS):
        raise ValueError(
            f"{where} kinematic.altitude_m needs the roll-before-pull "
            f"keys ({', '.join(ROLL_PULL_KEYS)})"
        )
    for key in ("n_max_g", "f_tan_max_mps2", "f_tan_min_mps2"):
        got = table[key]
        if not isinstance(got, list) or len(got) != len(alts):
            size = f"{len(got)}" if isinstance(got, list) else repr(got)
            raise ValueError(
                f"{where} kinematic.{key} must have one table per "
                f"altitude ({len(alts)}) with altitude_m, got {size}"
            )
    per = [
        _one_altitude(
            where,
            f"[{a}]",
            speeds,
            loads,
            table["n_max_g"][a],
            table["f_tan_max_mps2"][a],
            table["f_tan_min_mps2"][a],
        )
        for a in range(len(alts))
    ]
    return alts, tuple(tuple(p[i] for p in per) for i in range(3))


def _group(
    where: str, table: Mapping[str, Any], keys: Mapping[str, tuple[float, float]], what: str
) -> dict[str, float]:
    """The optional keys of one feature (``keys``: name -> allowed [lo, hi]): all of them
    (as floats) or none."""
    got = {k: table[k] for k in keys if k in table}
    if got and len(got) < len(keys):
        absent = next(k for k in keys if k not in table)
        raise ValueError(
            f"{where} kinematic: missing key {absent!r} ({what} needs all of {', '.join(keys)})"
        )
    for key, value in got.items():
        lo, hi = keys[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
            raise ValueError(
                f"{where} kinematic.{key} = {value!r} must be a number in [{lo:g}, {hi:g}]"
            )
    return {k: float(v) for k, v in got.items()}
