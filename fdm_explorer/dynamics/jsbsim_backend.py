"""JSBSim 6-DoF back end: JSBSim's own F-16 flown by the acceleration autopilot.

One ``FGFDMExec`` per aircraft, created once and reused across resets. Each agent step
hands the shared ENU acceleration command (SPEC section 3) to :class:`Autopilot`, which
sets its targets once and then runs its inner loops every FDM step; ``tau / dt`` FDM
steps make one agent step. JSBSim property names live in this module only; the hot ones
are cached as property nodes, so the 120 Hz loop does no string look-ups, and that loop
runs compiled on the FDM's C++ objects where it can
(:mod:`fdm_explorer.dynamics.jsbsim_native`; bit for bit the Python loop's flight).

Frames: the map frame is ENU about the geodetic origin ``(lat0, lon0, ground_alt_m)``
(pymap3d); JSBSim's terrain is set to ``ground_alt_m`` so its height above ground is the
map's height.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import jsbsim
import numpy as np

from fdm_explorer.core.geometry import map_to_geodetic
from fdm_explorer.dynamics.autopilot import Autopilot, AutopilotGains
from fdm_explorer.dynamics.base import ResetNeeded, Status, check_mask, mask_rows
from fdm_explorer.dynamics.jsbsim_fdm import (
    CRASH_HEIGHT_M,
    FT_PER_M,
    FUEL_FREEZE,
    M_PER_FT,
    M_PER_NMI,
    MAX_PLAUSIBLE_HEIGHT_M,
    MAX_PLAUSIBLE_SPEED_MPS,
    PA_PER_PSF,
    STEP_RATIO_RTOL,
    TRIM_PROPS,
    JsbsimAircraft,
    MapFrame,
    canonical_ic_path,
    stdout_fd_silenced,
)
from fdm_explorer.dynamics.jsbsim_trim import TrimCache, trimmed_controls

if TYPE_CHECKING:  # the profile types live in fdm_explorer.config
    from fdm_explorer.config import AircraftProfile
    from fdm_explorer.config import OriginConfig as GeodeticOrigin

#: The statuses as plain ints: comparing a numpy int8 with an ``IntEnum`` member costs
#: ~15 us in numpy's protocol probes (measured), once per aircraft and agent step.
_OK = int(Status.OK)
_DIVERGED = int(Status.DIVERGED)
_CRASHED = int(Status.CRASHED)
#: ``FGFDMExec::ResetToInitialConditions`` mode flag: reset without running the IC.
DONT_EXECUTE_RUN_IC = 2


class JsbsimDynamics:
    """N independent JSBSim aircraft behind the acceleration-command interface.

    Args:
        n: number of aircraft (one FGFDMExec each).
        tau_s: agent step [s]; ``tau_s * fdm_rate_hz`` must be an integer.
        profile: aircraft profile (``profile.jsbsim`` gives the model and FDM rate,
            ``profile.autopilot`` the raw gains).
        geo: geodetic origin of the map frame.
        root_dir: JSBSim data root; default ``jsbsim.get_default_root_dir()``.
        start_heights_m: ``(lowest, highest)`` height [m] the caller will start aircraft at,
            checked against the start envelope (:meth:`check_start`) at construction.
        fast_reset: reset by the fast path (:attr:`fast_reset`) instead of the full trim.

    Arrays (float64, updated in place): ``pos_m`` (n, 3) map ENU [m] (h above the map's
    ground), ``vel_mps`` (n, 3) [m/s], ``acc_mps2`` (n, 3) mean acceleration over the last
    agent step [m/s^2], ``nz``/``ny`` (n,) signed peak load factors [g], ``status`` (n,) int8
    :class:`Status`. Starts must lie in the start envelope (height in ``(CRASH_HEIGHT_M,
    start_h_max_m]``, below the profile's ceiling; speed in its range); :meth:`step` before
    every aircraft has been reset once raises :class:`ResetNeeded`."""

    can_clip = False  # a real aircraft cannot be clipped to the map

    def __init__(
        self,
        n: int,
        tau_s: float,
        profile: AircraftProfile,
        geo: GeodeticOrigin,
        *,
        root_dir: str | None = None,
        start_heights_m: tuple[float, float] | None = None,
        fast_reset: bool = False,
    ) -> None:
        settings = profile.jsbsim
        if settings is None:
            raise ValueError(f"aircraft profile {profile.name!r} has no [jsbsim] table")
        if n < 1:
            raise ValueError(f"number of aircraft must be >= 1, got {n}")
        rate_hz = float(settings.fdm_rate_hz)
        ratio = tau_s * rate_hz
        steps = round(ratio)
        if steps < 1 or abs(ratio - steps) > STEP_RATIO_RTOL * max(ratio, 1.0):
            raise ValueError(
                f"FDM rate {rate_hz} Hz does not divide the agent step tau = {tau_s} s "
                f"(tau * rate = {ratio:g}, must be a whole number of FDM steps)"
            )
        root = root_dir if root_dir is not None else jsbsim.get_default_root_dir()
        model = settings.model
        model_file = os.path.join(root, "aircraft", model, f"{model}.xml")
        if not os.path.isfile(model_file):
            raise ValueError(f"unknown JSBSim model {model!r} (no {model_file})")
        gains = AutopilotGains.from_mapping(profile.autopilot, profile.name, n_f=profile.n_f)
        self.n = n
        self.tau_s = float(tau_s)
        self.dt_s = 1.0 / rate_hz
        self.steps_per_agent_step = steps
        self.profile = profile
        self.geo = geo
        self.start_h_max_m = MAX_PLAUSIBLE_HEIGHT_M
        if settings.ceiling_m > 0.0:
            self.start_h_max_m = min(settings.ceiling_m - geo.ground_alt_m, MAX_PLAUSIBLE_HEIGHT_M)
        self._check_envelope(start_heights_m)
        self._aircraft = [
            JsbsimAircraft(
                root,
                model,
                self.dt_s,
                Autopilot(gains, profile.n_f, profile.v_min_mps, profile.v_max_mps, self.dt_s),
            )
            for _ in range(n)
        ]
        self.pos_m = np.zeros((n, 3))
        self.vel_mps = np.zeros((n, 3))
        self.acc_mps2 = np.zeros((n, 3))
        self.nz = np.ones(n)
        self.ny = np.zeros(n)
        self.status = np.zeros(n, dtype=np.int8)
        self.trimmed = np.zeros(n, dtype=bool)  # did JSBSim's trim succeed at the last reset
        self._placed = np.zeros(n, dtype=bool)  # reset at least once (else: at Earth's centre)
        self._frame = MapFrame(geo)  # geodetic -> map, the origin's constants kept
        self._all_placed = False  # (_placed.all(), once it is True)
        #: Reset by the fast path (cached trims and Newton steps) instead of JSBSim's full
        #: trim: the same episodes within the tolerance of docs/jsbsim.md, ~10x cheaper.
        self.fast_reset = bool(fast_reset)
        self._ic_path = canonical_ic_path()  # (found once: a search of the profile dirs)
        self._trim_cache = TrimCache()  # shared by the aircraft (one model, one rate)

    def _check_envelope(self, start_heights_m: tuple[float, float] | None) -> None:
        """Fail at construction when no start, or not every start the caller plans, can fly."""
        p = self.profile
        where = f"aircraft profile {p.name!r} (JSBSim)"
        h_top = self.start_h_max_m
        if h_top <= CRASH_HEIGHT_M:
            raise ValueError(
                f"{where}: ceiling_m = {p.jsbsim.ceiling_m:g} m above sea level is at or below "  # type: ignore[union-attr]
                f"the ground (ground_alt_m = {self.geo.ground_alt_m:g} m): no start height"
            )
        if start_heights_m is not None:
            lo, hi = (float(h) for h in start_heights_m)
            if not (CRASH_HEIGHT_M < lo and hi <= h_top):
                raise ValueError(
                    f"{where}: start heights [{lo:g}, {hi:g}] m (the scenario's spawn band) "
                    f"leave the start envelope {self._height_range()} m above the map ground"
                )
        v0 = p.start_speed_mps
        if not (0.0 < v0 and p.v_min_mps <= v0 <= p.v_max_mps):
            raise ValueError(
                f"{where}: start speed {v0:g} m/s is outside the speed envelope "
                f"[{p.v_min_mps:g}, {p.v_max_mps:g}] m/s (v_min_mps, v_max_mps), or not > 0"
            )

    def _height_range(self) -> str:
        return f"({CRASH_HEIGHT_M:g}, {self.start_h_max_m:g}]"

    # ------------------------------------------------------------------ reset
    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Place aircraft ``mask`` (all when None) at ``pos_m`` map ENU [m] flying
        ``vel_mps`` ENU [m/s]: ``(n, 3)`` arrays, or ``(k, 3)`` for the ``k`` rows of the
        mask (the :class:`~fdm_explorer.dynamics.base.Dynamics` contract).

        Heading, flight-path angle and speed come from ``vel_mps``; the aircraft is trimmed
        (JSBSim full trim, wings level; with :attr:`fast_reset` by Newton steps from its
        cell's cached trim, :mod:`fdm_explorer.dynamics.jsbsim_trim`, the full trim where
        that fails) with the engine running and the gear up. Every row is checked first
        (:meth:`check_start`): a rejected reset changes no aircraft.
        """
        mask = check_mask(mask, self.n)
        pos = mask_rows(pos_m, self.n, mask, "reset pos_m")
        vel = mask_rows(vel_mps, self.n, mask, "reset vel_mps")
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        self.check_start(pos, vel, idx)
        for j, i in enumerate(idx):
            self._reset_one(int(i), pos[j], vel[j])

    def check_start(
        self, pos_m: np.ndarray, vel_mps: np.ndarray, rows: np.ndarray | None = None
    ) -> None:
        """Raise a one-line ``ValueError`` unless every ``(k, 3)`` start state is finite and
        inside the start envelope (class docstring); ``rows`` labels them (default 0..k-1).
        Changes nothing."""
        pos = np.asarray(pos_m, dtype=np.float64).reshape(-1, 3)
        vel = np.asarray(vel_mps, dtype=np.float64).reshape(-1, 3)
        p = self.profile
        for j in range(pos.shape[0]):
            i = j if rows is None else int(rows[j])
            where = f"JSBSim start of aircraft {i}"
            if not (np.all(np.isfinite(pos[j])) and np.all(np.isfinite(vel[j]))):
                raise ValueError(f"{where}: non-finite pos {pos[j]} or vel {vel[j]}")
            speed = float(np.linalg.norm(vel[j]))
            if speed <= 0.0:
                raise ValueError(f"{where}: zero velocity {vel[j]}")
            if not p.v_min_mps <= speed <= p.v_max_mps:
                raise ValueError(
                    f"{where}: speed {speed:g} m/s is outside the {p.name!r} speed envelope "
                    f"[{p.v_min_mps:g}, {p.v_max_mps:g}] m/s (v_min_mps, v_max_mps)"
                )
            h = float(pos[j, 2])
            if not CRASH_HEIGHT_M < h <= self.start_h_max_m:
                what = "at or below ground contact" if h <= CRASH_HEIGHT_M else "above the ceiling"
                raise ValueError(
                    f"{where}: height h = {h:g} m is {what} (allowed: {self._height_range()} m "
                    f"above the map ground, ceiling_m = {p.jsbsim.ceiling_m:g} m above sea level)"  # type: ignore[union-attr]
                )

    def _reset_one(self, i: int, pos: np.ndarray, vel: np.ndarray) -> None:
        speed = float(np.linalg.norm(vel))
        craft = self._aircraft[i]
        gamma_deg = math.degrees(math.asin(max(-1.0, min(1.0, vel[2] / speed))))
        if not (self.fast_reset and self._fast_trim(i, pos, vel, speed, gamma_deg)):
            self._set_start(craft, pos, vel, speed, gamma_deg)
            self.trimmed[i] = self._full_trim(craft.fdm)
        fdm = craft.fdm
        nz = craft.read_nodes["nz_g"].get_double_value()  # type: ignore[union-attr]
        craft.autopilot.reset(speed, float(fdm["fcs/throttle-cmd-norm"]), nz)
        self.status[i] = _OK
        self._placed[i] = True
        self._read_state(i)
        self.acc_mps2[i] = 0.0
        self.nz[i] = nz
        self.ny[i] = craft.read_nodes["ny_g"].get_double_value()  # type: ignore[union-attr]

    def _set_start(
        self,
        craft: JsbsimAircraft,
        pos: np.ndarray,
        vel: np.ndarray,
        speed: float,
        gamma_deg: float,
        run_ic: bool = True,
    ) -> None:
        """Put the FDM at the start ``(pos, vel)``, engine running, gear up, every control
        and trim command at zero: what the trim (full or fast) starts from. ``run_ic``
        False: JSBSim's reset does not evaluate the model (the fast path evaluates it)."""
        geo = self.geo
        lat, lon, alt = map_to_geodetic(pos[0], pos[1], pos[2], geo)
        heading_deg = math.degrees(math.atan2(vel[0], vel[1])) % 360.0
        fdm = craft.fdm
        # Start from one canonical IC state (see _CANONICAL_IC_XML), then set ours: the same
        # (pos, vel) then gives bit-identical trajectories whatever was flown before.
        fdm.get_ic().load(self._ic_path, False)
        for prop, value in (
            ("ic/lat-geod-deg", float(lat)),
            ("ic/long-gc-deg", float(lon)),
            ("ic/terrain-elevation-ft", geo.ground_alt_m * FT_PER_M),
            ("ic/h-sl-ft", float(alt) * FT_PER_M),  # reads back as geod-alt within 5 cm at 8 km
            ("ic/vt-fps", speed * FT_PER_M),
            ("ic/gamma-deg", gamma_deg),
            ("ic/psi-true-deg", heading_deg),
            ("ic/phi-deg", 0.0),
            ("ic/beta-deg", 0.0),
            ("ic/p-rad_sec", 0.0),
            ("ic/q-rad_sec", 0.0),
            ("ic/r-rad_sec", 0.0),
        ):
            fdm[prop] = value
        fdm.reset_to_initial_conditions(0 if run_ic else DONT_EXECUTE_RUN_IC)
        fdm["simulation/frame"] = 0  # the frame counter is not reset by JSBSim
        fdm["propulsion/set-running"] = -1
        # Fuel frozen at the model's initial load (3000 lb): at full afterburner it lasts
        # ~270 s, less than a 400 s episode, and a flame-out glide is not what the env is
        # about; a constant mass also keeps the dynamics the same all episode long.
        fdm["propulsion/fuel_freeze"] = FUEL_FREEZE
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["gear/gear-pos-norm"] = 0.0
        for node in craft.write_nodes:
            node.set_double_value(0.0)  # type: ignore[union-attr]
        for prop in TRIM_PROPS:  # the trim starts from zero trims, not the last episode's
            fdm[prop] = 0.0

    @staticmethod
    def _full_trim(fdm: Any) -> bool:
        """JSBSim's full trim (steady flight at the IC's gamma, wings level); False when it
        fails (the aircraft flies on untrimmed: the autopilot settles it)."""
        try:
            with stdout_fd_silenced():
                fdm.do_trim(1)
            return True
        except jsbsim.TrimFailureError:
            return False

    def _fast_trim(
        self, i: int, pos: np.ndarray, vel: np.ndarray, speed: float, gamma_deg: float
    ) -> bool:
        """The fast reset (:mod:`fdm_explorer.dynamics.jsbsim_trim`): the start as drawn,
        trimmed by Newton steps from its cell's cached trim; False (nothing to rely on in
        the FDM) when the cell has no trim or the steps do not converge."""
        craft = self._aircraft[i]
        cache = self._trim_cache
        key = cache.key(speed, float(pos[2]), gamma_deg)

        def node_trim() -> np.ndarray | None:
            v_n, h_n, g_n = cache.node(key)
            g = math.radians(g_n)
            if not (
                self.profile.v_min_mps <= v_n <= self.profile.v_max_mps
                and CRASH_HEIGHT_M < h_n <= self.start_h_max_m
            ):
                return None
            n_vel = np.array([0.0, v_n * math.cos(g), v_n * math.sin(g)])
            self._set_start(craft, np.array([0.0, 0.0, h_n]), n_vel, v_n, g_n)
            return trimmed_controls(craft.fdm) if self._full_trim(craft.fdm) else None

        cell = cache.cell(key, node_trim, craft.trim_evaluator)
        if cell is not None:
            self._set_start(craft, pos, vel, speed, gamma_deg, run_ic=False)
            if cache.solve(cell[0], cell[1], craft.trim_evaluator):
                cache.fast += 1
                self.trimmed[i] = True
                return True
        cache.full += 1
        return False

    def _state(self, i: int) -> tuple[float, float, float, float, float, float]:
        """Aircraft ``i``'s map position [m] and ENU velocity [m/s] as read from JSBSim."""
        s = self._aircraft[i].state_nodes
        x, y, h = self._frame.to_map(
            s["lat_deg"].get_double_value(),  # type: ignore[union-attr]
            s["lon_deg"].get_double_value(),  # type: ignore[union-attr]
            s["alt_ft"].get_double_value() * M_PER_FT,  # type: ignore[union-attr]
        )
        return (
            x,
            y,
            h,
            s["v_east_fps"].get_double_value() * M_PER_FT,  # type: ignore[union-attr]
            s["v_north_fps"].get_double_value() * M_PER_FT,  # type: ignore[union-attr]
            -s["v_down_fps"].get_double_value() * M_PER_FT,  # type: ignore[union-attr]
        )

    def _read_state(self, i: int) -> None:
        x, y, h, ve, vn, vu = self._state(i)
        self.pos_m[i] = (x, y, h)
        self.vel_mps[i] = (ve, vn, vu)

    # ------------------------------------------------------------------ step
    def step(self, accel_cmd_enu: np.ndarray) -> None:
        """Fly one agent step: ``accel_cmd_enu`` (n, 3) ENU acceleration command [m/s^2]."""
        self._check_placed("step")
        cmd = np.asarray(accel_cmd_enu, dtype=np.float64).reshape(self.n, 3)
        for i in range(self.n):
            if self.status[i] != _OK:
                continue  # frozen until reset
            self._step_one(i, cmd[i])

    def step_hold_targets(self) -> None:
        """Fly one agent step on the autopilots' current targets, without a new command.

        For step-response tests: set ``autopilots[i].nz_target_g`` etc., then call this.
        """
        self._check_placed("step_hold_targets")
        for i in range(self.n):
            if self.status[i] == _OK:
                self._fly_one(i)

    def __reduce__(self) -> Any:
        """Copies and pickles are refused in one line: each aircraft is a live C++ JSBSim
        FDM, which cannot be copied (``copy.deepcopy``, ``pickle``, a forked snapshot)."""
        raise TypeError(
            "a JSBSim env (its dynamics) cannot be copied or pickled: each "
            "aircraft is a live JSBSim FDM (C++). Make another env instead "
            "(gym.make(..., dynamics='jsbsim')) and reset it with the same seed "
            "and options to fly the same episode"
        )

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        return self.__reduce__()

    def _check_placed(self, what: str) -> None:
        if self._all_placed:
            return
        self._all_placed = bool(self._placed.all())
        if not self._all_placed:
            never = np.flatnonzero(~self._placed).tolist()
            raise ResetNeeded(
                f"JsbsimDynamics.{what}: aircraft {never} were never reset "
                "(no initial state): call reset(pos_m, vel_mps) first"
            )

    @property
    def autopilots(self) -> list[Autopilot]:
        """The per-aircraft autopilots (read their targets; set them for step responses)."""
        return [craft.autopilot for craft in self._aircraft]

    def _step_one(self, i: int, cmd: np.ndarray) -> None:
        v = self.vel_mps[i]
        craft = self._aircraft[i]
        craft.autopilot.set_command(
            (float(cmd[0]), float(cmd[1]), float(cmd[2])),
            (float(v[0]), float(v[1]), float(v[2])),
            self._body_up_enu(i),
        )
        self._fly_one(i)

    def _body_up_enu(self, i: int) -> tuple[float, float, float]:
        """The body's up axis (-z_body, the positive-nz lift direction) in ENU: a vector
        that stays well defined in vertical flight, where the Euler bank does not."""
        s = self._aircraft[i].state_nodes
        phi = self._aircraft[i].read_nodes["bank_rad"].get_double_value()  # type: ignore[union-attr]
        theta = s["theta_rad"].get_double_value()  # type: ignore[union-attr]
        psi = s["psi_rad"].get_double_value()  # type: ignore[union-attr]
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        sp, cp = math.sin(psi), math.cos(psi)
        # z_body in NED = (cf st cp + sf sp, cf st sp - sf cp, cf ct); up = -z_body, in ENU
        return (sf * cp - cf * st * sp, -(cf * st * cp + sf * sp), cf * ct)

    def _fly_one(self, i: int) -> None:
        """tau/dt FDM steps with the inner loops closed; then update the state arrays."""
        craft = self._aircraft[i]
        v_start = tuple(self.vel_mps[i].tolist())
        ap = craft.autopilot
        ap.schedule(craft.get_qbar_psf() * PA_PER_PSF)
        nz_hi, nz_lo, ny_hi, ny_lo, crashed = craft.fly(self.steps_per_agent_step)
        nz_peak = nz_hi if nz_hi >= -nz_lo else nz_lo
        ny_peak = ny_hi if ny_hi >= -ny_lo else ny_lo
        self._finish_step(i, v_start, nz_peak, ny_peak, crashed)

    def _finish_step(
        self, i: int, v_start: tuple[float, ...], nz_peak: float, ny_peak: float, crashed: bool
    ) -> None:
        # (scalar arithmetic: numpy's per-call cost on 3-vectors was a measured share of
        # the agent step; the values are the same IEEE operations)
        x, y, h, ve, vn, vu = self._state(i)
        isfinite = math.isfinite
        finite = (
            isfinite(x)
            and isfinite(y)
            and isfinite(h)
            and isfinite(ve)
            and isfinite(vn)
            and isfinite(vu)
            and isfinite(nz_peak)
            and isfinite(ny_peak)
        )
        absurd = finite and (
            math.sqrt(ve * ve + vn * vn + vu * vu) > MAX_PLAUSIBLE_SPEED_MPS
            or h > MAX_PLAUSIBLE_HEIGHT_M
        )
        if not finite or absurd:
            self.status[i] = _DIVERGED  # the last finite values are kept
            self.vel_mps[i] = v_start
            self.acc_mps2[i] = 0.0
            return
        self.pos_m[i] = (x, y, h)
        self.vel_mps[i] = (ve, vn, vu)
        tau = self.tau_s
        self.acc_mps2[i] = (
            (ve - v_start[0]) / tau,
            (vn - v_start[1]) / tau,
            (vu - v_start[2]) / tau,
        )
        self.nz[i] = nz_peak
        self.ny[i] = ny_peak
        if crashed or h <= CRASH_HEIGHT_M:
            self.status[i] = _CRASHED

    # ------------------------------------------------------------------ introspection
    def property_value(self, i: int, prop: str) -> float:
        """Read any JSBSim property of aircraft ``i`` (diagnostics and tests; not hot)."""
        return float(self._aircraft[i].fdm[prop])

    def _fdm(self, i: int) -> Any:
        """The FGFDMExec of aircraft ``i`` (tests and diagnostics only)."""
        return self._aircraft[i].fdm

    def flight_state(self, i: int) -> dict[str, float]:
        """What a ground station shows of aircraft ``i`` (telemetry,
        ``fdm_explorer.ground.telemetry``):
        ``roll_rad``, ``pitch_rad``, ``yaw_rad`` (Euler angles of the body, NED, yaw from
        true north), ``airspeed_mps`` (true airspeed) and ``throttle`` (0..1)."""
        fdm = self._aircraft[i].fdm
        return {
            "roll_rad": float(fdm["attitude/phi-rad"]),
            "pitch_rad": float(fdm["attitude/theta-rad"]),
            "yaw_rad": float(fdm["attitude/psi-rad"]),
            "airspeed_mps": float(fdm["velocities/vtrue-kts"]) * M_PER_NMI / 3600.0,
            "throttle": float(fdm["fcs/throttle-pos-norm"]),
        }
