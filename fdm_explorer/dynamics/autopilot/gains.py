"""The autopilot's gains and limits: every value from the aircraft profile's
``[autopilot]`` table, each field with its allowed range (an interval string whose bounds
may be symbols in the profile's ``n_f``), checked by :meth:`AutopilotGains.from_mapping`
with one-line errors."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

#: Symbolic bounds of a gain range, resolved with the profile's normal overload limit n_f [g].
RANGE_SYMBOLS: dict[str, Callable[[float], float]] = {"n_f - 1": lambda n_f: n_f - 1.0}


def gain(interval: str) -> Any:
    """A gain field with its allowed range, e.g. ``"(0, inf)"``: ``(``/``)`` open, ``[``/``]``
    closed; a bound may be a symbol of ``RANGE_SYMBOLS``."""
    return field(metadata={"range": interval})


def bounds(interval: str, n_f: float | None) -> tuple[float, float, bool, bool]:
    """``(lo, hi, lo_open, hi_open)`` of a gain range; a symbolic bound without ``n_f`` is
    not checked (an infinite bound)."""
    lo_s, hi_s = (t.strip() for t in interval[1:-1].split(","))

    def value(tok: str, unbounded: float) -> float:
        if tok in RANGE_SYMBOLS:
            return unbounded if n_f is None else RANGE_SYMBOLS[tok](n_f)
        return float(tok)

    return (value(lo_s, -math.inf), value(hi_s, math.inf), interval[0] == "(",
            interval[-1] == ")")


@dataclass(frozen=True)
class AutopilotGains:
    """Autopilot gains and limits (all from the profile's ``[autopilot]`` table).

    Control surface commands are JSBSim normalised commands in [-1, 1] (throttle [0, 1]).
    Each field's allowed range (``(``/``)`` open, ``[``/``]`` closed) is in its ``gain``;
    :meth:`from_mapping` checks them. A zero time constant, knee or band, which the laws
    divide by, is outside its range.
    """

    #: aileron cmd (a roll-rate demand in the F-16 FBW) per rad of bank error
    bank_kp_per_rad: float = gain("(0, inf)")
    #: |aileron cmd| limit at |nz| = n_f (1 at 1 g, linear between)
    aileron_max_at_nf: float = gain("(0, 1]")
    #: |aileron cmd| limit per g of headroom under the g-limit (roll surfaces' own lift) ...
    aileron_per_g_headroom: float = gain("(0, inf)")
    #: ... while the headroom is below this [g] (the lift of fully deflected roll surfaces)
    aileron_free_above_headroom_g: float = gain("[0, inf)")
    #: elevator cmd (nose-up positive here) per g of nz error
    nz_kp_per_g: float = gain("[0, inf)")
    #: elevator integrator gain per (g s)
    nz_ki_per_g_s: float = gain("[0, inf)")
    #: nz_kp/nz_ki hold at this dynamic pressure [Pa]; scaled by qref/q
    nz_gain_ref_qbar_pa: float = gain("(0, inf)")
    #: above this dynamic pressure nz_kp falls faster than 1/q [Pa]
    nz_kp_knee_qbar_pa: float = gain("(0, inf)")
    #: ... as (qref/knee) (knee/q)**power (see schedule)
    nz_gain_scale_power: float = gain("[1, inf)")
    #: lower clamp of the qref/q gain scale (high speed); at most nz_gain_scale_max
    nz_gain_scale_min: float = gain("(0, inf)")
    #: upper clamp of the qref/q gain scale (low speed)
    nz_gain_scale_max: float = gain("(0, inf)")
    #: elevator feed-forward per g of nz target above 1 g
    nz_ff_per_g: float = gain("[0, inf)")
    #: |elevator integrator| limit [normalised elevator cmd]
    nz_integrator_limit: float = gain("[0, 1]")
    #: nz target ceiling is n_f - nz_margin_g (room for loop overshoot) [g]
    nz_margin_g: float = gain("[0, n_f - 1]")
    #: most negative nz target [g]; larger downward forces roll inverted
    nz_min_g: float = gain("(-inf, 0]")
    #: slew-rate limit of the nz reference [g/s]
    nz_target_rate_g_per_s: float = gain("(0, inf)")
    #: g-limiter acts when predicted |nz| passes n_f - this margin [g]
    nz_limit_margin_g: float = gain("[0, n_f - 1]")
    #: predicted nz = nz + lead * d(nz)/dt [s]
    nz_limit_lead_s: float = gain("[0, inf)")
    #: ... + this x (V q / g - nz) when positive: the load the pitch rate still builds [-]
    nz_limit_q_lead_s: float = gain("[0, inf)")
    #: nose-down elevator per g of predicted excess (scheduled)
    nz_limit_gain_per_g: float = gain("[0, inf)")
    #: time constant of the first-order filter on d(nz)/dt [s] (0: unfiltered)
    nz_rate_filter_s: float = gain("[0, inf)")
    #: while rolling, nz target above 1 g x cos(bank error)**power (0: no unloading)
    roll_unload_power: float = gain("[0, inf)")
    #: |f_perp| below this [g]: bank target is held (direction undefined)
    bank_hold_below_g: float = gain("[0, inf)")
    #: |flight-path angle| above this: vertical mode [deg]
    vertical_above_gamma_deg: float = gain("(0, 90]")
    #: vertical mode: part of the roll error taken per agent step
    vertical_roll_fraction: float = gain("(0, 1]")
    #: rudder cmd per rad of sideslip (<= 0: JSBSim's rudder sign)
    beta_kp_per_rad: float = gain("(-inf, 0]")
    #: throttle cmd per m/s of speed error
    speed_kp_per_mps: float = gain("[0, inf)")
    #: throttle integrator gain per (m/s s)
    speed_ki_per_mps_s: float = gain("[0, inf)")
    #: speed reference stays within this of the actual speed [m/s]
    speed_ref_window_mps: float = gain("(0, inf)")
    #: speed brake out when speed error < -this [m/s]
    speedbrake_below_error_mps: float = gain("[0, inf)")
    #: speed brake only while the nz reference is below this [g] (its lift kicks nz up)
    speedbrake_max_nz_g: float = gain("(0, inf)")
    #: speed reference kept in [v_min + m, v_max - m] [m/s]
    speed_ref_margin_mps: float = gain("[0, inf)")
    #: nz ceiling ramps down over [v_min, v_min + band] [m/s]
    v_protect_band_mps: float = gain("(0, inf)")
    #: nz ceiling at (and below) v_min [g]
    nz_max_at_v_min_g: float = gain("[0, inf)")
    #: protections use v + lead * min(dv/dt, 0), dv/dt measured [s]
    v_protect_lead_s: float = gain("[0, inf)")
    #: climb limit ramps over [v_min, v_min + band] [m/s]
    gamma_protect_band_mps: float = gain("(0, inf)")
    #: flight-path angle limit at (and below) v_min [deg]
    gamma_max_at_v_min_deg: float = gain("[-90, 90]")
    #: above the limit: d(gamma)/dt = -(gamma - limit) / this [s]
    gamma_recovery_time_s: float = gain("(0, inf)")
    #: fastest nose-down d(gamma)/dt the protection asks [deg/s]
    gamma_push_rate_max_deg_s: float = gain("(0, inf)")

    @classmethod
    def from_mapping(cls, d: Mapping[str, float], profile_name: str = "f16", *,
                     n_f: float | None = None) -> AutopilotGains:
        """Validate a raw ``[autopilot]`` table.

        Raises a one-line ValueError on an unknown, missing or non-finite gain, or one
        outside its range (the field's ``gain``; bounds in ``n_f`` [g], the profile's
        normal overload limit, are checked when it is given).
        """
        known = [f.name for f in dataclasses.fields(cls)]
        where = f"aircraft profile {profile_name!r}"
        for key in d:
            if key not in known:
                raise ValueError(
                    f"{where}: unknown autopilot gain {key!r} (known: {', '.join(known)})"
                )
        missing = [k for k in known if k not in d]
        if missing:
            raise ValueError(f"{where}: missing autopilot gain(s) {', '.join(missing)}")
        values: dict[str, float] = {}
        for f in dataclasses.fields(cls):
            key, raw, interval = f.name, d[f.name], f.metadata["range"]
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise ValueError(f"{where}: autopilot gain {key!r} must be a number in "
                                 f"{interval}, got {raw!r}")
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError(f"{where}: autopilot gain {key!r} must be finite, got {raw!r}")
            lo, hi, lo_open, hi_open = bounds(interval, n_f)
            if (value <= lo if lo_open else value < lo) or (value >= hi if hi_open else value > hi):
                resolved = "" if n_f is None or "n_f" not in interval else (
                    f" = [{lo:g}, {hi:g}] for n_f = {n_f:g}")
                raise ValueError(f"{where}: autopilot gain {key!r} = {value:g} is out of "
                                 f"range {interval}{resolved}")
            values[key] = value
        gains = cls(**values)
        if gains.nz_gain_scale_min > gains.nz_gain_scale_max:
            raise ValueError(f"{where}: autopilot gain 'nz_gain_scale_min' = "
                             f"{gains.nz_gain_scale_min:g} must be <= nz_gain_scale_max = "
                             f"{gains.nz_gain_scale_max:g}")
        return gains
