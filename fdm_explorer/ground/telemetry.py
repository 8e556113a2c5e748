"""What a ground tool sees of a running episode: geodetic samples between agent steps.

The simulation advances one agent cycle ``tau`` at a time; ground tools (MAVLink,
Tacview) want a smooth stream at their own rates. :class:`EpisodeSampler` keeps the
states at both ends of the last cycle and gives :class:`Sample` objects at any time in
between: positions and velocities on the cubic Hermite curve through both ends, JSBSim's
attitude (or, for the point mass, that of a coordinated aircraft flying the motion), and
WGS-84 coordinates through the scenario's origin (``alt_m`` the height, ``height_m`` above
the map's ground). No wind blows; ``throttle`` is in ``[0, 1]``. docs/ground-tools.md
("The pace" and the message tables) says how the tools see them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fdm_explorer.config import G_MPS2, OriginConfig, Scenario
from fdm_explorer.core.geometry import MIN_SPEED_FOR_DIRECTION_MPS, enu_to_ned, map_to_geodetic


@dataclass(frozen=True)
class Sample:
    """One instant of one episode as a ground tool shows it.

    Positions: map frame ``(x east, y north, h)`` [m] and geodetic; velocities NED [m/s];
    angles [rad] (roll right wing down positive, pitch nose up positive, yaw from true
    north clockwise in ``[0, 2 pi)``).
    """

    episode: int
    time_s: float  # simulated time since the episode's start
    pos_m: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float  # WGS-84 height, shown as altitude above mean sea level
    height_m: float  # above the map's ground (the origin, "home")
    vel_ned_mps: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    airspeed_mps: float
    throttle: float  # 0..1
    target_pos_m: tuple[float, float, float]
    target_lat_deg: float
    target_lon_deg: float
    target_alt_m: float
    target_vel_ned_mps: tuple[float, float, float]
    distance_m: float
    boot_s: float = 0.0  # simulated time since the stream started (all episodes)

    @property
    def groundspeed_mps(self) -> float:
        return math.hypot(self.vel_ned_mps[0], self.vel_ned_mps[1])

    @property
    def climb_mps(self) -> float:
        return -self.vel_ned_mps[2]

    @property
    def course_rad(self) -> float:
        """Track over the ground from true north, ``[0, 2 pi)``."""
        return wrap_2pi(math.atan2(self.vel_ned_mps[1], self.vel_ned_mps[0]))

    @property
    def target_course_rad(self) -> float:
        return wrap_2pi(math.atan2(self.target_vel_ned_mps[1], self.target_vel_ned_mps[0]))


class SampleSink(Protocol):
    """A consumer of an episode stream (MAVLink vehicle, Tacview recorder)."""

    def begin_episode(self, episode: int, scenario: Scenario, what: str) -> None:
        """Episode ``episode`` starts; ``what`` names the policy and back end in words."""

    def sample(self, s: Sample) -> None:
        """The state at ``s.time_s`` (called in time order)."""

    def end_episode(self, episode: int, metrics: dict[str, Any]) -> None:
        """Episode ``episode`` ended with ``metrics`` (its episode metrics)."""


def wrap_2pi(angle_rad: float) -> float:
    """``angle`` in ``[0, 2 pi)``."""
    out = math.fmod(angle_rad, 2.0 * math.pi)
    out = out + 2.0 * math.pi if out < 0.0 else out
    return 0.0 if out >= 2.0 * math.pi else out


def derived_attitude(vel_enu: np.ndarray, acc_enu: np.ndarray) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` [rad] of a point mass flying ``vel_enu`` with kinematic
    acceleration ``acc_enu`` (both ENU, ``(3,)``), as described in the module docstring."""
    vx, vy, vz = (float(c) for c in vel_enu)
    horiz = math.hypot(vx, vy)
    speed = math.hypot(horiz, vz)
    if speed <= MIN_SPEED_FOR_DIRECTION_MPS:
        return 0.0, 0.0, 0.0
    pitch = math.asin(max(-1.0, min(1.0, vz / speed)))
    if horiz > MIN_SPEED_FOR_DIRECTION_MPS:
        yaw = wrap_2pi(math.atan2(vx, vy))
        sp, cp = vy / horiz, vx / horiz
    else:  # vertical: the frame of SPEC §2 (heading east)
        yaw, sp, cp = math.pi / 2.0, 0.0, 1.0
    st, ct = vz / speed, horiz / speed
    fx, fy, fz = float(acc_enu[0]), float(acc_enu[1]), float(acc_enu[2]) + G_MPS2
    f_lat = fx * sp - fy * cp  # along X_c (right, horizontal)
    f_nor = fz * ct - (fx * cp + fy * sp) * st  # along Z_c (upward normal)
    roll = math.atan2(f_lat, f_nor) if (f_lat or f_nor) else 0.0
    return roll, pitch, yaw


@dataclass
class _Ends:
    """The state of one end of a cycle (one aircraft of a simulator)."""

    time_s: float
    pos: np.ndarray
    vel: np.ndarray
    target_pos: np.ndarray
    target_vel: np.ndarray
    acc: np.ndarray
    attitude: tuple[float, float, float] | None  # JSBSim's (roll, pitch, yaw)
    airspeed_mps: float | None
    throttle: float
    geo: np.ndarray | None = None  # (2, 2, 3): UCAV/target x lat/lon x (at, d/dx, d/dy)


#: Step [m] of the finite differences of the local geodetic linearisation.
GEO_STEP_M = 1.0


def _geo_linearisation(
    ucav_pos: np.ndarray, target_pos: np.ndarray, origin: OriginConfig
) -> np.ndarray:
    """Latitude and longitude [deg] of both bodies and their derivatives along map x and
    y [deg/m], from one :func:`map_to_geodetic` call. Within a cycle (at most a few
    hundred metres from an end) the linearised position is off by about
    ``d^2 / (2 R)``: ~1 mm at 120 m, a tenth of MAVLink's 1e-7 deg resolution."""
    pts = np.array([ucav_pos, target_pos])
    xs = np.concatenate([pts[:, 0], pts[:, 0] + GEO_STEP_M, pts[:, 0]])
    ys = np.concatenate([pts[:, 1], pts[:, 1], pts[:, 1] + GEO_STEP_M])
    lat, lon, _ = map_to_geodetic(xs, ys, np.zeros(6), origin)
    lat, lon = np.asarray(lat).reshape(3, 2), np.asarray(lon).reshape(3, 2)
    out = np.empty((2, 2, 3))
    for b in range(2):
        for k, v in enumerate((lat, lon)):
            out[b, k] = (
                v[0, b],
                (v[1, b] - v[0, b]) / GEO_STEP_M,
                (v[2, b] - v[0, b]) / GEO_STEP_M,
            )
    return out


def _hermite(
    p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, dt: float, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at fraction ``s`` of a cycle of ``dt`` seconds."""
    s2, s3 = s * s, s * s * s
    pos = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * dt * v0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * dt * v1
    )
    vel = (
        (6 * s2 - 6 * s) * p0 / dt
        + (3 * s2 - 4 * s + 1) * v0
        + (-6 * s2 + 6 * s) * p1 / dt
        + (3 * s2 - 2 * s) * v1
    )
    return pos, vel


def _lerp_angle(a0: float, a1: float, s: float) -> float:
    d = math.remainder(a1 - a0, 2.0 * math.pi)
    return a0 + s * d


class EpisodeSampler:
    """Samples of episode ``episode`` of aircraft ``row`` of a :class:`TrackingSim`.

    Call :meth:`start` after the reset and :meth:`advance` after every step; then
    :meth:`at` gives the state at any time of the last cycle (``prev.time_s`` to
    ``cur.time_s``).
    """

    def __init__(self, origin: OriginConfig, row: int = 0) -> None:
        self.origin = origin
        self.row = row
        self.episode = 0
        self.prev: _Ends | None = None
        self.cur: _Ends | None = None
        #: Added to an episode's time to give :attr:`Sample.boot_s`.
        self.boot_offset_s = 0.0

    def _ends(self, sim: Any, time_s: float) -> _Ends:
        i = self.row
        state = getattr(sim.ucav, "flight_state", None)
        fs = state(i) if state is not None else None
        if fs is not None:
            att = (fs["roll_rad"], fs["pitch_rad"], fs["yaw_rad"])
            airspeed, throttle = fs["airspeed_mps"], fs["throttle"]
        else:
            att, airspeed = None, None
            throttle = 0.5 * (float(sim.last_action[i, 1]) + 1.0)
        pos, tpos = sim.ucav.pos_m[i].copy(), sim.target.pos_m[i].copy()
        return _Ends(
            time_s,
            pos,
            sim.ucav.vel_mps[i].copy(),
            tpos,
            sim.target.vel_mps[i].copy(),
            sim.ucav.acc_mps2[i].copy(),
            att,
            airspeed,
            throttle,
            _geo_linearisation(pos, tpos, self.origin),
        )

    def start(self, sim: Any, episode: int) -> None:
        """The episode has just been reset."""
        self.episode = episode
        ends = self._ends(sim, float(sim.step_count[self.row] * sim.tau_s))
        ends.acc = np.zeros(3)  # nothing achieved before the first cycle
        self.prev = self.cur = ends

    def advance(self, sim: Any) -> None:
        """The simulator has stepped once."""
        self.prev = self.cur
        self.cur = self._ends(sim, float(sim.step_count[self.row] * sim.tau_s))

    @property
    def time_s(self) -> float:
        """The end of the last cycle [s]."""
        assert self.cur is not None, "start() first"
        return self.cur.time_s

    def at(self, time_s: float) -> Sample:
        """The sample at ``time_s`` inside the last cycle (clamped to it)."""
        p, c = self.prev, self.cur
        assert p is not None and c is not None, "start() first"
        dt = c.time_s - p.time_s
        s = 1.0 if dt <= 0.0 else min(1.0, max(0.0, (time_s - p.time_s) / dt))
        if dt <= 0.0:
            pos, vel, tpos, tvel = c.pos, c.vel, c.target_pos, c.target_vel
        else:
            pos, vel = _hermite(p.pos, p.vel, c.pos, c.vel, dt, s)
            tpos, tvel = _hermite(p.target_pos, p.target_vel, c.target_pos, c.target_vel, dt, s)
        if c.attitude is not None:
            a0 = p.attitude if p.attitude is not None else c.attitude
            roll = _lerp_angle(a0[0], c.attitude[0], s)
            pitch = a0[1] + s * (c.attitude[1] - a0[1])
            yaw = wrap_2pi(_lerp_angle(a0[2], c.attitude[2], s))
            roll = math.remainder(roll, 2.0 * math.pi)
            a_prev = p.airspeed_mps if p.airspeed_mps is not None else c.airspeed_mps
            airspeed = float(a_prev + s * (c.airspeed_mps - a_prev))  # type: ignore[operator]
        else:
            roll, pitch, yaw = derived_attitude(vel, c.acc if dt > 0.0 else p.acc)
            airspeed = float(np.linalg.norm(vel))
        near = p if s < 0.5 else c  # linearised about the nearer end of the cycle
        lat, lon = np.empty(2), np.empty(2)
        for b, (q, q_end) in enumerate(((pos, near.pos), (tpos, near.target_pos))):
            g = near.geo[b]  # type: ignore[index]
            dx, dy = q[0] - q_end[0], q[1] - q_end[1]
            lat[b] = g[0, 0] + g[0, 1] * dx + g[0, 2] * dy
            lon[b] = g[1, 0] + g[1, 1] * dx + g[1, 2] * dy
        alt = self.origin.ground_alt_m + np.array([pos[2], tpos[2]])
        vn, ve, vd = (float(c) for c in enu_to_ned(vel))
        tn, te, td = (float(c) for c in enu_to_ned(tvel))
        return Sample(
            episode=self.episode,
            time_s=float(time_s),
            pos_m=(float(pos[0]), float(pos[1]), float(pos[2])),
            lat_deg=float(lat[0]),
            lon_deg=float(lon[0]),
            alt_m=float(alt[0]),
            height_m=float(pos[2]),
            vel_ned_mps=(vn, ve, vd),
            roll_rad=float(roll),
            pitch_rad=float(pitch),
            yaw_rad=float(yaw),
            airspeed_mps=airspeed,
            throttle=float(min(1.0, max(0.0, c.throttle))),
            target_pos_m=(float(tpos[0]), float(tpos[1]), float(tpos[2])),
            target_lat_deg=float(lat[1]),
            target_lon_deg=float(lon[1]),
            target_alt_m=float(alt[1]),
            target_vel_ned_mps=(tn, te, td),
            distance_m=float(np.linalg.norm(tpos - pos)),
            boot_s=self.boot_offset_s + float(time_s),
        )
