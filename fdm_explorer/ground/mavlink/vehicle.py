"""The simulation as a MAVLink vehicle: telemetry out, ground-station protocol, offboard in.

A :class:`Vehicle` is a :class:`~fdm_explorer.ground.telemetry.SampleSink`: fed the samples of
a live run (:class:`~fdm_explorer.ground.live.LiveStream`), it streams, as system 1 component 1
in MAVLink 2 (common dialect), at rates like an autopilot's (:data:`STREAM_PERIODS_S`,
simulated time; changed by ``MAV_CMD_SET_MESSAGE_INTERVAL``):

====================  ======  ====================================================
message               rate    content
====================  ======  ====================================================
HEARTBEAT             1 Hz    fixed wing, armed, active during an episode (standby
                              between episodes); wall clock, so a ground station at
                              any ``--speed`` keeps the link
SYS_STATUS            1 Hz    sensors present and healthy; input frames dropped
GPS_RAW_INT           5 Hz    3-D fix, position, ground speed, course
GLOBAL_POSITION_INT   10 Hz   position, altitude, height above home, velocity NED
LOCAL_POSITION_NED    10 Hz   map frame as NED about the origin (x north = map y)
ATTITUDE              20 Hz   roll, pitch, yaw and body rates
VFR_HUD               4 Hz    airspeed, ground speed, heading, throttle, climb
HOME_POSITION         0.5 Hz  the scenario's origin on the ground (also on request)
ADSB_VEHICLE          2 Hz    the target (callsign TARGET, simulated, geometric
                              altitude; coordinates, altitude, heading, horizontal
                              and vertical velocity and callsign flagged valid)
====================  ======  ====================================================

Time fields (``time_boot_ms``, ``time_usec``) are the simulated time since the run
started. A ground station is answered as ArduPilot or PX4 SITL would: the parameter
protocol over :func:`vehicle_params` (the scenario's settings, read-only; ``SIM_SPEED``
and ``OFFB_TIMEOUT`` writable), ``AUTOPILOT_VERSION`` through ``MAV_CMD_REQUEST_MESSAGE`` (and
``MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES``; ``PROTOCOL_VERSION`` is not in the common
dialect of pymavlink, so its request is unsupported, as on ArduPilot), ``HOME_POSITION``, message
intervals, ``TIMESYNC``, an empty mission list (uploads refused), and ``COMMAND_ACK``
``MAV_RESULT_UNSUPPORTED`` for any other command. A ground station's heartbeat is noticed
and logged; no listener at all is normal.

Input is read when the run polls (:meth:`Vehicle.poll`): per poll at most
:data:`INPUT_BUDGET_S` of work plus the message in hand, and :data:`INPUT_BUDGET_BYTES`
plus one datagram; what is left waits for the next poll. Garbage, floods, truncated
frames, bad CRCs, unknown message ids and values no handler expects cost that bounded
time and are counted (``SYS_STATUS.errors_comm``), never raised; a parameter list is
answered at most once per :data:`PARAM_LIST_EVERY_S` per sender (no amplification).

Offboard (``offboard=True``): ``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED``
whose ``type_mask`` uses all three acceleration fields (and not as a force) sets the
acceleration command [m/s^2, NED]; :meth:`Vehicle.offboard_action` turns it into the
shared action (:meth:`~fdm_explorer.core.command.AccelerationCommand.to_action`, turn
direction kept), so the overload limits apply. Other setpoints are rejected with a
STATUSTEXT; with no accepted setpoint for ``OFFB_TIMEOUT`` seconds of simulated time
(:data:`OFFBOARD_TIMEOUT_S`) the command is zero acceleration, said in a STATUSTEXT.

Signing (``signing_key``): :mod:`fdm_explorer.ground.mavlink.signing`, link id 0; unsigned or
badly signed input is dropped and counted, telemetry is signed.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import select
import socket
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer import __version__
from fdm_explorer.config import AircraftProfile, OriginConfig, Scenario
from fdm_explorer.ground.mavlink import dialect, mavutil
from fdm_explorer.ground.mavlink.signing import DROPPED_REASON as SIGNATURE_DROPPED
from fdm_explorer.ground.mavlink.tlog import TlogWriter
from fdm_explorer.ground.telemetry import Sample

log = logging.getLogger("fdm_explorer.ground.mavlink")

SYSTEM_ID, COMPONENT_ID = 1, 1
#: Where QGroundControl listens by default.
DEFAULT_URL = "udpout:127.0.0.1:14550"
#: Connection strings accepted (pymavlink's): ``scheme:host:port``.
URL_SCHEMES = ("udpout", "udpin", "udp", "udpbcast", "tcp", "tcpin")
#: Default period [s, simulated] of each streamed message (HEARTBEAT: wall clock).
STREAM_PERIODS_S = {
    "SYS_STATUS": 1.0, "GPS_RAW_INT": 0.2, "GLOBAL_POSITION_INT": 0.1,
    "LOCAL_POSITION_NED": 0.1, "ATTITUDE": 0.05, "VFR_HUD": 0.25, "HOME_POSITION": 2.0,
    "ADSB_VEHICLE": 0.5,
}
HEARTBEAT_PERIOD_S = 1.0
#: A ground station silent this long [s, wall clock] is reported lost.
GCS_TIMEOUT_S = 5.0
#: Most work [s] and bytes one poll spends on input (the flood bound).
INPUT_BUDGET_S = 0.002
INPUT_BUDGET_BYTES = 65_536
#: A sender's PARAM_REQUEST_LIST is answered at most once per this many seconds [wall
#: clock]: each answer is one PARAM_VALUE per parameter, so a flood would amplify.
PARAM_LIST_EVERY_S = 1.0
#: The same STATUSTEXT (by reason) at most once per this many seconds [wall clock].
STATUSTEXT_EVERY_S = 1.0
#: Slowest pace ``SIM_SPEED`` may set (times real time; 0 is as fast as it goes).
MIN_SPEED = 1e-3
#: Default offboard setpoint timeout [s, simulated].
OFFBOARD_TIMEOUT_S = 1.0
#: The target's 24-bit ICAO address (a self-assigned, non-allocated one) and callsign.
TARGET_ICAO = 0xF0D001
TARGET_CALLSIGN = "TARGET"
INT16_MAX = 32767
UINT16_MAX = 65535
#: STATUSTEXT text length (MAVLink 2 chunks longer texts).
STATUSTEXT_LEN = 50


def check_url(url: str, flag: str = "--mavlink") -> str:
    """``url`` if it is a connection string ``scheme:host:port`` of :data:`URL_SCHEMES`;
    one-line ``ValueError`` otherwise."""
    m = re.fullmatch(r"([a-z]+):([^:\s]+):(\d{1,5})", str(url).strip())
    if m is None or m.group(1) not in URL_SCHEMES or not 0 < int(m.group(3)) < 65536:
        raise ValueError(f"{flag} {url!r} must be a connection string SCHEME:HOST:PORT with "
                         f"SCHEME one of {', '.join(URL_SCHEMES)} and PORT in 1-65535 "
                         f"(e.g. {DEFAULT_URL}, where QGroundControl listens)")
    return str(url).strip()


@dataclass
class Param:
    """One vehicle parameter (MAVLink param protocol; values travel as float32)."""

    name: str
    value: float
    read_only: bool = True
    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False
    doc: str = ""

    @property
    def param_type(self) -> int:
        mav = dialect()
        return mav.MAV_PARAM_TYPE_INT32 if self.integer else mav.MAV_PARAM_TYPE_REAL32


def vehicle_params(scenario: Scenario, profile: AircraftProfile, dynamics: str, *,
                   speed: float, offboard_timeout_s: float) -> list[Param]:
    """The parameters a ground station sees: the scenario's main settings, read-only
    (changing them mid-episode would change the task under the policy), and the two a
    ground station may set: ``SIM_SPEED`` (times real time, 0 = as fast as it goes) and
    ``OFFB_TIMEOUT`` (offboard setpoint timeout [s])."""
    ep, m, o = scenario.episode, scenario.map, scenario.origin
    ro = [
        ("SCN_LEVEL", ep.level, True, "difficulty level"),
        ("SCN_TAU_S", ep.cycle_s, False, "agent cycle [s]"),
        ("SCN_DURATION_S", ep.duration_s, False, "episode length [s]"),
        ("SCN_CAPTURE_M", ep.capture_distance_m, False, "capture distance [m]"),
        ("SCN_DYN_JSBSIM", 1 if dynamics == "jsbsim" else 0, True, "1: JSBSim, 0: kinematic"),
        ("MAP_HALF_W_M", m.half_width_m, False, "map half width [m]"),
        ("MAP_H_MIN_M", m.h_min_m, False, "lowest height [m]"),
        ("MAP_H_MAX_M", m.h_max_m, False, "highest height [m]"),
        ("TGT_SPEED_MPS", scenario.target.speed_mps, False, "target speed [m/s]"),
        ("AC_NF", profile.n_f, False, "normal overload limit [g]"),
        ("AC_NG", profile.n_g, False, "tangential overload limit [g]"),
        ("AC_VMIN_MPS", profile.v_min_mps, False, "lowest speed [m/s]"),
        ("AC_VMAX_MPS", profile.v_max_mps, False, "highest speed [m/s]"),
        ("ORIGIN_LAT_DEG", o.lat_deg, False, "origin latitude [deg]"),
        ("ORIGIN_LON_DEG", o.lon_deg, False, "origin longitude [deg]"),
        ("ORIGIN_ALT_M", o.ground_alt_m, False, "origin ground altitude [m]"),
    ]
    params = [Param(n, float(v), True, integer=i, doc=d) for n, v, i, d in ro]
    params.append(Param("SIM_SPEED", 0.0 if math.isinf(speed) else float(speed), False,
                        0.0, 1e6, doc="times real time, 0 = as fast as it goes"))
    params.append(Param("OFFB_TIMEOUT", float(offboard_timeout_s), False, 0.05, 3600.0,
                        doc="offboard setpoint timeout [s of simulated time]"))
    return params


def _ascii(text: str) -> bytes:
    return text.encode("ascii", "replace")


class Vehicle:
    """System 1 component 1 on ``url`` (see the module docstring).

    Args:
        url: pymavlink connection string (:func:`check_url`).
        scenario, profile, dynamics: what flies (parameters, home, messages); a replay
            gives ``scenario = profile = None`` and the ``params`` and ``origin`` (home) of
            its log instead.
        tlog: path of a ``.tlog`` recording every frame sent and received, stamped with
            the vehicle's clock (the wall time of the start plus the simulated time).
        signing_key: 32-byte MAVLink 2 secret key (signing on, link id 0).
        offboard: fly ``SET_POSITION_TARGET_LOCAL_NED`` acceleration setpoints.
        speed: the run's pace (``SIM_SPEED``); ``on_speed`` is called when a ground
            station sets it.
        on_log: where the vehicle's log lines go (default: the module logger).
    """

    def __init__(self, url: str, scenario: Scenario | None, profile: AircraftProfile | None,
                 dynamics: str, *, tlog: str | Path | None = None,
                 params: list[Param] | None = None, origin: OriginConfig | None = None,
                 signing_key: bytes | None = None, offboard: bool = False,
                 speed: float = 1.0, offboard_timeout_s: float = OFFBOARD_TIMEOUT_S,
                 on_speed: Callable[[float], None] | None = None,
                 on_log: Callable[[str], None] | None = None) -> None:
        self.url = check_url(url)
        self.mav_mod = dialect()
        self.scenario = scenario
        self.profile = profile
        self.dynamics = dynamics
        self.offboard = offboard
        self.on_speed = on_speed
        self._log = on_log or log.info
        if scenario is None or profile is None:  # a replay: what the log holds
            if params is None or origin is None:
                raise ValueError("Vehicle needs a scenario and profile, or params and origin")
            self.params = params
            self.origin = origin
        else:
            self.params = vehicle_params(scenario, profile, dynamics, speed=speed,
                                         offboard_timeout_s=offboard_timeout_s)
            self.origin = scenario.origin
        self._param_index = {p.name: k for k, p in enumerate(self.params)}
        mu = mavutil()
        host = self.url.split(":")[1]
        try:  # pymavlink would drop every frame to a host it cannot resolve, silently
            socket.getaddrinfo(host, None)
        except OSError as exc:
            raise ValueError(f"--mavlink {self.url!r}: host {host!r} cannot be resolved "
                             f"({exc.strerror or exc})") from None
        try:  # pymavlink print()s its retries ("Connection refused sleeping"): to stderr,
            # so that stdout (--json) holds only the command's own output
            with contextlib.redirect_stdout(sys.stderr):
                self.conn = mu.mavlink_connection(self.url, source_system=SYSTEM_ID,
                                                  source_component=COMPONENT_ID,
                                                  robust_parsing=True)
        except Exception as exc:  # noqa: BLE001 (socket, resolver, tcp refusal: one line)
            raise ValueError(f"--mavlink {self.url!r}: cannot open it "
                             f"({type(exc).__name__}: {exc})") from None
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        self._datagrams = isinstance(self.conn, mu.mavudp)
        self.signing: Any = None
        if signing_key is not None:
            from fdm_explorer.ground.mavlink.signing import enable_signing

            self.signing = enable_signing(self.mav, signing_key, link_id=0)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self.epoch_us = int(time.time() * 1e6)
        self.boot_s = 0.0
        self.sent: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.bad_frames = 0
        self.send_errors = 0
        self.max_poll_bytes = 0  # the most input bytes one poll read (the flood bound)
        self._list_answered: dict[tuple[int, int], float] = {}  # sender -> wall time [s]
        self.bad_reasons: Counter[str] = Counter()
        self.rejected_setpoints = 0
        self.periods = dict(STREAM_PERIODS_S)
        self._next_due = {k: 0.0 for k in self.periods}
        self._next_heartbeat = 0.0
        self._gcs: dict[tuple[int, int], float] = {}    # (sys, comp) -> last heartbeat
        self._gcs_lost: set[tuple[int, int]] = set()
        self._said: dict[str, float] = {}
        self._statustext_id = 0
        self.sample_now: Sample | None = None
        self._prev_sample: Sample | None = None
        self.in_episode = False
        self.setpoint_ned: np.ndarray | None = None
        self._setpoint_boot_s = -math.inf
        self._timed_out = True
        self._warned_fields = False
        self._log(f"vehicle {SYSTEM_ID}:{COMPONENT_ID} streaming MAVLink 2 to {self.url}"
                  + (" (signed, link id 0)" if self.signing is not None else "")
                  + (f", log {tlog}" if tlog is not None else ""))

    # ------------------------------------------------------------------ clocks, sending

    def now_us(self) -> int:
        """The vehicle's clock [us since the epoch]: the wall time at the start plus the
        simulated time elapsed (the tlog's stamps)."""
        return self.epoch_us + int(round(self.boot_s * 1e6))

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.boot_s * 1000.0)) & 0xFFFFFFFF

    def send(self, msg: Any) -> None:
        """Send one message (signed when signing is on) and log it. A link that refuses
        (a peer gone) loses the message, counted in :attr:`send_errors`, and the run goes
        on."""
        try:
            self.mav.send(msg)
        except OSError:
            self.send_errors += 1
            return
        self.sent[msg.get_type()] += 1
        if self.tlog is not None:
            self.tlog.write(self.now_us(), msg.get_msgbuf())

    def param(self, name: str) -> float:
        return self.params[self._param_index[name]].value

    def statustext(self, text: str, severity: int | None = None, key: str | None = None
                   ) -> None:
        """Send ``text`` as STATUSTEXT (chunked beyond 50 characters) and log it; with
        ``key``, at most once per :data:`STATUSTEXT_EVERY_S` per key."""
        if key is not None:
            now = time.monotonic()
            if now - self._said.get(key, -math.inf) < STATUSTEXT_EVERY_S:
                return
            self._said[key] = now
        mav = self.mav_mod
        sev = mav.MAV_SEVERITY_INFO if severity is None else severity
        self._log(text)
        data = _ascii(text)
        chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
        self._statustext_id = (self._statustext_id % UINT16_MAX) + 1
        ident = self._statustext_id if len(chunks) > 1 else 0
        for k, chunk in enumerate(chunks or [b""]):
            self.send(mav.MAVLink_statustext_message(sev, chunk, ident, k))

    # ------------------------------------------------------------------ the sink

    def begin_episode(self, episode: int, scenario: Scenario | None, what: str) -> None:
        self.in_episode = True
        self.setpoint_ned = None
        self._setpoint_boot_s = -math.inf
        self._timed_out = True
        self._prev_sample = None
        self.statustext(f"episode {episode} start: {what}" if what else
                        f"episode {episode} start")

    def sample(self, s: Sample) -> None:
        """The state at ``s.boot_s``: send what is due."""
        self.boot_s = s.boot_s
        self._prev_sample, self.sample_now = self.sample_now, s
        self._heartbeat_if_due()
        for name, period in self.periods.items():
            if period <= 0.0 or s.boot_s + 1e-9 < self._next_due[name]:
                continue
            self.send(self._telemetry(name, s))
            nxt = self._next_due[name] + period
            self._next_due[name] = nxt if nxt > s.boot_s else s.boot_s + period

    def end_episode(self, episode: int, metrics: dict[str, Any]) -> None:
        self.in_episode = False
        words = [f"episode {episode} end: {metrics.get('termination', 'done')}"]
        if "captured" in metrics:
            words.append(f"captured {bool(metrics['captured'])}")
        if metrics.get("hold_ratio") is not None:
            words.append(f"hold {float(metrics['hold_ratio']):.2f}")
        if metrics.get("mean_distance_m") is not None:
            words.append(f"mean dist {float(metrics['mean_distance_m']):.0f} m")
        self.statustext(", ".join(words))
        self._heartbeat(force=True)

    # ------------------------------------------------------------------ telemetry

    def _heartbeat_if_due(self) -> None:
        if time.monotonic() >= self._next_heartbeat:
            self._heartbeat()

    def _heartbeat(self, force: bool = False) -> None:
        mav = self.mav_mod
        now = time.monotonic()
        if not force and now < self._next_heartbeat:
            return
        self._next_heartbeat = now + HEARTBEAT_PERIOD_S
        # no custom mode: a generic ground station names the mode from these flags
        # (QGroundControl: "Auto" for a policy, "Guided" for offboard setpoints)
        base = (mav.MAV_MODE_FLAG_SAFETY_ARMED
                | (mav.MAV_MODE_FLAG_GUIDED_ENABLED if self.offboard
                   else mav.MAV_MODE_FLAG_AUTO_ENABLED))
        state = mav.MAV_STATE_ACTIVE if self.in_episode else mav.MAV_STATE_STANDBY
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING,
                                                mav.MAV_AUTOPILOT_GENERIC, base, 0, state, 3))
        self._check_gcs_lost(now)

    def _telemetry(self, name: str, s: Sample) -> Any:
        mav = self.mav_mod
        t_ms = self.time_boot_ms
        lat, lon = int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7))
        alt_mm = int(round(s.alt_m * 1000.0))
        vn, ve, vd = s.vel_ned_mps
        if name == "GLOBAL_POSITION_INT":
            return mav.MAVLink_global_position_int_message(
                t_ms, lat, lon, alt_mm, int(round(s.height_m * 1000.0)), _cm16(vn), _cm16(ve),
                _cm16(vd), _cdeg(s.course_rad))
        if name == "LOCAL_POSITION_NED":
            x, y, h = s.pos_m
            return mav.MAVLink_local_position_ned_message(t_ms, y, x, -h, vn, ve, vd)
        if name == "ATTITUDE":
            p, q, r = self._body_rates(s)
            return mav.MAVLink_attitude_message(t_ms, s.roll_rad, s.pitch_rad,
                                                math.remainder(s.yaw_rad, 2 * math.pi), p, q, r)
        if name == "VFR_HUD":
            return mav.MAVLink_vfr_hud_message(s.airspeed_mps, s.groundspeed_mps,
                                               int(math.degrees(s.yaw_rad)) % 360,
                                               int(round(100.0 * s.throttle)), s.alt_m,
                                               s.climb_mps)
        if name == "GPS_RAW_INT":
            return mav.MAVLink_gps_raw_int_message(
                int(round(s.boot_s * 1e6)), mav.GPS_FIX_TYPE_3D_FIX, lat, lon, alt_mm, 100, 100,
                min(UINT16_MAX - 1, int(round(s.groundspeed_mps * 100.0))),
                _cdeg(s.course_rad), 12, alt_mm, 500, 500, 10, 100)
        if name == "SYS_STATUS":
            return self._sys_status()
        if name == "HOME_POSITION":
            return self._home()
        if name == "ADSB_VEHICLE":
            tn, te, td = s.target_vel_ned_mps
            flags = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE
                     | mav.ADSB_FLAGS_VALID_HEADING | mav.ADSB_FLAGS_VALID_VELOCITY
                     | mav.ADSB_FLAGS_VALID_CALLSIGN | mav.ADSB_FLAGS_SIMULATED
                     | mav.ADSB_FLAGS_VERTICAL_VELOCITY_VALID)
            return mav.MAVLink_adsb_vehicle_message(
                TARGET_ICAO, int(round(s.target_lat_deg * 1e7)),
                int(round(s.target_lon_deg * 1e7)), mav.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                int(round(s.target_alt_m * 1000.0)), _cdeg(s.target_course_rad),
                min(UINT16_MAX - 1, int(round(math.hypot(tn, te) * 100.0))), _cm16(-td),
                _ascii(TARGET_CALLSIGN), mav.ADSB_EMITTER_TYPE_UAV, 0, flags, 0)
        raise KeyError(name)

    def _body_rates(self, s: Sample) -> tuple[float, float, float]:
        """Body rates [rad/s] from the Euler-angle rates between the last two samples."""
        p0 = self._prev_sample
        if p0 is None or p0.episode != s.episode or s.time_s <= p0.time_s:
            return 0.0, 0.0, 0.0
        dt = s.time_s - p0.time_s
        dphi = math.remainder(s.roll_rad - p0.roll_rad, 2 * math.pi) / dt
        dth = (s.pitch_rad - p0.pitch_rad) / dt
        dpsi = math.remainder(s.yaw_rad - p0.yaw_rad, 2 * math.pi) / dt
        sp, cp = math.sin(s.roll_rad), math.cos(s.roll_rad)
        st, ct = math.sin(s.pitch_rad), math.cos(s.pitch_rad)
        return dphi - dpsi * st, dth * cp + dpsi * ct * sp, -dth * sp + dpsi * ct * cp

    def _sys_status(self) -> Any:
        mav = self.mav_mod
        sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_AHRS)
        got = sum(self.received.values()) + self.bad_frames
        drop = 0 if got == 0 else min(10_000, int(10_000 * self.bad_frames / got))
        return mav.MAVLink_sys_status_message(sensors, sensors, sensors, 0, UINT16_MAX, -1, -1,
                                              drop, min(UINT16_MAX, self.bad_frames), 0, 0, 0, 0)

    def _home(self) -> Any:
        o = self.origin
        return self.mav_mod.MAVLink_home_position_message(
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
            int(round(o.ground_alt_m * 1000.0)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, int(self.boot_s * 1e6))

    def autopilot_version(self) -> Any:
        mav = self.mav_mod
        caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST  # ints sent as float(value)
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        nums = [int(x) for x in re.findall(r"\d+", __version__)[:3]] + [0, 0, 0]
        sw = (nums[0] << 24) | (nums[1] << 16) | (nums[2] << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
        return mav.MAVLink_autopilot_version_message(caps, sw, 0, 0, 0, [0] * 8, [0] * 8,
                                                     [0] * 8, 0, 0, 0, [0] * 18)

    # ------------------------------------------------------------------ input

    def poll(self, timeout_s: float = 0.0) -> None:
        """Handle the input waiting now, then wait up to ``timeout_s`` for more (handling
        it too); at most :data:`INPUT_BUDGET_S` of work per call beyond the wait."""
        self._heartbeat_if_due()
        self._read()
        if timeout_s > 0.0:
            fd = getattr(self.conn, "fd", None)
            if fd is None:
                time.sleep(timeout_s)
            else:
                try:
                    ready, _, _ = select.select([fd], [], [], timeout_s)
                except (OSError, ValueError):
                    ready = []
                    time.sleep(timeout_s)
                if ready:
                    self._read()

    def _read(self) -> None:
        """Handle input for at most :data:`INPUT_BUDGET_S` (checked after each message,
        so one always is, and before each read but the first) and
        :data:`INPUT_BUDGET_BYTES` (checked before each read: one datagram more at most).
        What a datagram holds beyond the time budget stays in the parser for the next
        poll; a frame cut short ends with its datagram. Unknown message ids and repeated
        parameter-list requests are counted and dropped."""
        start = time.perf_counter()
        got = 0
        lists = self._list_answered
        while True:
            while True:  # the messages in the parser (what the last read or poll left)
                try:
                    msg = self.mav.parse_char(b"")
                except Exception:  # noqa: BLE001 (whatever pymavlink raises on garbage)
                    self.bad_frames += 1
                    self.bad_reasons["unparsable"] += 1
                    self._reset_parser()
                    msg = None
                if msg is None:
                    break
                kind, now = msg.get_type(), time.monotonic()
                sender = (msg.get_srcSystem(), msg.get_srcComponent())
                if isinstance(msg, self.mav_mod.MAVLink_unknown):
                    self.bad_frames += 1
                    self.bad_reasons["unknown message id"] += 1
                elif kind == "PARAM_REQUEST_LIST" \
                        and now - lists.get(sender, -math.inf) < PARAM_LIST_EVERY_S:
                    self.bad_reasons["PARAM_REQUEST_LIST repeated"] += 1  # no amplification
                else:
                    if kind == "PARAM_REQUEST_LIST":
                        lists[sender] = now
                    try:
                        self._handle(msg)
                    except Exception as exc:  # noqa: BLE001 (odd values: one line, no stop)
                        self.bad_frames += 1
                        self.bad_reasons[f"unhandled {kind}"] += 1
                        self.statustext(f"{kind} not handled: {type(exc).__name__}: {exc}",
                                        self.mav_mod.MAV_SEVERITY_ERROR, key=f"err-{kind}")
                if time.perf_counter() - start >= INPUT_BUDGET_S:
                    return
            if self._datagrams:  # one datagram is whole frames: a truncated one ends here
                if self.mav.buf_len() > 0:
                    self.bad_frames += 1
                    self.bad_reasons["truncated frame"] += 1
                self._reset_parser()
            if got >= INPUT_BUDGET_BYTES or (
                    got and time.perf_counter() - start >= INPUT_BUDGET_S):
                return  # (datagrams of no whole frame: time checked per datagram too)
            try:
                data = self.conn.recv(INPUT_BUDGET_BYTES)
            except (OSError, ValueError):  # a peer gone (tcp): nothing to read
                return
            if not data:
                return
            got += len(data)
            self.max_poll_bytes = max(self.max_poll_bytes, got)
            self.mav.buf.extend(data)

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = self.mav_mod.HEADER_LEN_V1 + 1
        mav.have_prefix_error = False

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", "bad data"))
            if self.signing is not None and reason == SIGNATURE_DROPPED:
                return  # unsigned, badly signed or replayed: counted by self.signing
            self.bad_frames += 1  # keyed by the reason without its numbers: a few keys
            self.bad_reasons[re.split(r"[\d:=.('\"]", reason, maxsplit=1)[0].strip()] += 1
            return
        if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() == COMPONENT_ID:
            return  # our own frames (a looped-back link)
        self.received[kind] += 1
        if self.tlog is not None:
            self.tlog.write(self.now_us(), msg.get_msgbuf())
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if tsys not in (0, SYSTEM_ID) or tcomp not in (0, COMPONENT_ID):
            return  # for another vehicle or component
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            try:
                handler(msg)
            except Exception as exc:  # noqa: BLE001 (a peer's message never stops the run)
                self.bad_frames += 1
                self.bad_reasons[f"unhandled {kind}"] += 1
                self.statustext(f"{kind} not handled: {type(exc).__name__}: {exc}",
                                self.mav_mod.MAV_SEVERITY_ERROR, key=f"err-{kind}")

    # ------------------------------------------------------------------ ground station

    def _on_heartbeat(self, msg: Any) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.type != self.mav_mod.MAV_TYPE_GCS:
            return
        if key not in self._gcs or key in self._gcs_lost:
            self._log(f"ground station heartbeat from system {key[0]} component {key[1]}")
        self._gcs_lost.discard(key)
        self._gcs[key] = time.monotonic()

    def _check_gcs_lost(self, now: float) -> None:
        for key, seen in self._gcs.items():
            if key not in self._gcs_lost and now - seen > GCS_TIMEOUT_S:
                self._gcs_lost.add(key)
                self._log(f"ground station system {key[0]} component {key[1]} silent for "
                          f"{GCS_TIMEOUT_S:g} s")

    @property
    def ground_stations(self) -> list[tuple[int, int]]:
        """``(system, component)`` of the ground stations heard and not lost."""
        return [k for k in self._gcs if k not in self._gcs_lost]

    def _param_value(self, k: int) -> Any:
        p = self.params[k]
        return self.mav_mod.MAVLink_param_value_message(_ascii(p.name), float(p.value),
                                                        p.param_type, len(self.params), k)

    def _on_param_request_list(self, msg: Any) -> None:
        for k in range(len(self.params)):
            self.send(self._param_value(k))

    def _on_param_request_read(self, msg: Any) -> None:
        k = msg.param_index if msg.param_index >= 0 else self._param_index.get(msg.param_id)
        if k is None or not 0 <= k < len(self.params):
            self._log(f"PARAM_REQUEST_READ of unknown parameter {msg.param_id!r} "
                      f"(index {msg.param_index}) ignored")
            return
        self.send(self._param_value(k))

    def _on_param_set(self, msg: Any) -> None:
        k = self._param_index.get(msg.param_id)
        if k is None:
            self.statustext(f"PARAM_SET: no parameter {msg.param_id}",
                            self.mav_mod.MAV_SEVERITY_WARNING, key="param-unknown")
            return
        p = self.params[k]
        value = float(msg.param_value)
        if p.read_only:
            self.statustext(f"{p.name} is read-only during a run",
                            self.mav_mod.MAV_SEVERITY_WARNING, key=f"param-ro-{p.name}")
        elif not (math.isfinite(value) and p.lo <= value <= p.hi) or (
                p.name == "SIM_SPEED" and 0.0 < value < MIN_SPEED):
            allowed = (f"0 or {MIN_SPEED:g} to {p.hi:g}" if p.name == "SIM_SPEED"
                       else f"{p.lo:g} to {p.hi:g}")
            self.statustext(f"{p.name} = {value:g} refused: allowed {allowed}",
                            self.mav_mod.MAV_SEVERITY_WARNING, key=f"param-range-{p.name}")
        else:
            p.value = value
            self._log(f"parameter {p.name} set to {value:g}")
            if p.name == "SIM_SPEED" and self.on_speed is not None:
                self.on_speed(math.inf if value == 0.0 else value)
        self.send(self._param_value(k))  # echoed: the value now in force

    def _on_mission_request_list(self, msg: Any) -> None:
        self.send(self.mav_mod.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type))

    def _mission_ack(self, msg: Any, result: int) -> None:
        self.send(self.mav_mod.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result,
            getattr(msg, "mission_type", 0)))

    def _on_mission_count(self, msg: Any) -> None:  # an upload: no missions are flown
        self._mission_ack(msg, self.mav_mod.MAV_MISSION_UNSUPPORTED)

    def _on_mission_clear_all(self, msg: Any) -> None:
        self._mission_ack(msg, self.mav_mod.MAV_MISSION_ACCEPTED)

    def _on_mission_request_int(self, msg: Any) -> None:  # no items to give
        self._mission_ack(msg, self.mav_mod.MAV_MISSION_INVALID_SEQUENCE)

    _on_mission_request = _on_mission_request_int

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock [ns]
            self.send(self.mav_mod.MAVLink_timesync_message(
                int(self.boot_s * 1e9), msg.ts1, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command_long(self, msg: Any) -> None:
        self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                            msg.param6, msg.param7])

    def _on_command_int(self, msg: Any) -> None:
        self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y,
                            msg.z])

    def _streamed(self, msg_id: int) -> str | None:
        name = self.mav_mod.mavlink_map.get(msg_id)
        name = getattr(name, "msgname", None) if name is not None else None
        return name if name in self.periods else None

    def _command(self, msg: Any, p: list[float]) -> None:
        mav = self.mav_mod
        cmd = msg.command
        result = mav.MAV_RESULT_UNSUPPORTED
        reply: Any = None
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            reply = self._requested(int(p[0]))
            result = mav.MAV_RESULT_ACCEPTED if reply is not None else mav.MAV_RESULT_DENIED
        elif cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            reply, result = self.autopilot_version(), mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_GET_HOME_POSITION:
            reply, result = self._home(), mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(p[0]), float(p[1]))
        elif cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = self._streamed(int(p[0]))
            if name is not None:
                period = self.periods[name]
                reply = mav.MAVLink_message_interval_message(
                    int(p[0]), int(period * 1e6) if period > 0 else -1)
                result = mav.MAV_RESULT_ACCEPTED
            else:
                result = mav.MAV_RESULT_DENIED
        self.send(mav.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent()))
        if reply is not None:
            self.send(reply)

    def _requested(self, msg_id: int) -> Any:
        mav = self.mav_mod
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        if msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home()
        if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            return self._sys_status()
        name = self._streamed(msg_id)
        if name is not None and self.sample_now is not None:
            return self._telemetry(name, self.sample_now)
        return None

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        mav = self.mav_mod
        name = self._streamed(msg_id)
        if name is None or not math.isfinite(interval_us):
            return mav.MAV_RESULT_DENIED
        if interval_us == 0:
            period = STREAM_PERIODS_S[name]
        elif interval_us < 0:
            period = 0.0  # off
        else:
            period = max(interval_us * 1e-6, 0.05)  # the stream's tick is the fastest rate
        self.periods[name] = period
        self._next_due[name] = self.boot_s
        return mav.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ offboard

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        mav = self.mav_mod
        warn = mav.MAV_SEVERITY_WARNING
        if not self.offboard:
            self.statustext("setpoint ignored: not in offboard mode (start with --offboard)",
                            warn, key="sp-off")
            self.rejected_setpoints += 1
            return
        mask = int(msg.type_mask)
        acc_bits = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        why = None
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            why = (f"frame {msg.coordinate_frame}: only MAV_FRAME_LOCAL_NED "
                   f"({mav.MAV_FRAME_LOCAL_NED}) is flown")
        elif mask & acc_bits:
            why = (f"type_mask 0x{mask:04x} ignores acceleration: only acceleration "
                   "setpoints are flown")
        elif mask & mav.POSITION_TARGET_TYPEMASK_FORCE_SET:
            why = f"type_mask 0x{mask:04x} asks for a force: only accelerations are flown"
        elif not np.isfinite(acc).all():
            why = "acceleration is not finite"
        if why is not None:
            self.rejected_setpoints += 1
            self.statustext(f"setpoint rejected: {why}", warn, key=f"sp-{why[:12]}")
            return
        other = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE | mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        if (~mask & other) and not self._warned_fields:  # fields it asks for, not flown
            self._warned_fields = True
            self.statustext("setpoint: position, velocity and yaw fields are not flown, "
                            "only the acceleration", warn)
        self.setpoint_ned = acc
        self._setpoint_boot_s = self.boot_s
        if self._timed_out and self.in_episode:
            self._timed_out = False
            self.statustext("offboard: following acceleration setpoints")

    def offboard_action(self, sim: Any) -> np.ndarray:
        """The action ``(1, 3)`` of the latest setpoint for aircraft 0 of ``sim``; zero
        acceleration once no setpoint came for ``OFFB_TIMEOUT`` s of simulated time."""
        timeout = self.param("OFFB_TIMEOUT")
        if self.setpoint_ned is None or self.boot_s - self._setpoint_boot_s > timeout:
            if not self._timed_out or self.setpoint_ned is None:
                what = ("no setpoint yet" if self.setpoint_ned is None
                        else f"no setpoint for {timeout:g} s")
                self.statustext(f"offboard: {what}: zero acceleration command",
                                self.mav_mod.MAV_SEVERITY_WARNING,
                                key="sp-none" if self.setpoint_ned is None else "sp-timeout")
            self._timed_out = True
            accel_ned = np.zeros(3)
        else:
            accel_ned = self.setpoint_ned
        accel_enu = np.array([[accel_ned[1], accel_ned[0], -accel_ned[2]]])
        return sim.command.to_action(accel_enu, sim.ucav.vel_mps[:1],
                                     keep_turn_direction=True)

    # ------------------------------------------------------------------ end

    def summary(self) -> str:
        """One line: what was sent, received and dropped."""
        parts = [f"sent {sum(self.sent.values())} messages",
                 f"received {sum(self.received.values())}"]
        if self.bad_frames:
            parts.append(f"dropped {self.bad_frames} bad frames")
        if self.signing is not None and self.signing.dropped:
            g = self.signing
            parts.append(f"dropped {g.dropped} unsigned or badly signed ({g.dropped_unsigned} "
                         f"unsigned, {g.dropped_bad_signature} bad signature, "
                         f"{g.dropped_replay} replayed)")
        if self.rejected_setpoints:
            parts.append(f"rejected {self.rejected_setpoints} setpoints")
        gcs = ", ".join(f"{s}:{c}" for s, c in self._gcs) or "none"
        parts.append(f"ground stations heard: {gcs}")
        return "; ".join(parts)

    def close(self) -> None:
        """Send the last heartbeat (standby), close the tlog and the link."""
        try:
            self.in_episode = False
            self._heartbeat(force=True)
        finally:
            if self.tlog is not None:
                self.tlog.close()
            try:
                self.conn.close()
            except OSError:
                pass


def _cm16(v_mps: float) -> int:
    """A velocity [m/s] as int16 cm/s (clamped: MAVLink's field ends at 327.67 m/s)."""
    return max(-INT16_MAX, min(INT16_MAX, int(round(v_mps * 100.0))))


def _cdeg(angle_rad: float) -> int:
    """An angle [rad] as centidegrees in [0, 35999]."""
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000
