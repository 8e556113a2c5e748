"""Acceleration autopilot for the JSBSim back end: ENU acceleration command -> F-16 controls.

Two layers, in the spirit of PyFlyt's controllers:

* :meth:`Autopilot.set_command` runs once per agent step. It turns the ENU acceleration
  command (already limited by the shared command layer, SPEC section 3) into three
  targets: a normal load factor ``nz_target_g``, a bank angle ``bank_target_rad`` and a
  speed-reference slope ``speed_rate_mps2``. The required specific force is
  ``f = a_cmd - g_enu``; its part perpendicular to the velocity is what lift must supply,
  so ``nz = |f_perp| / g`` (clamped to ``n_f - nz_margin_g``) and the bank angle is the
  direction of ``f_perp`` about the velocity. The tangential part moves a speed
  reference (the throttle loop follows it).
* :meth:`Autopilot.step` runs every FDM step (120 Hz by default). Inner loops:
  bank -> ``fcs/aileron-cmd-norm`` (the F-16 roll fly-by-wire is a roll-rate command),
  nz -> ``fcs/elevator-cmd-norm`` (PI around the F-16 pitch fly-by-wire),
  sideslip -> ``fcs/rudder-cmd-norm`` (P), speed -> ``fcs/throttle-cmd-norm`` (PI, the
  F-16's afterburner is the upper half of the throttle range) plus the speed brake.

Protections (the acceleration command stays the input; the autopilot decides what of it
it can honour, as a fly-by-wire control law does):

* Load factor, clamped (not aimed at): ``|Nz| <= n_f + 0.1 g`` on every FDM step, whatever
  the command sequence (``NZ_TOL_G`` in the tests). The nz target stops at ``n_f -
  nz_margin_g`` (7.7 g) and the loop's reference at the g-limit ``n_f - nz_limit_margin_g``
  (7.7 g); above that limit the g-limiter adds nose-down elevator in proportion and the nz
  integrator only unwinds. What used to carry |Nz| to 8.5-13 g were not the elevator loop
  but lift the elevator does not control, arriving faster than it can shed it (measured
  per FDM step from JSBSim's own lift terms, ``aero/coefficient/CLD*``):

  - the F-16 model's flaperons: rolling deflects them differentially, but its lift term
    takes their sum, so a left roll adds and a right roll takes away up to ~2.7 g of lift
    (about constant with speed: the FBW's Mach schedule of the roll surfaces). The roll
    FBW deflects them up to 4x the aileron command at the onset, and brakes a roll with
    them (a fast right roll ending at high g: +2 g in 0.2 s);
  - the speed brake: at low alpha it adds ~1.5-2 g of lift at 60-70 kPa within 0.1 s.

  So, per FDM step: the aileron command is limited to ``aileron_per_g_headroom`` per g of
  headroom under the g-limit while that headroom is below ``aileron_free_above_headroom_g``
  (the roll waits for the roll unloading below to make room); the g-limiter watches nz
  less the roll surfaces' lift when that is negative (it comes back when a right roll
  ends; the back end reads it, ``AircraftIO.read``); and the speed brake stays in while
  the nz reference is above ``speedbrake_max_nz_g``. The predictive lead of the old
  limiter (``nz_limit_lead_s``, now 0) made the elevator chatter through these paths.
  The limiter also leads on the pitch rate: it watches ``nz + nz_limit_q_lead_s x (V q /
  g - nz)`` while that excess is positive, the load a pitch rate larger than the steady
  pull's is still building as alpha rises (0 or less in any steady pull or turn: ``V q /
  g = nz - cos(gamma)`` wings level, ``nz - 1 / nz`` in a level turn). Without it one of
  1000 random-baseline episodes of ``explorer-f16`` (seed 0, episode 829: 269 m/s, 944 m,
  40 kPa, a full right roll with a pull after a left one) reached 8.46 g: a full nose-up
  elevator held for 0.1 s built a 35 deg/s pitch rate that the stabilator, reversed at
  once, could not stop before alpha overshot.

  Measured with ``nice -n 10 python scripts/nz_envelope.py --model
  data/agents/sac-kinematic-level3.zip`` (JSBSim, level 3, random target, seed 0, 125
  episodes per policy, 1125 in all; worst |Nz| over every FDM step, no episode over
  n_f + 0.1 g): fresh bang-bang 7.81 g, held bang-bang 7.82 g, roll-pull 7.70 g, random
  7.68 g, uniform 7.24 g, pursuit 7.86 g, pn 7.84 g, pursuit-speed 7.92 g (was 8.5-8.8 g),
  the shipped kinematic SAC agent 7.83 g (was 8.29 g); worst |Ny| 2.04 g (random). Its
  hand-made starts (380 m/s pull-outs from 30-70 deg dives at 1.5-3.5 km, rolling or not;
  braked rolling dives): at most 7.84 g. Sustained full pull (normal = +1 held 3 s from
  level, same script): 7.63 g at 300 m/s / 3 km, 7.62 g at 350 m/s / 2 km; where the
  energy is short it is less (7.17 g at 250 m/s / 3 km, 6.39-6.67 g at 5 km, 4.96 g at
  200 m/s).

  Earlier fixes, still in place. JSBSim's F-16 has no 9 g limiter of its own:
  ``fcs/elevator-cmd-norm`` goes almost straight to the stabilator (plus a pitch-rate/g PID
  and an alpha term, 0.3 s full-travel actuator), so whatever holds the limit is this law.
  Pursuit/PN baselines over 200 episodes (``compare-dynamics``) used to reach 12.8 g:
  near-vertical dives at 380 m/s, then a saturated pull-out toward the map's floor at
  ~400-450 m. Per FDM step that was an elevator limit cycle, not a pull beyond the ceiling
  (the nz target sat at 6.75 g): the elevator command banged between -1 and +1, the
  rate-limited stabilator lagged half a period and nz swung between -3 g and 12.8 g every
  0.4 s. Two causes:

  - trigger: near the vertical the Euler bank the bank loop follows is singular
    (``d(phi)/dt = p + tan(theta) (q sin(phi) + r cos(phi))``, tan(theta) ~ 10 at 84 deg),
    so pitching swings the measured bank, the bank loop rolls hard at 7 g and the
    roll-pitch coupling kicks nz (8.5-8.6 g peaks where it stopped there);
  - sustainer: at ~80 kPa the nz loop's proportional gain, scaled only by ``qref / qbar``,
    was still high enough to keep a large oscillation going through the actuator's rate
    limit (small disturbances died out, which is why trimmed pull-outs were fine).
    Dropping kp alone (``nz_kp_per_g`` x 0.25) ended an established cycle; the limiter,
    its lead, the integrator and the roll unloading did not.

  Fixes: above ``nz_kp_knee_qbar_pa`` (40 kPa) the proportional gain's scale falls as
  ``(qref / knee) (knee / qbar) ** nz_gain_scale_power`` instead of ``qref / qbar`` (power
  3: 0.09 instead of 0.35 at 80 kPa; the integrator and the g-limiter keep ``qref /
  qbar``, so the pull-out nz holds, and nothing changes below the knee, the step
  responses at qref included; a power-2 law from qref on was tried and left nz creeping
  0.7 g over its target at 45 kPa, kicked to 8.6 g by a roll). And above
  ``vertical_above_gamma_deg`` of flight-path angle the bank loop leaves the Euler bank
  ("vertical mode"): the roll error is the angle about the velocity from the body's up
  axis to the required perpendicular force (vectors, well defined in vertical flight),
  rolled ``vertical_roll_fraction`` of it per agent step at a constant roll-rate demand,
  with the nz target that force's magnitude (so the nz loop alone, with its limiter,
  holds the limit there). |Ny| (rudder loop unchanged) stays
  under the tests' 2.5 g.
* Speed floor (energy / alpha protection), on the *predicted* speed
  ``v_p = v + v_protect_lead_s * min(dv/dt, 0)`` (dv/dt measured over the last agent step):

  - the nz ceiling ramps from ``n_f - nz_margin_g`` at ``v_min + v_protect_band_mps`` down
    to ``nz_max_at_v_min_g`` (about what thrust sustains near v_min) at v_min;
  - the flight-path angle is limited: the limit ramps from +90 deg at
    ``v_min + gamma_protect_band_mps`` to ``gamma_max_at_v_min_deg`` (negative: a shallow
    dive) at v_min; above it the normal force is cut so that the flight path turns down
    at ``(gamma - limit) / gamma_recovery_time_s`` (at most ``gamma_push_rate_max_deg_s``),
    i.e. the nose goes toward the horizon when slow and nose-high;
  - the speed reference stays at or above ``v_min + speed_ref_margin_mps`` and below it
    the throttle goes straight to full afterburner.

  Measured with the baselines (pursuit, pursuit-speed, pn, random; 400 s episodes) and
  saturated pull-ups from 150-250 m/s: speed >= ~140 m/s against v_min = 120 m/s; the
  tests allow v_min - 10 m/s. Even with the engine out the -10 deg dive holds ~v_min.
* Speed ceiling: the speed reference stays at or below ``v_max - speed_ref_margin_mps``
  (speed brake out when 10 m/s too fast); measured maximum ~387 m/s against 400 m/s.

The back end freezes JSBSim's fuel (see ``jsbsim_backend``): the F-16's 3000 lb last
only ~270 s at full afterburner, after which no protection can hold the speed in level
flight.

The controller knows no JSBSim property names; the back end reads and writes them.
Every gain and limit comes from the aircraft profile's ``[autopilot]`` table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from fdm_explorer.config import G_MPS2  # the g of the shared command layer (SPEC section 3)

#: Symbolic bounds of a gain range, resolved with the profile's normal overload limit n_f [g].
_RANGE_SYMBOLS: dict[str, Callable[[float], float]] = {"n_f - 1": lambda n_f: n_f - 1.0}


def _gain(interval: str) -> Any:
    """A gain field with its allowed range, e.g. ``"(0, inf)"``: ``(``/``)`` open, ``[``/``]``
    closed; a bound may be a symbol of ``_RANGE_SYMBOLS``."""
    return field(metadata={"range": interval})


def _bounds(interval: str, n_f: float | None) -> tuple[float, float, bool, bool]:
    """``(lo, hi, lo_open, hi_open)`` of a gain range; a symbolic bound without ``n_f`` is
    not checked (an infinite bound)."""
    lo_s, hi_s = (t.strip() for t in interval[1:-1].split(","))

    def value(tok: str, unbounded: float) -> float:
        if tok in _RANGE_SYMBOLS:
            return unbounded if n_f is None else _RANGE_SYMBOLS[tok](n_f)
        return float(tok)

    return (value(lo_s, -math.inf), value(hi_s, math.inf), interval[0] == "(",
            interval[-1] == ")")


@dataclass(frozen=True)
class AutopilotGains:
    """Autopilot gains and limits (all from the profile's ``[autopilot]`` table).

    Control surface commands are JSBSim normalised commands in [-1, 1] (throttle [0, 1]).
    Each field's allowed range (``(``/``)`` open, ``[``/``]`` closed) is in its ``_gain``;
    :meth:`from_mapping` checks them. A zero time constant, knee or band, which the laws
    divide by, is outside its range.
    """

    #: aileron cmd (a roll-rate demand in the F-16 FBW) per rad of bank error
    bank_kp_per_rad: float = _gain("(0, inf)")
    #: |aileron cmd| limit at |nz| = n_f (1 at 1 g, linear between)
    aileron_max_at_nf: float = _gain("(0, 1]")
    #: |aileron cmd| limit per g of headroom under the g-limit (roll surfaces' own lift) ...
    aileron_per_g_headroom: float = _gain("(0, inf)")
    #: ... while the headroom is below this [g] (the lift of fully deflected roll surfaces)
    aileron_free_above_headroom_g: float = _gain("[0, inf)")
    #: elevator cmd (nose-up positive here) per g of nz error
    nz_kp_per_g: float = _gain("[0, inf)")
    #: elevator integrator gain per (g s)
    nz_ki_per_g_s: float = _gain("[0, inf)")
    #: nz_kp/nz_ki hold at this dynamic pressure [Pa]; scaled by qref/q
    nz_gain_ref_qbar_pa: float = _gain("(0, inf)")
    #: above this dynamic pressure nz_kp falls faster than 1/q [Pa]
    nz_kp_knee_qbar_pa: float = _gain("(0, inf)")
    #: ... as (qref/knee) (knee/q)**power (see schedule)
    nz_gain_scale_power: float = _gain("[1, inf)")
    #: lower clamp of the qref/q gain scale (high speed); at most nz_gain_scale_max
    nz_gain_scale_min: float = _gain("(0, inf)")
    #: upper clamp of the qref/q gain scale (low speed)
    nz_gain_scale_max: float = _gain("(0, inf)")
    #: elevator feed-forward per g of nz target above 1 g
    nz_ff_per_g: float = _gain("[0, inf)")
    #: |elevator integrator| limit [normalised elevator cmd]
    nz_integrator_limit: float = _gain("[0, 1]")
    #: nz target ceiling is n_f - nz_margin_g (room for loop overshoot) [g]
    nz_margin_g: float = _gain("[0, n_f - 1]")
    #: most negative nz target [g]; larger downward forces roll inverted
    nz_min_g: float = _gain("(-inf, 0]")
    #: slew-rate limit of the nz reference [g/s]
    nz_target_rate_g_per_s: float = _gain("(0, inf)")
    #: g-limiter acts when predicted |nz| passes n_f - this margin [g]
    nz_limit_margin_g: float = _gain("[0, n_f - 1]")
    #: predicted nz = nz + lead * d(nz)/dt [s]
    nz_limit_lead_s: float = _gain("[0, inf)")
    #: ... + this x (V q / g - nz) when positive: the load the pitch rate still builds [-]
    nz_limit_q_lead_s: float = _gain("[0, inf)")
    #: nose-down elevator per g of predicted excess (scheduled)
    nz_limit_gain_per_g: float = _gain("[0, inf)")
    #: time constant of the first-order filter on d(nz)/dt [s] (0: unfiltered)
    nz_rate_filter_s: float = _gain("[0, inf)")
    #: while rolling, nz target above 1 g x cos(bank error)**power (0: no unloading)
    roll_unload_power: float = _gain("[0, inf)")
    #: |f_perp| below this [g]: bank target is held (direction undefined)
    bank_hold_below_g: float = _gain("[0, inf)")
    #: |flight-path angle| above this: vertical mode [deg]
    vertical_above_gamma_deg: float = _gain("(0, 90]")
    #: vertical mode: part of the roll error taken per agent step
    vertical_roll_fraction: float = _gain("(0, 1]")
    #: rudder cmd per rad of sideslip (<= 0: JSBSim's rudder sign)
    beta_kp_per_rad: float = _gain("(-inf, 0]")
    #: throttle cmd per m/s of speed error
    speed_kp_per_mps: float = _gain("[0, inf)")
    #: throttle integrator gain per (m/s s)
    speed_ki_per_mps_s: float = _gain("[0, inf)")
    #: speed reference stays within this of the actual speed [m/s]
    speed_ref_window_mps: float = _gain("(0, inf)")
    #: speed brake out when speed error < -this [m/s]
    speedbrake_below_error_mps: float = _gain("[0, inf)")
    #: speed brake only while the nz reference is below this [g] (its lift kicks nz up)
    speedbrake_max_nz_g: float = _gain("(0, inf)")
    #: speed reference kept in [v_min + m, v_max - m] [m/s]
    speed_ref_margin_mps: float = _gain("[0, inf)")
    #: nz ceiling ramps down over [v_min, v_min + band] [m/s]
    v_protect_band_mps: float = _gain("(0, inf)")
    #: nz ceiling at (and below) v_min [g]
    nz_max_at_v_min_g: float = _gain("[0, inf)")
    #: protections use v + lead * min(dv/dt, 0), dv/dt measured [s]
    v_protect_lead_s: float = _gain("[0, inf)")
    #: climb limit ramps over [v_min, v_min + band] [m/s]
    gamma_protect_band_mps: float = _gain("(0, inf)")
    #: flight-path angle limit at (and below) v_min [deg]
    gamma_max_at_v_min_deg: float = _gain("[-90, 90]")
    #: above the limit: d(gamma)/dt = -(gamma - limit) / this [s]
    gamma_recovery_time_s: float = _gain("(0, inf)")
    #: fastest nose-down d(gamma)/dt the protection asks [deg/s]
    gamma_push_rate_max_deg_s: float = _gain("(0, inf)")

    @classmethod
    def from_mapping(cls, d: Mapping[str, float], profile_name: str = "f16", *,
                     n_f: float | None = None) -> AutopilotGains:
        """Validate a raw ``[autopilot]`` table.

        Raises a one-line ValueError on an unknown, missing or non-finite gain, or one
        outside its range (the field's ``_gain``; bounds in ``n_f`` [g], the profile's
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
            lo, hi, lo_open, hi_open = _bounds(interval, n_f)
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


INV_G = 1.0 / G_MPS2


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class Autopilot:
    """One aircraft's acceleration autopilot (scalar; the back end holds one per aircraft).

    Args:
        gains: validated gains.
        n_f: normal overload limit [g].
        v_min_mps, v_max_mps: speed limits [m/s] the autopilot protects.
        dt_s: FDM step [s] (the inner loops' sample time).

    Load-factor protection (every FDM step; module docstring): the nz reference stops at
    the g-limit ``n_f - nz_limit_margin_g``; a g-limiter adds nose-down (nose-up) elevator
    in proportion to the watched load's excess over ``+-`` that limit and freezes the nz
    integrator; the roll authority shrinks with the g headroom and the speed brake stays
    in at high g. Measured, this holds ``|Nz| <= n_f + 0.1 g`` (``NZ_TOL_G`` in the tests).

    Speed protection (module docstring): the speed reference stays within
    ``[v_min + speed_ref_margin_mps, v_max - speed_ref_margin_mps]`` (full afterburner below
    that floor); on the speed predicted ``v_protect_lead_s`` ahead, the nz ceiling ramps
    down to ``nz_max_at_v_min_g`` and the flight-path angle limit down to
    ``gamma_max_at_v_min_deg`` as it approaches v_min, so sustained hard turns and steep
    climbs cannot bleed the speed below v_min.
    """

    def __init__(
        self, gains: AutopilotGains, n_f: float, v_min_mps: float, v_max_mps: float, dt_s: float
    ) -> None:
        self.gains = gains
        self.n_f = n_f
        self.nz_max_g = n_f - gains.nz_margin_g
        self._inv_nf_minus_1 = 1.0 / max(n_f - 1.0, 1e-9)
        # pre-multiplied constants of the 120 Hz loop
        self._aileron_drop = 1.0 - gains.aileron_max_at_nf
        self._nz_step_g = gains.nz_target_rate_g_per_s * dt_s
        self._nz_limit_g = n_f - gains.nz_limit_margin_g
        self._nz_rate_alpha = dt_s / (gains.nz_rate_filter_s + dt_s)
        self._speedbrake_below = -gains.speedbrake_below_error_mps
        self._vertical_below_cos = math.cos(math.radians(gains.vertical_above_gamma_deg))
        self.v_min_mps = v_min_mps
        self.v_max_mps = v_max_mps
        self._ref_lo = min(v_min_mps + gains.speed_ref_margin_mps, v_max_mps)
        self._ref_hi = max(v_max_mps - gains.speed_ref_margin_mps, self._ref_lo)
        self.dt_s = dt_s
        self.reset()

    def reset(self, speed_mps: float = 0.0, throttle_norm: float = 0.0, nz_g: float = 1.0) -> None:
        """Clear integrators; start the speed reference at ``speed_mps``, the throttle
        integrator at ``throttle_norm`` (e.g. the trimmed throttle) and the nz-rate estimate
        at rest at ``nz_g``."""
        self.nz_integral = 0.0
        self.throttle_integral = throttle_norm
        self.speed_ref_mps = speed_mps
        self.nz_target_g = 1.0
        self.nz_ref_g = 1.0  # slew-limited nz reference the elevator loop follows [g]
        self.bank_target_rad = 0.0
        self.speed_rate_mps2 = 0.0
        self.nz_prev_g = nz_g  # last measured nz [g] (for d(nz)/dt)
        self.nz_rate_g_per_s = 0.0  # filtered d(nz)/dt [g/s]
        self.nz_ceiling_g = self.nz_max_g  # nz target ceiling after speed protection [g]
        self.speed_trend_mps2 = 0.0  # measured dv/dt over the last fly() call [m/s^2]
        self.gamma_limit_rad = 0.5 * math.pi  # flight-path angle limit of the protection [rad]
        self.gamma_protect_active = False  # did the last command's climb get limited
        self.vertical_mode = False  # near-vertical flight: roll on the body axis, not Euler bank
        self.vertical_roll_err_rad = 0.0  # vertical mode: roll error about the velocity [rad]
        self.schedule(0.0)

    def schedule(self, qbar_pa: float) -> None:
        """Scale the nz loop's gains with dynamic pressure ``qbar_pa`` [Pa] (once per agent step).

        Elevator effectiveness grows with dynamic pressure, so the gains are held at
        ``nz_gain_ref_qbar_pa`` and scaled by ``qref / qbar`` (clamped); above the knee
        ``nz_kp_knee_qbar_pa`` the proportional gain falls faster, as
        ``(qref / knee) (knee / qbar) ** nz_gain_scale_power`` (clamped): with 1/q alone it
        sustained an elevator limit cycle through the stabilator's rate limit at ~80 kPa
        (module docstring). ``qbar <= 0`` gives the unscaled gains.
        """
        g = self.gains
        scale = kp_scale = 1.0
        if qbar_pa > 0.0:
            ratio = g.nz_gain_ref_qbar_pa / qbar_pa
            scale = _clip(ratio, g.nz_gain_scale_min, g.nz_gain_scale_max)
            kp_scale = scale
            knee = g.nz_kp_knee_qbar_pa
            if qbar_pa > knee:  # above the knee kp falls faster than 1/q (module docstring)
                kp_scale = _clip(
                    g.nz_gain_ref_qbar_pa / knee * (knee / qbar_pa) ** g.nz_gain_scale_power,
                    g.nz_gain_scale_min,
                    g.nz_gain_scale_max,
                )
        self.nz_gain_scale = scale
        self._nz_kp = kp_scale * g.nz_kp_per_g
        self._nz_ki_dt = scale * g.nz_ki_per_g_s * self.dt_s
        self._nz_klim = scale * g.nz_limit_gain_per_g

    def set_command(
        self,
        accel_cmd_enu: tuple[float, float, float],
        vel_enu_mps: tuple[float, float, float],
        lift_dir_enu: tuple[float, float, float] | None = None,
    ) -> None:
        """Turn one ENU acceleration command [m/s^2] into targets (once per agent step).

        ``vel_enu_mps`` is the current ENU velocity [m/s]. The perpendicular specific force
        ``|a_perp - g_perp|`` is clamped to the nz ceiling (``n_f - nz_margin_g``, lower
        near v_min) after its upward (flight-path) part has been limited by the climb
        protection (see the module docstring). Near vertical flight (``|gamma| >
        vertical_above_gamma_deg``, vertical mode) the bank target is not used: the roll
        error is the angle about the velocity from ``lift_dir_enu``, the body's up axis
        (-z_body) in ENU, to that force (see :meth:`_vertical_targets`; targets held when
        it is None).
        """
        ax, ay, az = accel_cmd_enu
        vx, vy, vz = vel_enu_mps
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed <= 0.0:
            return
        g = self.gains
        # energy protection works on the speed predicted a little ahead (decelerating only)
        trend = self.speed_trend_mps2
        v_pred = speed + g.v_protect_lead_s * (trend if trend < 0.0 else 0.0)
        above = v_pred - self.v_min_mps
        # (1) load-factor ceiling ramps down over [v_min, v_min + band] to ~what thrust holds
        ceiling = self.nz_max_g
        if above < g.v_protect_band_mps:
            frac = above / g.v_protect_band_mps if above > 0.0 else 0.0
            low = min(g.nz_max_at_v_min_g, ceiling)
            ceiling = low + (ceiling - low) * frac
        self.nz_ceiling_g = ceiling
        # (2) flight-path angle limit ramps from +90 deg at v_min + band to its v_min value
        gamma_lim = 0.5 * math.pi
        if above < g.gamma_protect_band_mps:
            frac = above / g.gamma_protect_band_mps if above > 0.0 else 0.0
            low = math.radians(g.gamma_max_at_v_min_deg)
            gamma_lim = low + (gamma_lim - low) * frac
        self.gamma_limit_rad = gamma_lim
        ux, uy, uz = vx / speed, vy / speed, vz / speed
        # specific force f = a - g_enu with g_enu = (0, 0, -g)
        fx, fy, fz = ax, ay, az + G_MPS2
        f_tan = fx * ux + fy * uy + fz * uz
        px, py, pz = fx - f_tan * ux, fy - f_tan * uy, fz - f_tan * uz
        # velocity frame of SPEC section 3: lateral X_c (right), upward normal Z_c
        horiz = math.hypot(ux, uy)
        if horiz > 1e-9:
            lat_x, lat_y = uy / horiz, -ux / horiz  # (sin phi, -cos phi, 0)
            f_lat = px * lat_x + py * lat_y
            # Z_c = X_c x Y_c = (-cos phi sin theta, -sin phi sin theta, cos theta)
            f_nor = (-(px * ux + py * uy) * uz) / horiz + pz * horiz
            # climb protection: the normal specific force may not turn the flight path up
            # faster than d(gamma)/dt = -(gamma - limit) / T (nose toward the horizon when
            # slow and high)
            gamma = math.asin(uz if uz < 1.0 else 1.0)
            gamma_rate_max = (gamma_lim - gamma) / g.gamma_recovery_time_s
            push_max = -math.radians(g.gamma_push_rate_max_deg_s)
            if gamma_rate_max < push_max:
                gamma_rate_max = push_max
            f_nor_max = speed * gamma_rate_max + G_MPS2 * horiz  # kinematic a_nor = f_nor - g cos
            self.gamma_protect_active = f_nor > f_nor_max
            if self.gamma_protect_active:
                # the protected perpendicular force, back in ENU
                dn = f_nor_max - f_nor
                px -= dn * uz * ux / horiz
                py -= dn * uz * uy / horiz
                pz += dn * horiz
                f_nor = f_nor_max
        else:  # exactly vertical: lateral axis undefined (vertical mode below)
            f_lat = f_nor = 0.0
            self.gamma_protect_active = False
        self.vertical_mode = horiz < self._vertical_below_cos
        if self.vertical_mode:
            # near-vertical flight: the Euler bank is singular (d(phi)/dt = p + tan(theta) x
            # (q sin(phi) + r cos(phi))): pitching makes the measured bank swing, the bank loop
            # rolls the aircraft at high g and that couples into a pitch limit cycle. Here
            # the roll error comes from vectors instead (see _vertical_targets)
            self._vertical_targets(px, py, pz, ux, uy, uz, lift_dir_enu, ceiling)
        else:
            f_perp_g = math.hypot(f_lat, f_nor) / G_MPS2
            if f_perp_g >= g.bank_hold_below_g:
                self.bank_target_rad, self.nz_target_g = self._roll_and_pull(
                    f_lat, f_nor, f_perp_g, ceiling)
            else:
                # direction of the required lift undefined: hold the bank target, signed nz
                self.nz_target_g = math.copysign(f_perp_g, f_nor * math.cos(self.bank_target_rad))
        # tangential acceleration moves the speed reference; kinematic a_tan = f_tan - g_tan
        self.speed_rate_mps2 = f_tan - G_MPS2 * uz
        self.speed_ref_mps = _clip(
            self.speed_ref_mps, speed - g.speed_ref_window_mps, speed + g.speed_ref_window_mps
        )

    def _vertical_targets(
        self, px: float, py: float, pz: float, ux: float, uy: float, uz: float,
        lift_dir_enu: tuple[float, float, float] | None, ceiling: float,
    ) -> None:
        """Vertical mode: targets from the required perpendicular specific force ``p``
        [m/s^2] and the body's up axis ``lift_dir_enu`` (ENU), both made perpendicular to
        the velocity ``u``: the roll error is the angle about ``u`` from the up axis to
        ``p`` (to ``-p`` for a small downward force, pushed with negative nz, as in
        :meth:`set_command`) and the nz target is ``|p|`` (clamped as there). Below
        ``bank_hold_below_g`` of force, or without ``lift_dir_enu``: no roll, nz target
        ``p`` along the up axis."""
        g = self.gains
        self.vertical_roll_err_rad = 0.0
        if lift_dir_enu is None:
            return
        lx, ly, lz = lift_dir_enu
        along = lx * ux + ly * uy + lz * uz
        lx, ly, lz = lx - along * ux, ly - along * uy, lz - along * uz
        norm = math.sqrt(lx * lx + ly * ly + lz * lz)
        if norm < 0.5:  # (|alpha| or |beta| > 60 deg: no lift direction to speak of)
            return
        lx, ly, lz = lx / norm, ly / norm, lz / norm
        f_up = (px * lx + py * ly + pz * lz) / G_MPS2  # along the up axis [g]
        # (up x p) . u: positive when p is to the right of the up axis (roll right)
        f_side = ((ly * pz - lz * py) * ux + (lz * px - lx * pz) * uy
                  + (lx * py - ly * px) * uz) / G_MPS2
        f_perp_g = math.hypot(f_up, f_side)
        if f_perp_g < g.bank_hold_below_g:
            self.nz_target_g = f_up
        else:
            self.vertical_roll_err_rad, self.nz_target_g = self._roll_and_pull(
                f_side, f_up, f_perp_g, ceiling)

    def _roll_and_pull(self, f_side: float, f_up: float, f_perp_g: float,
                       ceiling: float) -> tuple[float, float]:
        """``(roll angle [rad], nz target [g])`` that give the perpendicular force with
        components ``f_side`` (to the right) and ``f_up`` (any one unit) and size
        ``f_perp_g`` [g]: a small downward force is pushed with negative nz rather than
        rolled inverted; a pull is clamped to ``ceiling``."""
        if f_up < 0.0 and f_perp_g <= -self.gains.nz_min_g:
            return math.atan2(-f_side, -f_up), -f_perp_g
        return math.atan2(f_side, f_up), min(f_perp_g, ceiling)

    def step(
        self, bank_rad: float, nz_g: float, beta_rad: float, speed_mps: float,
        direct_lift_g: float = 0.0,
    ) -> tuple[float, float, float, float, float]:
        """One inner-loop update (every FDM step), for tests and diagnostics.

        Args: Euler bank [rad], normal load factor [g], sideslip [rad], true airspeed [m/s],
        the part of nz the control surfaces give directly [g] (see :class:`AircraftIO`).
        Returns: (aileron, elevator, rudder, throttle, speedbrake) JSBSim normalised commands
        (elevator negative = nose up, JSBSim's sign). Same code as :meth:`fly` (one step of
        it with these measurements and no FDM).
        """
        io = _HeldIO((bank_rad, nz_g, 0.0, beta_rad, speed_mps, direct_lift_g, 1.0))
        self.fly(1, io)
        return io.out[0], io.out[1], io.out[2], io.out[3], io.out[4]

    def fly(self, n_steps: int, io: AircraftIO) -> tuple[float, float, float, float, bool]:
        """Close the inner loops for ``n_steps`` FDM steps (the 120 Hz hot path).

        Each step: read the measurements (``io.read()``), run the four loops below, write
        the commands, advance the FDM (``io.run()``). It stops early when the height is not
        above ``io.min_height_m`` (ground contact, or NaN).

        Returns ``(nz_max, nz_min, ny_max, ny_min, stopped)``: the extremes of nz and ny
        over the start and after every step, and whether the height check stopped it.
        (Hot path: per-agent-step constants are bound to locals, clips are inlined.)
        """
        g = self.gains
        dt = self.dt_s
        cos, pi = math.cos, math.pi
        # roll: bank error -> aileron (a roll-rate demand)
        vertical = self.vertical_mode
        bank_t = self.bank_target_rad
        bank_kp = g.bank_kp_per_rad
        # vertical mode: a constant roll-rate demand that takes vertical_roll_fraction of the
        # roll error in one agent step (F-16 FBW: aileron cmd 1 = pi rad/s)
        vert_err = self.vertical_roll_err_rad
        vert_ail = g.vertical_roll_fraction * vert_err / (pi * max(n_steps, 1) * dt)
        ail_drop, inv_nf1 = self._aileron_drop, self._inv_nf_minus_1
        ail_per_room, ail_free_room = g.aileron_per_g_headroom, g.aileron_free_above_headroom_g
        # pitch: nz reference -> PI -> g-limiter -> elevator
        nz_base = min(self.nz_target_g, 1.0)
        nz_excess = self.nz_target_g - nz_base  # the part above 1 g, unloaded while rolling
        unload_p = g.roll_unload_power
        nz_step = self._nz_step_g
        nz_ref, integ = self.nz_ref_g, self.nz_integral
        kp, ki_dt, klim, ff = self._nz_kp, self._nz_ki_dt, self._nz_klim, g.nz_ff_per_g
        int_lim = g.nz_integrator_limit
        lim_hi = self._nz_limit_g
        lim_lo = -lim_hi
        lead, rate_a, inv_dt = g.nz_limit_lead_s, self._nz_rate_alpha, 1.0 / dt
        # pitch-rate lead of the g-limiter: V q / g - nz is the load the pitch rate is still
        # building (alpha rising); 0 or less in a steady pull or turn
        q_lead = g.nz_limit_q_lead_s
        pitch_rate = getattr(io, "pitch_rate", None) if q_lead > 0.0 else None
        nz_prev, nz_rate = self.nz_prev_g, self.nz_rate_g_per_s
        # yaw: sideslip -> rudder
        beta_kp = g.beta_kp_per_rad
        # speed: reference -> throttle (PI) and speed brake
        speed_kp, speed_ki_dt = g.speed_kp_per_mps, g.speed_ki_per_mps_s * dt
        t_int, ref = self.throttle_integral, self.speed_ref_mps
        ref_step = self.speed_rate_mps2 * dt
        ref_lo, ref_hi = self._ref_lo, self._ref_hi
        sb_below, sb_max_nz = self._speedbrake_below, g.speedbrake_max_nz_g
        thr_last = sb_last = -1.0
        min_h, run = io.min_height_m, io.run

        read = io.read
        set_ail, set_elev, set_rud, set_thr, set_sb = io.setters
        bank, nz, ny, beta, v_now, direct, height = read()
        nz_hi = nz_lo = nz
        ny_hi = ny_lo = ny
        v_start = v_now
        stopped = False
        n_done = 0
        for _ in range(n_steps):
            n_done += 1
            # the load the limits watch: nz, or nz without the surfaces' direct lift when
            # that is negative (it comes back when they return: a right roll ending)
            nz_lim = nz - direct if direct < 0.0 else nz
            nz_rate += rate_a * ((nz_lim - nz_prev) * inv_dt - nz_rate)
            nz_prev = nz_lim
            nz_pred = nz_lim + lead * nz_rate  # predicted load, for the g-limiter
            if pitch_rate is not None:
                building = v_now * pitch_rate() * INV_G - nz_lim
                if building > 0.0:
                    nz_pred += q_lead * building

            # ---- roll: bank error (wrapped to (-pi, pi]) -> aileron
            if vertical:
                err = vert_err
                ail = vert_ail
            else:
                err = bank_t - bank
                err = err - 2.0 * pi if err > pi else err + 2.0 * pi if err < -pi else err
                ail = bank_kp * err
            # roll authority shrinks with load factor (as in the F-16 FLCS) and with the
            # g headroom: the roll surfaces' own lift must fit under the g-limit
            load = ((nz if nz >= 0.0 else -nz) - 1.0) * inv_nf1
            ail_max = 1.0 - ail_drop * (0.0 if load < 0.0 else 1.0 if load > 1.0 else load)
            room = lim_hi - nz_pred
            if room < ail_free_room:
                room = 0.0 if room < 0.0 else ail_per_room * room
                ail_max = room if room < ail_max else ail_max
            ail = -ail_max if ail < -ail_max else ail_max if ail > ail_max else ail

            # ---- pitch: nz reference -> PI + g-limiter -> elevator (nose-up positive here)
            # roll, then pull: the target's part above 1 g x cos(bank error)**p while rolling
            c = cos(err)
            nzt = nz_base + nz_excess * c**unload_p if nz_excess > 0.0 and c > 0.0 else nz_base
            nzt = lim_hi if nzt > lim_hi else nzt  # (a target set past the limit: the limit)
            # slew-limited reference (the F-16's nz is non-minimum-phase)
            nz_ref = (nz_ref - nz_step if nzt < nz_ref - nz_step
                      else nz_ref + nz_step if nzt > nz_ref + nz_step else nzt)
            e = nz_ref - nz
            u = ff * (nz_ref - 1.0) + kp * e + integ
            if nz_pred > lim_hi:  # g-limiter: nose down in proportion, integrator only unwinds
                u -= klim * (nz_pred - lim_hi)
                if e < 0.0:
                    integ += ki_dt * e
            elif nz_pred < lim_lo:
                u += klim * (lim_lo - nz_pred)
                if e > 0.0:
                    integ += ki_dt * e
            elif (u < 1.0 or e < 0.0) and (u > -1.0 or e > 0.0):  # no wind-up when saturated
                integ += ki_dt * e
            integ = -int_lim if integ < -int_lim else int_lim if integ > int_lim else integ
            elev = 1.0 if u < -1.0 else -1.0 if u > 1.0 else -u

            # ---- yaw: sideslip -> rudder
            rud = beta_kp * beta
            rud = -1.0 if rud < -1.0 else 1.0 if rud > 1.0 else rud

            # ---- speed: the reference ramps with the commanded tangential acceleration
            ref += ref_step
            ref = ref_lo if ref < ref_lo else ref_hi if ref > ref_hi else ref
            v_err = ref - v_now
            thr = t_int + speed_kp * v_err
            if 0.0 < thr < 1.0 or (thr >= 1.0) != (v_err > 0.0):
                # conditional integration: no wind-up while saturated in the error's direction
                t_int += speed_ki_dt * v_err
                t_int = 0.0 if t_int < 0.0 else 1.0 if t_int > 1.0 else t_int
            thr = 0.0 if thr < 0.0 else 1.0 if thr > 1.0 else thr
            if v_now < ref_lo:  # below the speed floor: full afterburner, whatever the PI says
                thr = 1.0
            # (the F-16's speed brake adds lift at low alpha, ~1.5 g at 60 kPa: not at high g)
            sb = 1.0 if v_err < sb_below and nz_ref < sb_max_nz else 0.0

            # ---- FDM I/O
            set_ail(ail)
            set_elev(elev)
            set_rud(rud)
            if thr != thr_last:
                set_thr(thr)
                thr_last = thr
            if sb != sb_last:
                set_sb(sb)
                sb_last = sb
            run()
            bank, nz, ny, beta, v_now, direct, height = read()
            if nz > nz_hi:
                nz_hi = nz
            elif nz < nz_lo:
                nz_lo = nz
            if ny > ny_hi:
                ny_hi = ny
            elif ny < ny_lo:
                ny_lo = ny
            if not height > min_h:  # ground contact, or NaN
                stopped = True
                break
        self.nz_ref_g, self.nz_integral = nz_ref, integ
        self.nz_prev_g, self.nz_rate_g_per_s = nz_prev, nz_rate
        self.throttle_integral, self.speed_ref_mps = t_int, ref
        if n_done > 0 and v_now == v_now:  # (not NaN)
            self.speed_trend_mps2 = (v_now - v_start) / (n_done * dt)
        return nz_hi, nz_lo, ny_hi, ny_lo, stopped


class AircraftIO(Protocol):
    """What :meth:`Autopilot.fly` needs of an FDM (the back end implements it).

    ``read()`` returns ``(bank [rad], nz [g], ny [g], sideslip [rad], true airspeed [m/s],
    roll surfaces' lift [g], height above ground [m])``; the roll surfaces' lift is the part
    of nz that the aileron surfaces give by themselves (the F-16's flaperons), 0 if unknown.
    ``setters`` are the ``(aileron, elevator, rudder, throttle, speedbrake)`` command
    setters, JSBSim normalised commands (elevator negative = nose up); ``run()`` advances
    one FDM step; ``min_height_m`` is the ground-contact height [m].
    """

    min_height_m: float
    setters: tuple[Callable[[float], object], ...]

    def read(self) -> tuple[float, float, float, float, float, float, float]: ...

    def run(self) -> object: ...


class _HeldIO:
    """An :class:`AircraftIO` without an FDM: fixed measurements, the commands kept."""

    min_height_m = 0.0

    def __init__(self, measurements: tuple[float, float, float, float, float, float, float]):
        self.measurements = measurements
        self.out = [0.0] * 5
        self.setters = tuple(self._setter(k) for k in range(5))

    def _setter(self, k: int) -> Callable[[float], None]:
        def put(x: float) -> None:
            self.out[k] = x
        return put

    def read(self) -> tuple[float, float, float, float, float, float, float]:
        return self.measurements

    def run(self) -> None:
        pass
