"""The fast loop, every FDM step (120 Hz by default): bank -> aileron (a roll-rate demand
in the F-16's fly-by-wire), nz -> elevator (PI around the pitch fly-by-wire, with the
g-limiter), sideslip -> rudder (P), speed -> throttle (PI; afterburner the upper half) and
the speed brake; plus the dynamic-pressure gain schedule, once per agent step."""

from __future__ import annotations

import math
from typing import Any

from fdm_explorer.config import G_MPS2
from fdm_explorer.dynamics.autopilot.guidance import clip
from fdm_explorer.dynamics.autopilot.io import AircraftIO, HeldIO

#: 1/g [s^2/m] (nz from an acceleration in the hot loop).
INV_G = 1.0 / G_MPS2


class FastLoop:
    """The per-FDM-step half of :class:`~fdm_explorer.dynamics.autopilot.Autopilot`
    (state set up by its ``__init__``/``reset``)."""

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
            scale = clip(ratio, g.nz_gain_scale_min, g.nz_gain_scale_max)
            kp_scale = scale
            knee = g.nz_kp_knee_qbar_pa
            if qbar_pa > knee:  # above the knee kp falls faster than 1/q (module docstring)
                kp_scale = clip(
                    g.nz_gain_ref_qbar_pa / knee * (knee / qbar_pa) ** g.nz_gain_scale_power,
                    g.nz_gain_scale_min,
                    g.nz_gain_scale_max,
                )
        self.nz_gain_scale = scale
        self._nz_kp = kp_scale * g.nz_kp_per_g
        self._nz_ki_dt = scale * g.nz_ki_per_g_s * self.dt_s
        self._nz_klim = scale * g.nz_limit_gain_per_g

    def step(
        self,
        bank_rad: float,
        nz_g: float,
        beta_rad: float,
        speed_mps: float,
        direct_lift_g: float = 0.0,
    ) -> tuple[float, float, float, float, float]:
        """One inner-loop update (every FDM step), for tests and diagnostics.

        Args: Euler bank [rad], normal load factor [g], sideslip [rad], true airspeed [m/s],
        the part of nz the control surfaces give directly [g] (see :class:`AircraftIO`).
        Returns: (aileron, elevator, rudder, throttle, speedbrake) JSBSim normalised commands
        (elevator negative = nose up, JSBSim's sign). Same code as :meth:`fly` (one step of
        it with these measurements and no FDM).
        """
        io = HeldIO((bank_rad, nz_g, 0.0, beta_rad, speed_mps, direct_lift_g, 1.0))
        self.fly(1, io)
        return io.out[0], io.out[1], io.out[2], io.out[3], io.out[4]

    def native_constants(self, n_steps: int, inv_weight: float, min_height_m: float) -> list[float]:
        """The constants :meth:`fly` binds before its loop, as a list in the order of the
        compiled loop (:mod:`fdm_explorer.dynamics.jsbsim_native`): the same expressions,
        so that loop computes what :meth:`fly` does, bit for bit."""
        g = self.gains
        dt = self.dt_s
        nz_base = min(self.nz_target_g, 1.0)
        return [
            1.0 if self.vertical_mode else 0.0,
            self.bank_target_rad,
            g.bank_kp_per_rad,
            self.vertical_roll_err_rad,
            g.vertical_roll_fraction
            * self.vertical_roll_err_rad
            / (math.pi * max(n_steps, 1) * dt),
            self._aileron_drop,
            self._inv_nf_minus_1,
            g.aileron_per_g_headroom,
            g.aileron_free_above_headroom_g,
            nz_base,
            self.nz_target_g - nz_base,
            g.roll_unload_power,
            self._nz_step_g,
            self._nz_kp,
            self._nz_ki_dt,
            self._nz_klim,
            g.nz_ff_per_g,
            g.nz_integrator_limit,
            self._nz_limit_g,
            g.nz_limit_lead_s,
            self._nz_rate_alpha,
            1.0 / dt,
            g.nz_limit_q_lead_s,
            g.beta_kp_per_rad,
            g.speed_kp_per_mps,
            g.speed_ki_per_mps_s * dt,
            self.speed_rate_mps2 * dt,
            self._ref_lo,
            self._ref_hi,
            self._speedbrake_below,
            g.speedbrake_max_nz_g,
            min_height_m,
            inv_weight,
            dt,
            g.aileron_recovery_per_s * dt,
        ]

    def native_fill(self, p: Any, n_steps: int, inv_weight: float) -> None:
        """Write into ``p`` (a float64 array laid out by :meth:`native_constants`) the
        entries that change between agent steps, by the same expressions: the rest depend
        on the gains and limits only, fixed at construction."""
        dt = self.dt_s
        nz_t = self.nz_target_g
        nz_base = min(nz_t, 1.0)
        vert_err = self.vertical_roll_err_rad
        p[0] = 1.0 if self.vertical_mode else 0.0
        p[1] = self.bank_target_rad
        p[3] = vert_err
        p[4] = self.gains.vertical_roll_fraction * vert_err / (math.pi * max(n_steps, 1) * dt)
        p[9] = nz_base
        p[10] = nz_t - nz_base
        p[13] = self._nz_kp
        p[14] = self._nz_ki_dt
        p[15] = self._nz_klim
        p[26] = self.speed_rate_mps2 * dt
        p[32] = inv_weight

    def native_state(self) -> list[float]:
        """The state :meth:`fly` carries from call to call, in the compiled loop's order."""
        return [
            self.nz_ref_g,
            self.nz_integral,
            self.nz_prev_g,
            self.nz_rate_g_per_s,
            self.throttle_integral,
            self.speed_ref_mps,
            self.aileron_authority,
        ]

    def native_finish(self, state: Any, n_done: int, v_now: float, v_start: float) -> None:
        """Take back :meth:`native_state` (``state``: a float64 array) after the compiled
        loop, as :meth:`fly` ends."""
        (
            self.nz_ref_g,
            self.nz_integral,
            self.nz_prev_g,
            self.nz_rate_g_per_s,
            self.throttle_integral,
            self.speed_ref_mps,
            self.aileron_authority,
        ) = state.tolist()
        if n_done > 0 and v_now == v_now:  # (not NaN)
            self.speed_trend_mps2 = (v_now - v_start) / (n_done * self.dt_s)

    def fly(self, n_steps: int, io: AircraftIO) -> tuple[float, float, float, float, bool]:
        """Close the inner loops for ``n_steps`` FDM steps (the 120 Hz hot path).

        Each step: read the measurements (``io.read()``), run the four loops below, write
        the commands, advance the FDM (``io.run()``). It stops early when the height is not
        above ``io.min_height_m`` (ground contact, or NaN).

        Returns ``(nz_max, nz_min, ny_max, ny_min, stopped)``: the extremes of nz and ny
        over the start and after every step, and whether the height check stopped it.
        (Hot path: per-agent-step constants are bound to locals, clips are inlined.)

        It stays one function on purpose: it runs 120 times per simulated second per
        aircraft in pure Python, and splitting its four loops into calls costs a measured
        share of the JSBSim env's step (scripts/bench_jsbsim.py); each loop is one
        commented block instead. On JSBSim the back end flies its compiled twin
        (:mod:`fdm_explorer.dynamics.jsbsim_native`, block for block the same arithmetic,
        fed by :meth:`native_constants`); a change here must be made there too
        (``tests/test_jsbsim_native.py`` compares the two bit for bit).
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
        ail_back = g.aileron_recovery_per_s * dt  # authority comes back at most this per step
        ail_auth = self.aileron_authority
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
            room = 1.0 if room >= ail_free_room else 0.0 if room < 0.0 else ail_per_room * room
            # (falls at once, comes back at a limited rate: no relay at the headroom's edge)
            ail_auth = room if room < ail_auth + ail_back else ail_auth + ail_back
            ail_max = ail_auth if ail_auth < ail_max else ail_max
            ail = -ail_max if ail < -ail_max else ail_max if ail > ail_max else ail

            # ---- pitch: nz reference -> PI + g-limiter -> elevator (nose-up positive here)
            # roll, then pull: the target's part above 1 g x cos(bank error)**p while rolling
            c = cos(err)
            nzt = nz_base + nz_excess * c**unload_p if nz_excess > 0.0 and c > 0.0 else nz_base
            nzt = lim_hi if nzt > lim_hi else nzt  # (a target set past the limit: the limit)
            # slew-limited reference (the F-16's nz is non-minimum-phase)
            nz_ref = (
                nz_ref - nz_step
                if nzt < nz_ref - nz_step
                else nz_ref + nz_step
                if nzt > nz_ref + nz_step
                else nzt
            )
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
        self.aileron_authority = ail_auth
        if n_done > 0 and v_now == v_now:  # (not NaN)
            self.speed_trend_mps2 = (v_now - v_start) / (n_done * dt)
        return nz_hi, nz_lo, ny_hi, ny_lo, stopped
