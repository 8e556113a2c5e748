"""The MAVLink parameter protocol of the vehicle: PARAM_REQUEST_LIST, _READ and PARAM_SET.

The parameters (:func:`vehicle_params`) are the scenario's main settings, read-only, the
pace measured (``SIM_PACE``, read-only), and the two a ground station may set,
``SIM_SPEED`` and ``OFFB_TIMEOUT``. Every parameter
travels as ``MAV_PARAM_TYPE_REAL32`` holding its value (``MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT``
only): an integer-valued one (``SCN_LEVEL``) is the float32 that holds that integer
exactly (3 is 3.0), so a bytewise decoder (MAVSDK, QGroundControl on PX4) and a C-cast
one (MAVProxy) read the same number, as on vehicles that keep every parameter a float.

A set is answered with the PARAM_VALUE in force and, when refused, a STATUSTEXT naming
the problem (read-only, out of range, not an integer, a type other than REAL32): a
client can tell a refusal from a time-out. A set of an unknown parameter has no value
to echo: a STATUSTEXT and a PARAM_ERROR (``MAV_PARAM_ERROR_DOES_NOT_EXIST``) answer it.
A read of an unknown parameter is logged and left unanswered (as PX4 and ArduPilot do).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.ground.mavlink import dialect
from fdm_explorer.ground.mavlink.messages import ascii_bytes

#: A sender's PARAM_REQUEST_LIST is answered at most once per this many seconds [wall
#: clock]: each answer is one PARAM_VALUE per parameter, so a flood would amplify.
PARAM_LIST_EVERY_S = 1.0
#: Slowest pace ``SIM_SPEED`` may set (times real time; 0 is as fast as it goes).
MIN_SPEED = 1e-3
#: Largest integer a float32 holds exactly (and all below it): an integer-valued
#: parameter's bound.
FLOAT32_EXACT_INT = 2**24


@dataclass
class Param:
    """One vehicle parameter (MAVLink param protocol; every value travels as REAL32,
    ``integer`` ones as the float32 holding the integer exactly)."""

    name: str
    value: float
    read_only: bool = True
    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False
    doc: str = ""

    def __post_init__(self) -> None:
        if self.integer and not (
            float(self.value).is_integer() and abs(self.value) <= FLOAT32_EXACT_INT
        ):
            raise ValueError(
                f"parameter {self.name} = {self.value!r} must be an integer "
                f"of at most {FLOAT32_EXACT_INT} in magnitude (float32-exact)"
            )

    @property
    def param_type(self) -> int:
        """``MAV_PARAM_TYPE_REAL32``, integer-valued parameters included."""
        return dialect().MAV_PARAM_TYPE_REAL32


def vehicle_params(
    scenario: Scenario,
    profile: AircraftProfile,
    dynamics: str,
    *,
    speed: float,
    offboard_timeout_s: float,
) -> list[Param]:
    """The parameters a ground station sees: the scenario's main settings, read-only
    (changing them mid-episode would change the task under the policy), and the two a
    ground station may set: ``SIM_SPEED`` (times real time, 0 = as fast as it goes) and
    ``OFFB_TIMEOUT`` (offboard setpoint timeout [s])."""
    ep, m, o = scenario.episode, scenario.map, scenario.origin
    ro = [
        ("SCN_LEVEL", ep.level, True, "difficulty level"),
        ("SCN_TAU_S", ep.cycle_s, False, "agent cycle [s]"),
        ("SCN_DURATION_S", ep.duration_s, False, "episode length [s]"),
        ("SCN_CAPTURE_M", ep.capture_distance_m, False, "capture distance [m]"),
        ("SCN_DYN_JSBSIM", 1 if dynamics == "jsbsim" else 0, True, "1: JSBSim, 0: kinematic"),
        ("MAP_HALF_W_M", m.half_width_m, False, "map half width [m]"),
        ("MAP_H_MIN_M", m.h_min_m, False, "lowest height [m]"),
        ("MAP_H_MAX_M", m.h_max_m, False, "highest height [m]"),
        ("TGT_SPEED_MPS", scenario.target.speed_mps, False, "target speed [m/s]"),
        ("AC_NF", profile.n_f, False, "normal overload limit [g]"),
        ("AC_NG", profile.n_g, False, "tangential overload limit [g]"),
        ("AC_VMIN_MPS", profile.v_min_mps, False, "lowest speed [m/s]"),
        ("AC_VMAX_MPS", profile.v_max_mps, False, "highest speed [m/s]"),
        ("ORIGIN_LAT_DEG", o.lat_deg, False, "origin latitude [deg]"),
        ("ORIGIN_LON_DEG", o.lon_deg, False, "origin longitude [deg]"),
        ("ORIGIN_ALT_M", o.ground_alt_m, False, "origin ground altitude [m]"),
    ]
    params = [Param(n, float(v), True, integer=i, doc=d) for n, v, i, d in ro]
    params.append(
        Param(
            "SIM_SPEED",
            0.0 if math.isinf(speed) else float(speed),
            False,
            0.0,
            1e6,
            doc="times real time, 0 = as fast as it goes",
        )
    )
    params.append(
        Param(
            "OFFB_TIMEOUT",
            float(offboard_timeout_s),
            False,
            0.05,
            3600.0,
            doc="offboard setpoint timeout [s of wall clock]",
        )
    )
    params.append(pace_param())
    return params


def pace_param() -> Param:
    """``SIM_PACE``: the pace flown [times real time], measured over the last seconds of
    wall clock (:class:`~fdm_explorer.ground.live.PaceMeter`), read-only; 0 until
    measured."""
    return Param("SIM_PACE", 0.0, True, doc="pace flown, times real time (measured; 0: not yet)")


def param_value(params: list[Param], k: int) -> Any:
    """PARAM_VALUE of parameter ``k`` of ``params`` (its index and the count)."""
    p = params[k]
    return dialect().MAVLink_param_value_message(
        ascii_bytes(p.name), float(p.value), p.param_type, len(params), k
    )


def refusal(p: Param, value: float, param_type: int | None = None) -> str | None:
    """Why ``p`` may not be set to ``value`` sent as type ``param_type`` (a
    ``MAV_PARAM_TYPE``; None: not checked) (one line), None if it may."""
    mav = dialect()
    if p.read_only:
        return f"{p.name} is read-only during a run"
    if param_type is not None and param_type != mav.MAV_PARAM_TYPE_REAL32:
        return (
            f"{p.name} is REAL32 (type {mav.MAV_PARAM_TYPE_REAL32}): PARAM_SET of type "
            f"{param_type} refused"
        )
    if not (math.isfinite(value) and p.lo <= value <= p.hi) or (
        p.name == "SIM_SPEED" and 0.0 < value < MIN_SPEED
    ):
        allowed = (
            f"0 or {MIN_SPEED:g} to {p.hi:g}" if p.name == "SIM_SPEED" else f"{p.lo:g} to {p.hi:g}"
        )
        return f"{p.name} = {value:g} refused: allowed {allowed}"
    if p.integer and not float(value).is_integer():
        return f"{p.name} = {value:g} refused: an integer is needed"
    return None


class ParamProtocol:
    """The parameter protocol over ``params``.

    Args:
        params: the vehicle's parameters (values change in place on a set).
        send: sends one message.
        statustext: ``statustext(text, severity, key)`` tells the ground station
            (rate-limited by ``key``).
        on_log: where log lines go.
        on_set: called with the parameter after a set was accepted.
    """

    def __init__(
        self,
        params: list[Param],
        send: Callable[[Any], None],
        statustext: Callable[[str, int, str], None],
        on_log: Callable[[str], None],
        on_set: Callable[[Param], None],
    ) -> None:
        self.params = params
        self._index = {p.name: k for k, p in enumerate(params)}
        self._send = send
        self._statustext = statustext
        self._log = on_log
        self._on_set = on_set

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types answered, by name, and their handlers."""
        return {
            "PARAM_REQUEST_LIST": self.on_request_list,
            "PARAM_REQUEST_READ": self.on_request_read,
            "PARAM_SET": self.on_set,
        }

    def index(self, name: str) -> int:
        """The index of parameter ``name`` (``KeyError`` if there is none)."""
        return self._index[name]

    def value(self, name: str) -> float:
        """The value in force of parameter ``name`` (``KeyError`` if there is none)."""
        return self.params[self._index[name]].value

    def on_request_list(self, msg: Any) -> None:
        """Every parameter, in index order."""
        for k in range(len(self.params)):
            self._send(param_value(self.params, k))

    def on_request_read(self, msg: Any) -> None:
        """One parameter, by index (``param_index >= 0``) or by name."""
        k = msg.param_index if msg.param_index >= 0 else self._index.get(msg.param_id)
        if k is None or not 0 <= k < len(self.params):
            self._log(
                f"PARAM_REQUEST_READ of unknown parameter {msg.param_id!r} "
                f"(index {msg.param_index}) ignored"
            )
            return
        self._send(param_value(self.params, k))

    def on_set(self, msg: Any) -> None:
        """Set a writable parameter within its range; echo the value in force."""
        mav = dialect()
        warn = mav.MAV_SEVERITY_WARNING
        k = self._index.get(msg.param_id)
        if k is None:
            self._statustext(f"PARAM_SET: no parameter {msg.param_id}", warn, "param-unknown")
            self._send(
                mav.MAVLink_param_error_message(
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                    ascii_bytes(msg.param_id),
                    -1,
                    mav.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                )
            )
            return
        p = self.params[k]
        value = float(msg.param_value)
        why = refusal(p, value, msg.param_type)
        if why is not None:
            kind = (
                "ro" if p.read_only else "type" if "PARAM_SET of type" in why else "value"
            )  # (one STATUSTEXT key per kind of refusal)
            self._statustext(why, warn, f"param-{kind}-{p.name}")
        else:
            p.value = value
            self._log(f"parameter {p.name} set to {value:g}")
            self._on_set(p)
        self._send(param_value(self.params, k))  # echoed: the value now in force
