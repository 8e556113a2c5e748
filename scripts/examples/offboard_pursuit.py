"""Fly the UCAV from outside over MAVLink: a guidance law as offboard acceleration setpoints.

A MAVLink 2 peer (system 255 component 190 by default, as a ground station) of the
simulation run as a vehicle with ``--offboard``. It acts only on what it receives:

- the UCAV from ``LOCAL_POSITION_NED`` (the vehicle's map frame as NED about the origin,
  x north, y east, z down; velocities NED) [m, m/s];
- the target from ``ADSB_VEHICLE`` (latitude/longitude degE7, geometric altitude mm,
  heading cdeg, horizontal and vertical velocity cm/s), turned into the same local NED
  frame about ``HOME_POSITION`` (the origin) the way the vehicle builds its map frame
  (:func:`adsb_to_ned`); ADS-B carries no time, so a report is stamped with the
  simulated time of the latest timestamped message (the vehicle sends both in the same
  tick) and extrapolated at constant velocity to the time of each UCAV position;

and, on every ``LOCAL_POSITION_NED`` (10 Hz of simulated time) once both are known, sends
``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED`` with a ``type_mask`` that
ignores position, velocity, yaw and yaw rate: the acceleration [m/s^2, NED, kinematic, not
a specific force] of the guidance law:

- ``pursuit``: turn the velocity onto the line of sight at ``gain`` [1/s] times the angle
  between them (a turn rate demand), ``a = V * gain * angle`` perpendicular to the velocity;
- ``pn``: proportional navigation ``a = N * V_c * (omega x los^)`` with ``N = gain``
  while the target is inside a +-60 deg cone ahead, pure-pursuit turns (default pursuit
  gain) outside it (PN alone cannot bring a target from behind into view);

plus ``--thrust`` along the velocity (the vehicle clips each setpoint to the overload
limits of its shared acceleration command, so the default asks for full thrust). GCS
heartbeats go out at 1 Hz (wall clock). It exits when the vehicle says the last of
``--episodes`` episodes ended (its STATUSTEXT ``episode N end: ...``), or when the vehicle
has been silent for ``--silence`` seconds, printing what it saw: the vehicle's STATUSTEXTs,
setpoints sent, episodes ended, the final and closest distance to the target.

Usage: the vehicle streams to a fixed address (``udpout``, as to QGroundControl) and this
peer listens there (``udpin``), answering to where the frames come from. Start the peer
first, then the simulation::

    python scripts/examples/offboard_pursuit.py --mavlink udpin:127.0.0.1:14551 \\
        --law pn --episodes 2
    fdm-explorer demo --offboard --mavlink udpout:127.0.0.1:14551 --speed 5 --episodes 2

(``fdm-explorer evaluate --offboard --mavlink udpout:127.0.0.1:14551 ...`` works alike.)
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The vehicle this peer flies (the simulation's system and component).
VEHICLE_SYSTEM, VEHICLE_COMPONENT = 1, 1
#: GCS heartbeat period [s, wall clock].
HEARTBEAT_PERIOD_S = 1.0
#: Default pursuit turn-rate gain [1/s] and PN navigation constant.
PURSUIT_GAIN_PER_S = 2.5
PN_GAIN = 4.0
#: PN flies while the line of sight is within this angle of the velocity [deg].
PN_CONE_DEG = 60.0
#: Default acceleration along the velocity [m/s^2]: above any tangential bound of the
#: shipped aircraft (8 g), so the vehicle's clip makes it full thrust.
THRUST_MPS2 = 80.0
#: Ask for HOME_POSITION (streamed every 2 s of simulated time) when it has not come this
#: long [s, wall clock] after the vehicle was first heard.
HOME_WAIT_S = 2.0
#: STATUSTEXT text length of one chunk (MAVLink 2).
STATUSTEXT_LEN = 50
EPISODE_END = re.compile(r"episode (\d+) end\b")


# ---------------------------------------------------------------------- geometry, laws


def adsb_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, home: tuple[float, float, float]
) -> np.ndarray:
    """A WGS-84 position -> the vehicle's local NED [m] about ``home`` ``(lat_deg, lon_deg,
    alt_m)``: north/east of the ground point (pymap3d, at the home's ellipsoid height)
    and down = home altitude - altitude: the vehicle's own map frame
    (:func:`fdm_explorer.core.geometry.geodetic_to_map`, x east, y north, h up) as NED."""
    from fdm_explorer.config import OriginConfig
    from fdm_explorer.core.geometry import enu_to_ned, geodetic_to_map

    lat0, lon0, alt0 = home
    x, y, h = geodetic_to_map(
        lat_deg, lon_deg, alt_m, OriginConfig(lat_deg=lat0, lon_deg=lon0, ground_alt_m=alt0)
    )
    return enu_to_ned(np.array([float(x), float(y), float(h)]))


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = float(np.linalg.norm(v))
    return (v / n if n > 0.0 else np.zeros(3)), n


def pursuit_accel(rel_m: np.ndarray, vel_mps: np.ndarray, gain_per_s: float) -> np.ndarray:
    """Pure pursuit [m/s^2]: perpendicular to ``vel_mps``, turning it onto ``rel_m`` (the
    line of sight) at ``gain_per_s`` times the angle between them (any frame)."""
    v_hat, speed = _unit(vel_mps)
    d_hat, _ = _unit(rel_m)
    cos = float(np.clip(v_hat @ d_hat, -1.0, 1.0))
    perp = d_hat - cos * v_hat
    perp_hat, p_norm = _unit(perp)
    if p_norm < 1e-9 and cos < 0.0:  # straight behind: turn in the horizontal plane
        perp_hat, _ = _unit(np.array([-v_hat[1], v_hat[0], 0.0]))
    return perp_hat * (speed * gain_per_s * math.acos(cos))


def pn_accel(
    rel_m: np.ndarray,
    vel_mps: np.ndarray,
    target_vel_mps: np.ndarray,
    gain: float,
    pursuit_gain_per_s: float = PURSUIT_GAIN_PER_S,
) -> np.ndarray:
    """Proportional navigation ``N V_c (omega x los^)`` [m/s^2] inside the cone ahead,
    pure pursuit outside it (any frame)."""
    los, r = _unit(rel_m)
    v_hat, _ = _unit(vel_mps)
    if r == 0.0 or los @ v_hat < math.cos(math.radians(PN_CONE_DEG)):
        return pursuit_accel(rel_m, vel_mps, pursuit_gain_per_s)
    v_rel = target_vel_mps - vel_mps
    omega = np.cross(rel_m, v_rel) / (r * r)
    closing = max(0.0, -float(los @ v_rel))
    return gain * closing * np.cross(omega, los)


# ---------------------------------------------------------------------- the peer


@dataclass
class TargetReport:
    """One ADS-B report in local NED, at simulated time ``t_s``."""

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray

    def at(self, t_s: float) -> np.ndarray:
        """The position extrapolated at constant velocity to ``t_s`` [m, NED]."""
        return self.pos_ned_m + self.vel_ned_mps * (t_s - self.t_s)


@dataclass
class Seen:
    """What the peer saw and did."""

    setpoints: int = 0
    episodes_ended: int = 0
    final_distance_m: float = math.nan
    min_distance_m: float = math.inf
    texts: list[str] = field(default_factory=list)


class OffboardPeer:
    """The MAVLink peer: reads the telemetry, sends a setpoint per UCAV position."""

    def __init__(
        self, url: str, law: str, gain: float, thrust_mps2: float, system: int, component: int
    ) -> None:
        from fdm_explorer.ground.mavlink import mavutil

        mu = mavutil()
        self.mod = mu.mavlink
        try:
            self.conn = mu.mavlink_connection(url, source_system=system, source_component=component)
        except Exception as exc:  # noqa: BLE001 (socket, resolver: one line)
            raise ValueError(
                f"--mavlink {url!r}: cannot open it ({type(exc).__name__}: {exc})"
            ) from None
        self.url = url
        self.law = law
        self.gain = gain
        self.thrust = thrust_mps2
        self.home: tuple[float, float, float] | None = None
        self.target: TargetReport | None = None
        self.icao: int | None = None
        self.time_s = 0.0  # simulated time of the latest timestamped message
        self.seen = Seen()
        self._chunks: dict[int, list[str]] = {}
        m = self.mod
        self.type_mask = (
            m.POSITION_TARGET_TYPEMASK_X_IGNORE
            | m.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | m.POSITION_TARGET_TYPEMASK_Z_IGNORE
            | m.POSITION_TARGET_TYPEMASK_VX_IGNORE
            | m.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | m.POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | m.POSITION_TARGET_TYPEMASK_YAW_IGNORE
            | m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        )

    def accel_ned(
        self, rel_m: np.ndarray, vel_mps: np.ndarray, target_vel_mps: np.ndarray
    ) -> np.ndarray:
        """The law's acceleration [m/s^2, NED] plus the thrust along the velocity."""
        if self.law == "pn":
            a = pn_accel(rel_m, vel_mps, target_vel_mps, self.gain)
        else:
            a = pursuit_accel(rel_m, vel_mps, self.gain)
        v_hat, _ = _unit(vel_mps)
        return a + self.thrust * v_hat

    def run(self, episodes: int, silence_s: float, wait_s: float) -> Seen:
        """Fly until ``episodes`` episodes ended (0: until the vehicle is silent)."""
        start = time.monotonic()
        heard_at: float | None = None
        first_heard, asked = 0.0, False
        next_heartbeat = 0.0
        while True:
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            now = time.monotonic()
            if heard_at is not None and now >= next_heartbeat:
                next_heartbeat = now + HEARTBEAT_PERIOD_S
                self.conn.mav.heartbeat_send(
                    self.mod.MAV_TYPE_GCS,
                    self.mod.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    self.mod.MAV_STATE_ACTIVE,
                )
            if (
                msg is None
                or msg.get_type() == "BAD_DATA"
                or msg.get_srcSystem() != VEHICLE_SYSTEM
                or msg.get_srcComponent() != VEHICLE_COMPONENT
            ):
                if heard_at is None and now - start > wait_s:
                    raise ValueError(
                        f"no vehicle {VEHICLE_SYSTEM}:{VEHICLE_COMPONENT} heard "
                        f"on {self.url} in {wait_s:g} s (is the simulation "
                        "streaming there with --mavlink udpout:HOST:PORT?)"
                    )
                if heard_at is not None and now - heard_at > silence_s:
                    print(f"offboard_pursuit: vehicle silent for {silence_s:g} s")
                    break
                continue
            if heard_at is None:
                first_heard = now
            elif self.home is None and not asked and now - first_heard > HOME_WAIT_S:
                asked = True  # the link has an address to answer to
                self._request_home()
            heard_at = now
            if self._handle(msg) and 0 < episodes <= self.seen.episodes_ended:
                break
        self._flush_texts()
        return self.seen

    def _request_home(self) -> None:
        self.conn.mav.command_long_send(
            VEHICLE_SYSTEM,
            VEHICLE_COMPONENT,
            self.mod.MAV_CMD_REQUEST_MESSAGE,
            0,
            self.mod.MAVLINK_MSG_ID_HOME_POSITION,
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def _handle(self, msg: Any) -> bool:
        """Handle one message of the vehicle; True when it ended an episode."""
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            self.time_s = msg.time_boot_ms * 1e-3
        if kind == "HOME_POSITION":
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "ADSB_VEHICLE":
            self._adsb(msg)
        elif kind == "LOCAL_POSITION_NED":
            self._local_position(msg)
        elif kind == "STATUSTEXT":
            return self._statustext(msg)
        return False

    def _adsb(self, msg: Any) -> None:
        if self.home is None:
            return
        if self.icao is None:
            self.icao = msg.ICAO_address
        if msg.ICAO_address != self.icao:
            return  # follow the first aircraft reported
        hdg = math.radians(msg.heading * 1e-2)
        h = msg.hor_velocity * 1e-2
        vel = np.array([h * math.cos(hdg), h * math.sin(hdg), -msg.ver_velocity * 1e-2])
        pos = adsb_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.altitude * 1e-3, self.home)
        self.target = TargetReport(self.time_s, pos, vel)

    def _local_position(self, msg: Any) -> None:
        if self.target is None:
            return
        own = np.array([msg.x, msg.y, msg.z], dtype=float)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        rel = self.target.at(self.time_s) - own
        d = float(np.linalg.norm(rel))
        self.seen.final_distance_m = d
        self.seen.min_distance_m = min(self.seen.min_distance_m, d)
        a = self.accel_ned(rel, vel, self.target.vel_ned_mps)
        self.conn.mav.set_position_target_local_ned_send(
            msg.time_boot_ms,
            VEHICLE_SYSTEM,
            VEHICLE_COMPONENT,
            self.mod.MAV_FRAME_LOCAL_NED,
            self.type_mask,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            float(a[0]),
            float(a[1]),
            float(a[2]),
            0.0,
            0.0,
        )
        self.seen.setpoints += 1

    def _statustext(self, msg: Any) -> bool:
        """Print the vehicle's text (reassembling MAVLink 2 chunks); True at an episode
        end."""
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
        ident = getattr(msg, "id", 0)
        if ident == 0:
            return self._said(text)
        if ident not in self._chunks:
            self._flush_texts()
        self._chunks.setdefault(ident, []).append(text)
        if len(text) < STATUSTEXT_LEN:
            return self._said("".join(self._chunks.pop(ident)))
        return False

    def _flush_texts(self) -> None:
        for ident in list(self._chunks):
            self._said("".join(self._chunks.pop(ident)))

    def _said(self, text: str) -> bool:
        print(f"vehicle: {text}", flush=True)
        self.seen.texts.append(text)
        if text.startswith("episode ") and " start" in text:
            self.target = None  # a new episode: a new target track
        if EPISODE_END.match(text):
            self.seen.episodes_ended += 1
            return True
        return False

    def close(self) -> None:
        self.conn.close()


# ---------------------------------------------------------------------- command line


def _positive(text: str, flag: str, zero_ok: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and (value >= 0.0 if zero_ok else value > 0.0)):
        what = "a finite number >= 0" if zero_ok else "a finite number > 0"
        raise ValueError(f"{flag} {text!r} must be {what}")
    return value


def _id(text: str, flag: str, lo: int) -> int:
    if not re.fullmatch(r"\d{1,3}", text.strip()) or not lo <= int(text) <= 255:
        raise ValueError(f"{flag} {text!r} must be an integer in {lo}-255")
    return int(text)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"offboard_pursuit: {message} (see --help)\n")


def main(argv: list[str] | None = None) -> int:
    p = _Parser(
        prog="offboard_pursuit.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    p.add_argument(
        "--mavlink",
        required=True,
        metavar="URL",
        help="pymavlink connection string where the vehicle streams, e.g. "
        "udpin:127.0.0.1:14551 for a simulation run with --mavlink "
        "udpout:127.0.0.1:14551",
    )
    p.add_argument(
        "--law",
        choices=("pursuit", "pn"),
        default="pursuit",
        help="guidance law (default: %(default)s)",
    )
    p.add_argument(
        "--gain",
        default=None,
        metavar="N",
        help=f"pursuit turn-rate gain [1/s] (default {PURSUIT_GAIN_PER_S:g}) or PN "
        f"navigation constant (default {PN_GAIN:g})",
    )
    p.add_argument(
        "--thrust",
        default=str(THRUST_MPS2),
        metavar="MPS2",
        help="acceleration along the velocity [m/s^2], clipped by the vehicle "
        "(default: %(default)s, full thrust)",
    )
    p.add_argument(
        "--episodes",
        default="0",
        metavar="N",
        help="exit after the vehicle ended this many episodes (default 0: when it goes silent)",
    )
    p.add_argument(
        "--silence",
        default="3",
        metavar="SECONDS",
        help="exit when the vehicle is silent this long [s] (default: %(default)s)",
    )
    p.add_argument(
        "--wait",
        default="60",
        metavar="SECONDS",
        help="give up when no vehicle is heard within this long [s] (default: %(default)s)",
    )
    p.add_argument("--system", default="255", help="own system id (default: %(default)s)")
    p.add_argument("--component", default="190", help="own component id (default: %(default)s)")
    args = p.parse_args(argv)
    peer = None
    try:
        from fdm_explorer.ground.mavlink.vehicle import check_url

        url = check_url(args.mavlink)
        gain = (
            (PN_GAIN if args.law == "pn" else PURSUIT_GAIN_PER_S)
            if args.gain is None
            else _positive(args.gain, "--gain")
        )
        thrust = _positive(args.thrust, "--thrust", zero_ok=True)
        if not re.fullmatch(r"\d{1,6}", args.episodes.strip()):
            raise ValueError(f"--episodes {args.episodes!r} must be a whole number >= 0")
        episodes = int(args.episodes)
        silence = _positive(args.silence, "--silence")
        wait = _positive(args.wait, "--wait")
        system = _id(args.system, "--system", 1)
        component = _id(args.component, "--component", 0)
        peer = OffboardPeer(url, args.law, gain, thrust, system, component)
        print(
            f"offboard_pursuit: {args.law} (gain {gain:g}) as {system}:{component} on {url}",
            flush=True,
        )
        seen = peer.run(episodes, silence, wait)
    except ValueError as exc:
        print(f"offboard_pursuit: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("offboard_pursuit: interrupted", file=sys.stderr)
        return 130
    finally:
        if peer is not None:
            peer.close()
    print(
        f"offboard_pursuit: {seen.setpoints} setpoints sent, {seen.episodes_ended} "
        f"episodes ended; final distance {seen.final_distance_m:.0f} m (closest "
        f"{seen.min_distance_m:.0f} m)",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
