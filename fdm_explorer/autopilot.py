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

The controller knows no JSBSim property names; the back end reads and writes them.
Every gain and limit comes from the aircraft profile's ``[autopilot]`` table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from fdm_explorer.config import G_MPS2  # the g of the shared command layer (SPEC section 3)


@dataclass(frozen=True)
class AutopilotGains:
    """Autopilot gains and limits (all from the profile's ``[autopilot]`` table).

    Control surface commands are JSBSim normalised commands in [-1, 1] (throttle [0, 1]).
    """

    bank_kp_per_rad: float  # aileron cmd (a roll-rate demand in the F-16 FBW) per rad of bank error
    aileron_max_at_nf: float  # |aileron cmd| limit at |nz| = n_f (1 at 1 g, linear between)
    nz_kp_per_g: float  # elevator cmd (nose-up positive here) per g of nz error
    nz_ki_per_g_s: float  # elevator integrator gain per (g s)
    nz_gain_ref_qbar_pa: float  # nz_kp/nz_ki hold at this dynamic pressure [Pa]; scaled by qref/q
    nz_gain_scale_min: float  # lower clamp of the qref/q gain scale (high speed)
    nz_gain_scale_max: float  # upper clamp of the qref/q gain scale (low speed)
    nz_ff_per_g: float  # elevator feed-forward per g of nz target above 1 g
    nz_integrator_limit: float  # |elevator integrator| limit [normalised]
    nz_margin_g: float  # nz target ceiling is n_f - nz_margin_g (room for loop overshoot)
    nz_min_g: float  # most negative nz target [g]; larger downward forces roll inverted
    nz_target_rate_g_per_s: float  # slew-rate limit of the nz reference [g/s]
    roll_unload_power: float  # nz target x cos(bank error)**power while rolling (0: no unload)
    bank_hold_below_g: float  # |f_perp| below this [g]: bank target is held (direction undefined)
    beta_kp_per_rad: float  # rudder cmd per rad of sideslip
    speed_kp_per_mps: float  # throttle cmd per m/s of speed error
    speed_ki_per_mps_s: float  # throttle integrator gain per (m/s s)
    speed_ref_window_mps: float  # speed reference stays within this of the actual speed
    speedbrake_below_error_mps: float  # speed brake out when speed error < -this [m/s]

    @classmethod
    def from_mapping(cls, d: Mapping[str, float], profile_name: str = "f16") -> AutopilotGains:
        """Validate a raw ``[autopilot]`` table.

        Raises a one-line ValueError on an unknown, missing or non-finite gain.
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
        for key in known:
            raw = d[key]
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise ValueError(f"{where}: autopilot gain {key!r} must be a number, got {raw!r}")
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError(f"{where}: autopilot gain {key!r} must be finite, got {raw!r}")
            values[key] = value
        gains = cls(**values)
        if gains.nz_min_g > 0.0:
            raise ValueError(
                f"{where}: autopilot gain 'nz_min_g' must be <= 0, got {gains.nz_min_g}"
            )
        return gains


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class Autopilot:
    """One aircraft's acceleration autopilot (scalar; the back end holds one per aircraft).

    Args:
        gains: validated gains.
        n_f: normal overload limit [g].
        v_min_mps, v_max_mps: speed reference limits [m/s].
        dt_s: FDM step [s] (the inner loops' sample time).
    """

    def __init__(
        self, gains: AutopilotGains, n_f: float, v_min_mps: float, v_max_mps: float, dt_s: float
    ) -> None:
        self.gains = gains
        self.nz_max_g = n_f - gains.nz_margin_g
        self._inv_nf_minus_1 = 1.0 / max(n_f - 1.0, 1e-9)
        # pre-multiplied constants of the 120 Hz loop
        self._aileron_drop = 1.0 - gains.aileron_max_at_nf
        self._bank_kp = gains.bank_kp_per_rad
        self._unload_power = gains.roll_unload_power
        self._nz_step_g = gains.nz_target_rate_g_per_s * dt_s
        self._nz_ki_dt = gains.nz_ki_per_g_s * dt_s
        self._nz_kp = gains.nz_kp_per_g
        self._nz_ff = gains.nz_ff_per_g
        self._nz_int_limit = gains.nz_integrator_limit
        self._beta_kp = gains.beta_kp_per_rad
        self._speed_kp = gains.speed_kp_per_mps
        self._speed_ki_dt = gains.speed_ki_per_mps_s * dt_s
        self._speedbrake_below = -gains.speedbrake_below_error_mps
        self.v_min_mps = v_min_mps
        self.v_max_mps = v_max_mps
        self.dt_s = dt_s
        self.reset()

    def reset(self, speed_mps: float = 0.0, throttle_norm: float = 0.0) -> None:
        """Clear integrators; start the speed reference at ``speed_mps`` and the throttle
        integrator at ``throttle_norm`` (e.g. the trimmed throttle)."""
        self.nz_integral = 0.0
        self.throttle_integral = throttle_norm
        self.speed_ref_mps = speed_mps
        self.nz_target_g = 1.0
        self.nz_ref_g = 1.0  # slew-limited nz reference the elevator loop follows [g]
        self.bank_target_rad = 0.0
        self.speed_rate_mps2 = 0.0
        self.nz_gain_scale = 1.0

    def schedule(self, qbar_pa: float) -> None:
        """Scale the nz loop's gains with dynamic pressure ``qbar_pa`` [Pa] (once per agent step).

        Elevator effectiveness grows with dynamic pressure, so the gains are held at
        ``nz_gain_ref_qbar_pa`` and scaled by ``qref / qbar`` (clamped).
        """
        g = self.gains
        if qbar_pa > 0.0:
            scale = g.nz_gain_ref_qbar_pa / qbar_pa
            self.nz_gain_scale = _clip(scale, g.nz_gain_scale_min, g.nz_gain_scale_max)

    def set_command(
        self, accel_cmd_enu: tuple[float, float, float], vel_enu_mps: tuple[float, float, float]
    ) -> None:
        """Turn one ENU acceleration command [m/s^2] into targets (once per agent step).

        ``vel_enu_mps`` is the current ENU velocity [m/s]. The perpendicular specific force
        ``|a_perp - g_perp|`` is clamped to ``(n_f - nz_margin_g) g``.
        """
        ax, ay, az = accel_cmd_enu
        vx, vy, vz = vel_enu_mps
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed <= 0.0:
            return
        ux, uy, uz = vx / speed, vy / speed, vz / speed
        # specific force f = a - g_enu with g_enu = (0, 0, -g)
        fx, fy, fz = ax, ay, az + G_MPS2
        f_tan = fx * ux + fy * uy + fz * uz
        px, py, pz = fx - f_tan * ux, fy - f_tan * uy, fz - f_tan * uz
        # velocity frame of SPEC section 3: lateral X_c (right), upward normal Z_c
        horiz = math.hypot(ux, uy)
        if horiz > 1e-9:
            lat_x, lat_y = uy / horiz, -ux / horiz  # (sin phi, -cos phi, 0)
        else:  # vertical flight: keep the previous bank, lateral axis undefined
            return
        f_lat = px * lat_x + py * lat_y
        # Z_c = X_c x Y_c = (-cos phi sin theta, -sin phi sin theta, cos theta)
        f_nor = (-(px * ux + py * uy) * uz) / horiz + pz * horiz
        f_perp_g = math.hypot(f_lat, f_nor) / G_MPS2
        g = self.gains
        if f_perp_g >= g.bank_hold_below_g:
            if f_nor < 0.0 and f_perp_g <= -g.nz_min_g:
                # small downward force: push (negative nz) rather than roll inverted
                self.bank_target_rad = math.atan2(-f_lat, -f_nor)
                self.nz_target_g = -f_perp_g
            else:
                self.bank_target_rad = math.atan2(f_lat, f_nor)
                self.nz_target_g = min(f_perp_g, self.nz_max_g)
        else:
            # direction of the required lift undefined: hold the bank target, signed nz
            self.nz_target_g = math.copysign(f_perp_g, f_nor * math.cos(self.bank_target_rad))
        # tangential acceleration moves the speed reference; kinematic a_tan = f_tan - g_tan
        self.speed_rate_mps2 = f_tan - G_MPS2 * uz
        self.speed_ref_mps = _clip(
            self.speed_ref_mps, speed - g.speed_ref_window_mps, speed + g.speed_ref_window_mps
        )

    def step(
        self, bank_rad: float, nz_g: float, beta_rad: float, speed_mps: float
    ) -> tuple[float, float, float, float, float]:
        """One inner-loop update (every FDM step).

        Args: Euler bank [rad], normal load factor [g], sideslip [rad], true airspeed [m/s].
        Returns: (aileron, elevator, rudder, throttle, speedbrake) JSBSim normalised commands
        (elevator negative = nose up, JSBSim's sign).
        """
        # (hot path, 120 Hz: constants are pre-multiplied in __init__, clips are inlined)
        # bank -> aileron (roll-rate demand); wrap the error to (-pi, pi]
        err = self.bank_target_rad - bank_rad
        cos_err = math.cos(err)
        err = math.atan2(math.sin(err), cos_err)
        # roll authority shrinks with load factor (as in the F-16 FLCS): rolling fast at
        # high g couples into nz above n_f
        load = (abs(nz_g) - 1.0) * self._inv_nf_minus_1
        load = 0.0 if load < 0.0 else 1.0 if load > 1.0 else load
        ail_max = 1.0 - self._aileron_drop * load
        aileron = self._bank_kp * err
        aileron = -ail_max if aileron < -ail_max else ail_max if aileron > ail_max else aileron
        # roll, then pull: while the lift points away from the target direction, unload
        # (nz target scaled by cos(bank error)**p, 0 beyond 90 deg); rolling at high g
        # otherwise couples into nz spikes above n_f
        nz_target = self.nz_target_g * cos_err**self._unload_power if cos_err > 0.0 else 0.0
        # slew-limit the nz reference: the F-16's tail makes nz non-minimum-phase, a sudden
        # push from high g first spikes nz upwards
        lo = self.nz_ref_g - self._nz_step_g
        hi = self.nz_ref_g + self._nz_step_g
        nz_target = lo if nz_target < lo else hi if nz_target > hi else nz_target
        self.nz_ref_g = nz_target
        # nz -> elevator: feed-forward + PI with a clamped integrator
        nz_err = nz_target - nz_g
        k = self.nz_gain_scale
        integral = self.nz_integral + k * self._nz_ki_dt * nz_err
        lim = self._nz_int_limit
        integral = -lim if integral < -lim else lim if integral > lim else integral
        self.nz_integral = integral
        elevator = -(self._nz_ff * (nz_target - 1.0) + k * self._nz_kp * nz_err + integral)
        elevator = -1.0 if elevator < -1.0 else 1.0 if elevator > 1.0 else elevator
        # sideslip -> rudder
        rudder = self._beta_kp * beta_rad
        rudder = -1.0 if rudder < -1.0 else 1.0 if rudder > 1.0 else rudder
        # speed reference ramps with the commanded tangential acceleration
        ref = self.speed_ref_mps + self.speed_rate_mps2 * self.dt_s
        v_lo, v_hi = self.v_min_mps, self.v_max_mps
        ref = v_lo if ref < v_lo else v_hi if ref > v_hi else ref
        self.speed_ref_mps = ref
        v_err = ref - speed_mps
        throttle = self.throttle_integral + self._speed_kp * v_err
        if 0.0 < throttle < 1.0 or (throttle >= 1.0) != (v_err > 0.0):
            # conditional integration: no wind-up while saturated in the error's direction
            ti = self.throttle_integral + self._speed_ki_dt * v_err
            self.throttle_integral = 0.0 if ti < 0.0 else 1.0 if ti > 1.0 else ti
        throttle = 0.0 if throttle < 0.0 else 1.0 if throttle > 1.0 else throttle
        speedbrake = 1.0 if v_err < self._speedbrake_below else 0.0
        return aileron, elevator, rudder, throttle, speedbrake
