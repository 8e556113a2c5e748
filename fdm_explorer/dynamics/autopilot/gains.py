"""The autopilot's gains and limits: every value from the aircraft profile's
``[autopilot]`` table, each field with its allowed range (an interval string whose bounds
may be symbols in the profile's ``n_f``), checked by :meth:`AutopilotGains.from_mapping`
with one-line errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from fdm_explorer.config.schema import check_value, interval


@dataclass(frozen=True)
class AutopilotGains:
    """Autopilot gains and limits (all from the profile's ``[autopilot]`` table).

    Control surface commands are JSBSim normalised commands in [-1, 1] (throttle [0, 1]).
    Each field's allowed range (``(``/``)`` open, ``[``/``]`` closed) is in its ``interval``
    (the configuration's one schema, :mod:`fdm_explorer.config.schema`);
    :meth:`from_mapping` checks them. A zero time constant, knee or band, which the laws
    divide by, is outside its range.
    """

    #: aileron cmd (a roll-rate demand in the F-16 FBW) per rad of bank error
    bank_kp_per_rad: float = interval("(0, inf)")
    #: |aileron cmd| limit at |nz| = n_f (1 at 1 g, linear between)
    aileron_max_at_nf: float = interval("(0, 1]")
    #: |aileron cmd| limit per g of headroom under the g-limit (roll surfaces' own lift) ...
    aileron_per_g_headroom: float = interval("(0, inf)")
    #: ... while the headroom is below this [g] (the lift of fully deflected roll surfaces)
    aileron_free_above_headroom_g: float = interval("[0, inf)")
    #: that headroom limit falls at once but comes back at most this fast [1/s]
    aileron_recovery_per_s: float = interval("(0, inf)")
    #: elevator cmd (nose-up positive here) per g of nz error
    nz_kp_per_g: float = interval("[0, inf)")
    #: elevator integrator gain per (g s)
    nz_ki_per_g_s: float = interval("[0, inf)")
    #: nz_kp/nz_ki hold at this dynamic pressure [Pa]; scaled by qref/q
    nz_gain_ref_qbar_pa: float = interval("(0, inf)")
    #: above this dynamic pressure nz_kp falls faster than 1/q [Pa]
    nz_kp_knee_qbar_pa: float = interval("(0, inf)")
    #: ... as (qref/knee) (knee/q)**power (see schedule)
    nz_gain_scale_power: float = interval("[1, inf)")
    #: lower clamp of the qref/q gain scale (high speed); at most nz_gain_scale_max
    nz_gain_scale_min: float = interval("(0, inf)")
    #: upper clamp of the qref/q gain scale (low speed)
    nz_gain_scale_max: float = interval("(0, inf)")
    #: elevator feed-forward per g of nz target above 1 g
    nz_ff_per_g: float = interval("[0, inf)")
    #: |elevator integrator| limit [normalised elevator cmd]
    nz_integrator_limit: float = interval("[0, 1]")
    #: nz target ceiling is n_f - nz_margin_g (room for loop overshoot) [g]
    nz_margin_g: float = interval("[0, n_f - 1]")
    #: most negative nz target [g]; larger downward forces roll inverted
    nz_min_g: float = interval("(-inf, 0]")
    #: slew-rate limit of the nz reference [g/s]
    nz_target_rate_g_per_s: float = interval("(0, inf)")
    #: g-limiter acts when predicted |nz| passes n_f - this margin [g]
    nz_limit_margin_g: float = interval("[0, n_f - 1]")
    #: predicted nz = nz + lead * d(nz)/dt [s]
    nz_limit_lead_s: float = interval("[0, inf)")
    #: ... + this x (V q / g - nz) when positive: the load the pitch rate still builds [-]
    nz_limit_q_lead_s: float = interval("[0, inf)")
    #: nose-down elevator per g of predicted excess (scheduled)
    nz_limit_gain_per_g: float = interval("[0, inf)")
    #: time constant of the first-order filter on d(nz)/dt [s] (0: unfiltered)
    nz_rate_filter_s: float = interval("[0, inf)")
    #: while rolling, nz target above 1 g x cos(bank error)**power (0: no unloading)
    roll_unload_power: float = interval("[0, inf)")
    #: |f_perp| below this [g]: bank target is held (direction undefined)
    bank_hold_below_g: float = interval("[0, inf)")
    #: |flight-path angle| above this: vertical mode [deg]
    vertical_above_gamma_deg: float = interval("(0, 90]")
    #: vertical mode: part of the roll error taken per agent step
    vertical_roll_fraction: float = interval("(0, 1]")
    #: rudder cmd per rad of sideslip (<= 0: JSBSim's rudder sign)
    beta_kp_per_rad: float = interval("(-inf, 0]")
    #: throttle cmd per m/s of speed error
    speed_kp_per_mps: float = interval("[0, inf)")
    #: throttle integrator gain per (m/s s)
    speed_ki_per_mps_s: float = interval("[0, inf)")
    #: speed reference stays within this of the actual speed [m/s]
    speed_ref_window_mps: float = interval("(0, inf)")
    #: speed brake out when speed error < -this [m/s]
    speedbrake_below_error_mps: float = interval("[0, inf)")
    #: speed brake only while the nz reference is below this [g] (its lift kicks nz up)
    speedbrake_max_nz_g: float = interval("(0, inf)")
    #: speed reference kept in [v_min + m, v_max - m] [m/s]
    speed_ref_margin_mps: float = interval("[0, inf)")
    #: nz ceiling ramps down over [v_min, v_min + band] [m/s]
    v_protect_band_mps: float = interval("(0, inf)")
    #: nz ceiling at (and below) v_min [g]
    nz_max_at_v_min_g: float = interval("[0, inf)")
    #: protections use v + lead * min(dv/dt, 0), dv/dt measured [s]
    v_protect_lead_s: float = interval("[0, inf)")
    #: climb limit ramps over [v_min, v_min + band] [m/s]
    gamma_protect_band_mps: float = interval("(0, inf)")
    #: flight-path angle limit at (and below) v_min [deg]
    gamma_max_at_v_min_deg: float = interval("[-90, 90]")
    #: above the limit: d(gamma)/dt = -(gamma - limit) / this [s]
    gamma_recovery_time_s: float = interval("(0, inf)")
    #: fastest nose-down d(gamma)/dt the protection asks [deg/s]
    gamma_push_rate_max_deg_s: float = interval("(0, inf)")

    @classmethod
    def from_mapping(
        cls, d: Mapping[str, float], profile_name: str = "f16", *, n_f: float | None = None
    ) -> AutopilotGains:
        """Validate a raw ``[autopilot]`` table.

        Raises a one-line ValueError on an unknown, missing or non-finite gain, or one
        outside its range (the field's ``interval``; bounds in ``n_f`` [g], the profile's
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
        symbols = {"n_f": n_f} if n_f is not None else None
        values = {
            f.name: check_value(
                d[f.name], float, f.metadata, f"{where}: autopilot gain {f.name!r}", symbols
            )
            for f in dataclasses.fields(cls)
        }
        gains = cls(**values)
        if gains.nz_gain_scale_min > gains.nz_gain_scale_max:
            raise ValueError(
                f"{where}: autopilot gain 'nz_gain_scale_min' = "
                f"{gains.nz_gain_scale_min:g} must be <= nz_gain_scale_max = "
                f"{gains.nz_gain_scale_max:g}"
            )
        return gains
