"""One JSBSim FDM as the back end drives it: unit constants, the properties read and written
each FDM step and each agent step, the project's canonical initial-condition file, JSBSim's
console output silenced, the autopilot's IO on cached property nodes (:class:`LoopIO`) and
one FGFDMExec with its nodes and autopilot (:class:`JsbsimAircraft`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import jsbsim
import numpy as np
import pymap3d

from fdm_explorer.config import aircraft_dirs
from fdm_explorer.dynamics.autopilot import Autopilot
from fdm_explorer.dynamics.jsbsim_native import NativeLoop
from fdm_explorer.dynamics.jsbsim_trim import TrimEvaluator

FT_PER_M = 1.0 / 0.3048
M_PER_FT = 0.3048
M_PER_NMI = 1852.0
PA_PER_PSF = 47.880258889
# Beyond these the state is physically absurd for an F-16 (Mach ~2 top speed, ~15 km
# ceiling): JSBSim has blown up even if the numbers are still finite.
MAX_PLAUSIBLE_SPEED_MPS = 1500.0
MAX_PLAUSIBLE_HEIGHT_M = 40_000.0
# Ground contact: the CG below this height [m]. Larger than the distance from the CG of
# any of the F-16's structural contact points (fin tip ~3.3 m, wing tips ~4.9 m), so a
# structure strike ends the episode as "crashed" instead of flying on through contact
# forces (which show up as 15-20 g spikes in Nz/Ny on the last step).
CRASH_HEIGHT_M = 6.0
# 1: JSBSim burns no fuel (see _reset_one).
FUEL_FREEZE = 1.0
# Relative tolerance for "the FDM rate divides tau" (tau * rate must be an integer).
STEP_RATIO_RTOL = 1e-9

# JSBSim properties read every FDM step
READ_PROPS = {
    "bank_rad": "attitude/phi-rad",
    "nz_g": "accelerations/Nz",
    "ny_g": "accelerations/Ny",
    "beta_rad": "aero/beta-rad",
    "vt_fps": "velocities/vt-fps",
    "h_agl_ft": "position/h-agl-ft",
    "q_rad_s": "velocities/q-rad_sec",
}
# JSBSim properties written every FDM step (the autopilot's outputs, in this order)
WRITE_PROPS = (
    "fcs/aileron-cmd-norm",
    "fcs/elevator-cmd-norm",
    "fcs/rudder-cmd-norm",
    "fcs/throttle-cmd-norm",
    "fcs/speedbrake-cmd-norm",
)
# lift force [lbf] of the roll surfaces, read every FDM step when the model has it: the F-16's
# flaperons (trailing-edge flaps deflected differentially to roll) add net lift when rolling
# left and take it away when rolling right, up to ~2 g at 30-40 kPa (Autopilot.fly)
DIRECT_LIFT_PROPS = ("aero/coefficient/CLDflaps",)
WEIGHT_PROP = "inertia/weight-lbs"
# trim commands, zeroed before each trim
TRIM_PROPS = ("fcs/pitch-trim-cmd-norm", "fcs/roll-trim-cmd-norm", "fcs/yaw-trim-cmd-norm")
# read once per agent step
STATE_PROPS = {
    "lat_deg": "position/lat-geod-deg",
    "lon_deg": "position/long-gc-deg",
    "alt_ft": "position/geod-alt-ft",
    "v_north_fps": "velocities/v-north-fps",
    "v_east_fps": "velocities/v-east-fps",
    "v_down_fps": "velocities/v-down-fps",
    "qbar_psf": "aero/qbar-psf",
    "theta_rad": "attitude/theta-rad",
    "psi_rad": "attitude/psi-rad",
}


# A complete JSBSim initial condition, every value assigned rather than derived (format v2:
# ECEF position as x/y/z, local orientation, local-frame velocity so the IC's implied wind is
# exactly zero; 10 000 ft over lat 0, lon 0, flying north at 800 fps). Loaded before every
# reset so that the ``ic/*`` setters start from one IC state whatever was flown before.
# Without it the setters start from the last episode's IC: each derives the "wind" as
# (airspeed vector - ground velocity) of that state and updates the position from the
# previous one, so round-off residues (~1e-13 fps, 1 ulp of longitude) leak into the next
# episode and, through the trim's iterations, grow to ~1e-9 m differences in the trajectory.
def canonical_ic_path() -> str:
    """``aircraft/canonical-ic.xml``: the project's own IC file (not a JSBSim data file)."""
    for folder in aircraft_dirs():
        path = folder / CANONICAL_IC_FILE
        if path.is_file():
            return str(path)
    raise ValueError(
        f"missing initial-condition file {CANONICAL_IC_FILE!r} in "
        f"{', '.join(str(d) for d in aircraft_dirs())}"
    )


CANONICAL_IC_FILE = "canonical-ic.xml"


@contextmanager
def quiet_jsbsim() -> Iterator[None]:
    """JSBSim prints its banner from the FGFDMExec constructor unless JSBSIM_DEBUG=0."""
    old = os.environ.get("JSBSIM_DEBUG")
    os.environ["JSBSIM_DEBUG"] = "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["JSBSIM_DEBUG"]
        else:
            os.environ["JSBSIM_DEBUG"] = old


@contextmanager
def stdout_fd_silenced() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null: JSBSim's C++ trim reports ("Sorry, udot doesn't
    appear to be trimmable") go to std::cout whatever the debug level; the outcome is kept
    in ``JsbsimDynamics.trimmed`` instead."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class MapFrame:
    """:func:`fdm_explorer.core.geometry.geodetic_to_map` of one origin, its constants kept:
    the same pymap3d arithmetic (its numpy ``radians``, ``cos``, ``sin``, ``hypot``, the
    same expressions in the same order), bit for bit, without recomputing the origin's
    ECEF position and trigonometry at every call (~35 us a call there, ~10 here; once per
    agent step per aircraft)."""

    def __init__(self, origin: Any) -> None:
        ell = pymap3d.Ellipsoid.from_name("wgs84")
        self.a, self.b = ell.semimajor_axis, ell.semiminor_axis
        self.a2 = ell.semimajor_axis**2
        self.ba2 = (ell.semiminor_axis / ell.semimajor_axis) ** 2
        self.ground_alt_m = origin.ground_alt_m
        self.ox, self.oy, self.oz = pymap3d.geodetic2ecef(
            origin.lat_deg, origin.lon_deg, origin.ground_alt_m
        )
        lat0, lon0 = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
        self.c_lat0, self.s_lat0 = np.cos(lat0), np.sin(lat0)
        self.c_lon0, self.s_lon0 = np.cos(lon0), np.sin(lon0)

    def to_map(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """WGS-84 ``(lat, lon, alt)`` -> map ``(x, y, h)`` [m], as geodetic_to_map."""
        lat, lon = np.radians(lat_deg), np.radians(lon_deg)
        alt = self.ground_alt_m
        c_lat, s_lat = np.cos(lat), np.sin(lat)
        big_n = self.a2 / np.hypot(self.a * c_lat, self.b * s_lat)
        u = (big_n + alt) * c_lat * np.cos(lon) - self.ox
        v = (big_n + alt) * c_lat * np.sin(lon) - self.oy
        w = (big_n * self.ba2 + alt) * s_lat - self.oz
        t = self.c_lon0 * u + self.s_lon0 * v
        east = -self.s_lon0 * u + self.c_lon0 * v
        north = -self.s_lat0 * t + self.c_lat0 * w
        return float(east), float(north), alt_m - self.ground_alt_m


class LoopIO:
    """The few JSBSim properties :meth:`Autopilot.fly` reads and writes every FDM step
    (an :class:`~fdm_explorer.dynamics.autopilot.AircraftIO`; node methods bound once)."""

    min_height_m = CRASH_HEIGHT_M

    def __init__(
        self,
        fdm: Any,
        read_nodes: dict[str, Any],
        write_nodes: tuple[Any, ...],
        lift_nodes: list[Any],
    ) -> None:
        r = read_nodes
        self.run = fdm.run
        self._bank = r["bank_rad"].get_double_value
        self._nz = r["nz_g"].get_double_value
        self._ny = r["ny_g"].get_double_value
        self._beta = r["beta_rad"].get_double_value
        self._vt = r["vt_fps"].get_double_value
        self._h = r["h_agl_ft"].get_double_value
        self.pitch_rate = r["q_rad_s"].get_double_value  # body pitch rate [rad/s]
        self._lift = lift_nodes[0].get_double_value if lift_nodes else (lambda: 0.0)
        self._weight = fdm.get_property_manager().get_node(WEIGHT_PROP, False)
        self.inv_weight = 0.0
        self.setters = tuple(node.set_double_value for node in write_nodes)

    def update_weight(self) -> None:
        """Read the weight (once per agent step) that turns lift forces into g."""
        w = self._weight.get_double_value() if self._weight else 0.0
        self.inv_weight = 1.0 / w if w > 0.0 else 0.0

    def read(self) -> tuple[float, float, float, float, float, float, float]:
        """(bank [rad], nz [g], ny [g], beta [rad], speed [m/s], roll surfaces' lift [g],
        height [m])."""
        return (
            self._bank(),
            self._nz(),
            self._ny(),
            self._beta(),
            self._vt() * M_PER_FT,
            self._lift() * self.inv_weight,
            self._h() * M_PER_FT,
        )


class JsbsimAircraft:
    """One FGFDMExec with its cached property nodes and its autopilot."""

    def __init__(self, root_dir: str, model: str, dt_s: float, autopilot: Autopilot) -> None:
        with quiet_jsbsim():
            fdm = jsbsim.FGFDMExec(root_dir)
        fdm.set_debug_level(0)
        if not fdm.load_model(model):
            raise ValueError(f"JSBSim could not load model {model!r} from {root_dir!r}")
        fdm.disable_output()  # no CSV/socket output, whatever the model file declares
        fdm.set_dt(dt_s)
        self.fdm = fdm
        pm = fdm.get_property_manager()
        self.read_nodes = {k: pm.get_node(p, False) for k, p in READ_PROPS.items()}
        self.write_nodes = tuple(pm.get_node(p, True) for p in WRITE_PROPS)
        self.state_nodes = {k: pm.get_node(p, False) for k, p in STATE_PROPS.items()}
        missing = [READ_PROPS[k] for k, node in self.read_nodes.items() if not node]
        if missing:
            raise ValueError(f"JSBSim model {model!r} lacks properties {missing}")
        self.autopilot = autopilot
        lift = [pm.get_node(p, False) for p in DIRECT_LIFT_PROPS]
        self.io = LoopIO(fdm, self.read_nodes, self.write_nodes, [node for node in lift if node])
        self.get_qbar_psf = self.state_nodes["qbar_psf"].get_double_value  # type: ignore[union-attr]
        self.trim_evaluator = TrimEvaluator(fdm)  # the fast reset's residuals
        # the compiled fast loop on this FDM's C++ objects, or None: the Python loop
        order = ("bank_rad", "nz_g", "ny_g", "beta_rad", "vt_fps", "h_agl_ft", "q_rad_s")
        self.native = NativeLoop.build(
            fdm,
            [*(self.read_nodes[k] for k in order), lift[0] if lift and lift[0] else None],
            list(self.write_nodes),
        )

    def fly(self, n_steps: int) -> tuple[float, float, float, float, bool]:
        """``n_steps`` FDM steps with the autopilot's loops closed (:meth:`Autopilot.fly`,
        compiled when :attr:`native` is set): ``(nz_max, nz_min, ny_max, ny_min, stopped)``."""
        self.io.update_weight()
        if self.native is None:
            return self.autopilot.fly(n_steps, self.io)
        return self.native.fly(self.autopilot, n_steps, self.io.inv_weight, self.io.min_height_m)
