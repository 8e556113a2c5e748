"""Acceleration autopilot for the JSBSim back end: ENU acceleration command -> F-16 controls.

Four parts, in the spirit of PyFlyt's controllers (design notes and the measurements
behind every protection: ``docs/autopilot.md``):

* :mod:`~.gains`: every gain and limit, from the aircraft profile's ``[autopilot]`` table;
* :mod:`~.guidance` (:meth:`Autopilot.set_command`, once per agent step): the command's
  specific force ``f = a_cmd - g_enu``; its part perpendicular to the velocity is what
  lift must supply, so ``nz = |f_perp| / g`` (clamped below ``n_f``) and the bank is the
  direction of ``f_perp`` about the velocity; the tangential part moves a speed reference;
* :mod:`~.loop` (:meth:`Autopilot.fly`, every FDM step): bank -> aileron, nz -> elevator
  with the g-limiter that holds ``|Nz| <= n_f + 0.1 g``, sideslip -> rudder, speed ->
  throttle and speed brake;
* :mod:`~.io`: the :class:`AircraftIO` protocol the back end implements (the controller
  knows no JSBSim property names).
"""

from __future__ import annotations

import math

from fdm_explorer.dynamics.autopilot.gains import AutopilotGains
from fdm_explorer.dynamics.autopilot.guidance import Guidance
from fdm_explorer.dynamics.autopilot.io import AircraftIO, HeldIO
from fdm_explorer.dynamics.autopilot.loop import FastLoop

__all__ = ["AircraftIO", "Autopilot", "AutopilotGains", "HeldIO"]


class Autopilot(Guidance, FastLoop):
    """One aircraft's acceleration autopilot (scalar; the back end holds one per aircraft).

    Args:
        gains: validated gains.
        n_f: normal overload limit [g].
        v_min_mps, v_max_mps: speed limits [m/s] the autopilot protects.
        dt_s: FDM step [s] (the inner loops' sample time).

    It protects the load factor (``|Nz| <= n_f + 0.1 g``, ``NZ_TOL_G`` in the tests) and the
    speed (the reference within the speed limits, less at high load and near v_min); the
    protections are in docs/autopilot.md."""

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
        self.aileron_authority = 1.0  # |aileron| limit from the g headroom, rate-limited up
        self.nz_ceiling_g = self.nz_max_g  # nz target ceiling after speed protection [g]
        self.speed_trend_mps2 = 0.0  # measured dv/dt over the last fly() call [m/s^2]
        self.gamma_limit_rad = 0.5 * math.pi  # flight-path angle limit of the protection [rad]
        self.gamma_protect_active = False  # did the last command's climb get limited
        self.vertical_mode = False  # near-vertical flight: roll on the body axis, not Euler bank
        self.vertical_roll_err_rad = 0.0  # vertical mode: roll error about the velocity [rad]
        self.schedule(0.0)
