"""Guidance, once per agent step: the ENU acceleration command -> the fast loop's targets
(normal load factor ``nz_target_g``, bank ``bank_target_rad`` or, near the vertical, a roll
error about the velocity, and the speed reference's slope ``speed_rate_mps2``), after the
speed and climb protections (docs/autopilot.md)."""

from __future__ import annotations

import math

from fdm_explorer.config import G_MPS2  # the g of the shared command layer (SPEC section 3)


def clip(x: float, lo: float, hi: float) -> float:
    """``x`` limited to ``[lo, hi]`` (scalar; cheaper than numpy in the 120 Hz loop)."""
    return lo if x < lo else hi if x > hi else x


class Guidance:
    """The per-agent-step half of :class:`~fdm_explorer.dynamics.autopilot.Autopilot`
    (state set up by its ``__init__``/``reset``)."""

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
        protection (docs/autopilot.md). Near vertical flight (``|gamma| >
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
        ceiling, gamma_lim = self._protection_limits(speed)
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
                    f_lat, f_nor, f_perp_g, ceiling
                )
            else:
                # direction of the required lift undefined: hold the bank target, signed nz
                self.nz_target_g = math.copysign(f_perp_g, f_nor * math.cos(self.bank_target_rad))
        # tangential acceleration moves the speed reference; kinematic a_tan = f_tan - g_tan
        self.speed_rate_mps2 = f_tan - G_MPS2 * uz
        self.speed_ref_mps = clip(
            self.speed_ref_mps, speed - g.speed_ref_window_mps, speed + g.speed_ref_window_mps
        )

    def _protection_limits(self, speed: float) -> tuple[float, float]:
        """The speed protection's limits at ``speed`` [m/s] (module docstring of
        :mod:`fdm_explorer.dynamics.autopilot`): the nz ceiling [g] and the flight-path angle
        limit [rad], both kept on the autopilot for diagnostics."""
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
        return ceiling, gamma_lim

    def _vertical_targets(
        self,
        px: float,
        py: float,
        pz: float,
        ux: float,
        uy: float,
        uz: float,
        lift_dir_enu: tuple[float, float, float] | None,
        ceiling: float,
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
        f_side = (
            (ly * pz - lz * py) * ux + (lz * px - lx * pz) * uy + (lx * py - ly * px) * uz
        ) / G_MPS2
        f_perp_g = math.hypot(f_up, f_side)
        if f_perp_g < g.bank_hold_below_g:
            self.nz_target_g = f_up
        else:
            self.vertical_roll_err_rad, self.nz_target_g = self._roll_and_pull(
                f_side, f_up, f_perp_g, ceiling
            )

    def _roll_and_pull(
        self, f_side: float, f_up: float, f_perp_g: float, ceiling: float
    ) -> tuple[float, float]:
        """``(roll angle [rad], nz target [g])`` that give the perpendicular force with
        components ``f_side`` (to the right) and ``f_up`` (any one unit) and size
        ``f_perp_g`` [g]: a small downward force is pushed with negative nz rather than
        rolled inverted; a pull is clamped to ``ceiling``."""
        if f_up < 0.0 and f_perp_g <= -self.gains.nz_min_g:
            return math.atan2(-f_side, -f_up), -f_perp_g
        return math.atan2(f_side, f_up), min(f_perp_g, ceiling)
