"""What the vehicle streams: the rates and the message encoders, no socket.

Each encoder is a pure function of a :class:`~fdm_explorer.ground.telemetry.Sample` (or
of the few values it needs) returning a pymavlink message object of the common dialect
(MAVLink 2): the vehicle sends it, a test decodes it. Units on the wire are MAVLink's
(``degE7``, mm, cm/s, cdeg, ms); the sample's are SI (see
:class:`~fdm_explorer.ground.telemetry.Sample`). Time fields (``time_boot_ms``,
``time_usec``) are the sample's :attr:`~fdm_explorer.ground.telemetry.Sample.boot_s`,
the simulated time since the stream started.

:class:`StreamSchedule` says which streamed message is due when (periods in simulated
time, :data:`STREAM_PERIODS_S` by default; ``MAV_CMD_SET_MESSAGE_INTERVAL`` changes them).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from fdm_explorer import __version__
from fdm_explorer.config import OriginConfig
from fdm_explorer.core.geometry import enu_to_ned
from fdm_explorer.ground.mavlink import dialect, modes
from fdm_explorer.ground.telemetry import Sample

#: Default period [s, simulated] of each streamed message (HEARTBEAT: wall clock).
STREAM_PERIODS_S = {
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 0.2,
    "GLOBAL_POSITION_INT": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "ATTITUDE": 0.05,
    "VFR_HUD": 0.25,
    "HOME_POSITION": 2.0,
    "ADSB_VEHICLE": 0.5,
    "EXTENDED_SYS_STATE": 1.0,
    "GPS_GLOBAL_ORIGIN": 4.0,
    "SYSTEM_TIME": 1.0,
}
#: The streamed messages that are the vehicle's own (no sample needed).
VEHICLE_STREAMS = frozenset(
    {"SYS_STATUS", "HOME_POSITION", "EXTENDED_SYS_STATE", "GPS_GLOBAL_ORIGIN", "SYSTEM_TIME"}
)
#: Fastest period a ground station may ask for [s]: the stream's tick (ATTITUDE's 20 Hz).
MIN_STREAM_PERIOD_S = 0.05
#: The target's 24-bit ICAO address (a self-assigned, non-allocated one) and callsign.
TARGET_ICAO = 0xF0D001
TARGET_CALLSIGN = "TARGET"
INT16_MAX = 32767
UINT16_MAX = 65535
#: STATUSTEXT text length (MAVLink 2 chunks longer texts).
STATUSTEXT_LEN = 50


def ascii_bytes(text: str) -> bytes:
    """``text`` as the ASCII bytes of a MAVLink ``char`` field (others become ``?``)."""
    return text.encode("ascii", "replace")


def cm16(v_mps: float) -> int:
    """A velocity [m/s] as int16 cm/s (clamped: MAVLink's field ends at 327.67 m/s)."""
    return max(-INT16_MAX, min(INT16_MAX, int(round(v_mps * 100.0))))


def cdeg(angle_rad: float) -> int:
    """An angle [rad] as centidegrees in [0, 35999]."""
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000


def time_boot_ms(boot_s: float) -> int:
    """``time_boot_ms`` of a stream time [s]: ms, wrapped to uint32."""
    return int(round(boot_s * 1000.0)) & 0xFFFFFFFF


def degE7(angle_deg: float) -> int:  # noqa: N802 (MAVLink's unit name)
    """An angle [deg] as MAVLink's ``degE7`` integer."""
    return int(round(angle_deg * 1e7))


def mm(length_m: float) -> int:
    """A length [m] as integer millimetres."""
    return int(round(length_m * 1000.0))


# ------------------------------------------------------------------ the sample's messages


def global_position_int(s: Sample) -> Any:
    """GLOBAL_POSITION_INT: position, altitude (MSL), height above home, velocity NED
    [cm/s] and the course over the ground."""
    vn, ve, vd = s.vel_ned_mps
    return dialect().MAVLink_global_position_int_message(
        time_boot_ms(s.boot_s),
        degE7(s.lat_deg),
        degE7(s.lon_deg),
        mm(s.alt_m),
        mm(s.height_m),
        cm16(vn),
        cm16(ve),
        cm16(vd),
        cdeg(s.course_rad),
    )


def local_position_ned(s: Sample) -> Any:
    """LOCAL_POSITION_NED: the map frame as NED about the origin (x north = map y,
    y east = map x, z down = -h) [m] and the velocity NED [m/s]."""
    x, y, z = (float(c) for c in enu_to_ned(np.asarray(s.pos_m)))
    vn, ve, vd = s.vel_ned_mps
    return dialect().MAVLink_local_position_ned_message(time_boot_ms(s.boot_s), x, y, z, vn, ve, vd)


def body_rates(s: Sample, prev: Sample | None) -> tuple[float, float, float]:
    """Body rates ``(p, q, r)`` [rad/s] from the Euler-angle rates between ``prev`` and
    ``s`` (zero without a previous sample of the same episode)."""
    if prev is None or prev.episode != s.episode or s.time_s <= prev.time_s:
        return 0.0, 0.0, 0.0
    dt = s.time_s - prev.time_s
    dphi = math.remainder(s.roll_rad - prev.roll_rad, 2 * math.pi) / dt
    dth = (s.pitch_rad - prev.pitch_rad) / dt
    dpsi = math.remainder(s.yaw_rad - prev.yaw_rad, 2 * math.pi) / dt
    sp, cp = math.sin(s.roll_rad), math.cos(s.roll_rad)
    st, ct = math.sin(s.pitch_rad), math.cos(s.pitch_rad)
    return dphi - dpsi * st, dth * cp + dpsi * ct * sp, -dth * sp + dpsi * ct * cp


def attitude(s: Sample, prev: Sample | None = None) -> Any:
    """ATTITUDE: roll, pitch, yaw in ``[-pi, pi]`` [rad] and the body rates from the
    previous sample (:func:`body_rates`)."""
    p, q, r = body_rates(s, prev)
    return dialect().MAVLink_attitude_message(
        time_boot_ms(s.boot_s),
        s.roll_rad,
        s.pitch_rad,
        math.remainder(s.yaw_rad, 2 * math.pi),
        p,
        q,
        r,
    )


def vfr_hud(s: Sample) -> Any:
    """VFR_HUD: airspeed, ground speed [m/s], heading [deg], throttle [%], altitude (MSL)
    and climb [m/s]."""
    return dialect().MAVLink_vfr_hud_message(
        s.airspeed_mps,
        s.groundspeed_mps,
        int(math.degrees(s.yaw_rad)) % 360,
        int(round(100.0 * s.throttle)),
        s.alt_m,
        s.climb_mps,
    )


def gps_raw_int(s: Sample) -> Any:
    """GPS_RAW_INT: a 3-D fix of 12 satellites, position, ground speed and course."""
    mav = dialect()
    lat, lon, alt_mm = degE7(s.lat_deg), degE7(s.lon_deg), mm(s.alt_m)
    return mav.MAVLink_gps_raw_int_message(
        int(round(s.boot_s * 1e6)),
        mav.GPS_FIX_TYPE_3D_FIX,
        lat,
        lon,
        alt_mm,
        100,
        100,
        min(UINT16_MAX - 1, int(round(s.groundspeed_mps * 100.0))),
        cdeg(s.course_rad),
        12,
        alt_mm,
        500,
        500,
        10,
        100,
    )


def adsb_vehicle(s: Sample) -> Any:
    """ADSB_VEHICLE of the target: callsign :data:`TARGET_CALLSIGN`, simulated, geometric
    altitude; coordinates, altitude, heading, horizontal and vertical velocity and
    callsign flagged valid."""
    mav = dialect()
    tn, te, td = s.target_vel_ned_mps
    flags = (
        mav.ADSB_FLAGS_VALID_COORDS
        | mav.ADSB_FLAGS_VALID_ALTITUDE
        | mav.ADSB_FLAGS_VALID_HEADING
        | mav.ADSB_FLAGS_VALID_VELOCITY
        | mav.ADSB_FLAGS_VALID_CALLSIGN
        | mav.ADSB_FLAGS_SIMULATED
        | mav.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
    )
    return mav.MAVLink_adsb_vehicle_message(
        TARGET_ICAO,
        degE7(s.target_lat_deg),
        degE7(s.target_lon_deg),
        mav.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        mm(s.target_alt_m),
        cdeg(s.target_course_rad),
        min(UINT16_MAX - 1, int(round(math.hypot(tn, te) * 100.0))),
        cm16(-td),
        ascii_bytes(TARGET_CALLSIGN),
        mav.ADSB_EMITTER_TYPE_UAV,
        0,
        flags,
        0,
    )


#: The streamed messages made of a sample alone, by name: ``encoder(sample, previous)``.
SAMPLE_ENCODERS: dict[str, Callable[[Sample, Sample | None], Any]] = {
    "GLOBAL_POSITION_INT": lambda s, prev: global_position_int(s),
    "LOCAL_POSITION_NED": lambda s, prev: local_position_ned(s),
    "ATTITUDE": attitude,
    "VFR_HUD": lambda s, prev: vfr_hud(s),
    "GPS_RAW_INT": lambda s, prev: gps_raw_int(s),
    "ADSB_VEHICLE": lambda s, prev: adsb_vehicle(s),
}


# ------------------------------------------------------------------ the vehicle's messages


def heartbeat(*, in_episode: bool, offboard: bool) -> Any:
    """HEARTBEAT of a fixed wing declared as PX4 (:mod:`~fdm_explorer.ground.mavlink.modes`):
    armed, in PX4's custom mode AUTO/MISSION while the policy flies or OFFBOARD with
    ``offboard`` (a peer flies), active during an episode (standby between)."""
    mav = dialect()
    state = mav.MAV_STATE_ACTIVE if in_episode else mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_FIXED_WING,
        mav.MAV_AUTOPILOT_PX4,
        modes.base_mode(),
        modes.OFFBOARD if offboard else modes.MISSION,
        state,
        3,
    )


def sys_status(received: int, bad_frames: int) -> Any:
    """SYS_STATUS: the sensors present, enabled and healthy (the geofence too: the map
    is the fence, so a ground station reports no breach; the pre-arm check passed, so
    MAVSDK's ``health.is_armable`` holds); battery fields marked not sent
    (voltage ``UINT16_MAX``, current and remaining -1); ``drop_rate_comm`` [c%] and
    ``errors_comm`` from the frames received and dropped."""
    mav = dialect()
    sensors = (
        mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
        | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | mav.MAV_SYS_STATUS_SENSOR_GPS
        | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | mav.MAV_SYS_STATUS_AHRS
        | mav.MAV_SYS_STATUS_GEOFENCE  # the map is the fence, never breached
        | mav.MAV_SYS_STATUS_PREARM_CHECK
    )  # armable (MAVSDK's health.is_armable)
    # battery not sent (MAVLink's markers): voltage UINT16_MAX, current -1, remaining -1
    got = received + bad_frames
    drop = 0 if got == 0 else min(10_000, int(10_000 * bad_frames / got))
    return mav.MAVLink_sys_status_message(
        sensors,
        sensors,
        sensors,
        0,
        UINT16_MAX,
        -1,
        -1,
        drop,
        min(UINT16_MAX, bad_frames),
        0,
        0,
        0,
        0,
    )


def home_position(origin: OriginConfig, boot_s: float) -> Any:
    """HOME_POSITION: the scenario's origin on the ground, stamped ``boot_s`` [s]."""
    return dialect().MAVLink_home_position_message(
        degE7(origin.lat_deg),
        degE7(origin.lon_deg),
        mm(origin.ground_alt_m),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        int(boot_s * 1e6),
    )


def extended_sys_state() -> Any:
    """EXTENDED_SYS_STATE: a fixed wing (``MAV_VTOL_STATE_FW``) in the air (every
    episode starts and ends airborne)."""
    mav = dialect()
    return mav.MAVLink_extended_sys_state_message(
        mav.MAV_VTOL_STATE_FW, mav.MAV_LANDED_STATE_IN_AIR
    )


def gps_global_origin(origin: OriginConfig, boot_s: float) -> Any:
    """GPS_GLOBAL_ORIGIN: the map's origin on the ground (the local frame's origin),
    stamped ``boot_s`` [s]."""
    return dialect().MAVLink_gps_global_origin_message(
        degE7(origin.lat_deg), degE7(origin.lon_deg), mm(origin.ground_alt_m), int(boot_s * 1e6)
    )


def system_time(unix_us: int, boot_s: float) -> Any:
    """SYSTEM_TIME: the vehicle's clock ``unix_us`` [us since the epoch: the wall time of
    the start plus the simulated time, the tlog's stamps] and ``time_boot_ms``."""
    return dialect().MAVLink_system_time_message(int(unix_us), time_boot_ms(boot_s))


#: MAVLink FTP: the NAK opcode and the error "unknown command" (no FTP server here).
FTP_NAK, FTP_ERR_UNKNOWN_COMMAND = 129, 7


def ftp_nak(request: Any) -> Any | None:
    """The FILE_TRANSFER_PROTOCOL answer to ``request``: a NAK with
    ``FTP_ERR_UNKNOWN_COMMAND`` (``seq`` + 1, same session, ``req_opcode`` the request's),
    so a client falls back to the parameter protocol at once; None for a reply (an
    opcode of 128 or more: ACK or NAK), which is not answered."""
    head = bytes(request.payload[:12]).ljust(12, b"\0")
    seq, session, opcode = head[0] | (head[1] << 8), head[2], head[3]
    if opcode >= 128:
        return None
    payload = [0] * 251
    payload[0:2] = [(seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF]
    payload[2:6] = [session, FTP_NAK, 1, opcode]  # session, opcode, size, req_opcode
    payload[12] = FTP_ERR_UNKNOWN_COMMAND
    return dialect().MAVLink_file_transfer_protocol_message(
        0, request.get_srcSystem(), request.get_srcComponent(), payload
    )


def autopilot_version() -> Any:
    """AUTOPILOT_VERSION: the protocol capabilities answered (parameters: REAL32 only, no
    encoding bit, since every parameter is a float32 whose bytes and C cast agree) and the
    package's version as a development build."""
    mav = dialect()
    caps = (
        mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    )
    nums = [int(x) for x in re.findall(r"\d+", __version__)[:3]] + [0, 0, 0]
    sw = (nums[0] << 24) | (nums[1] << 16) | (nums[2] << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
    return mav.MAVLink_autopilot_version_message(
        caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
    )


def statustext(text: str, severity: int, ident: int) -> list[Any]:
    """STATUSTEXT of ``text``: one message, or chunks of :data:`STATUSTEXT_LEN`
    characters sharing the nonzero ``ident`` (MAVLink 2), ``chunk_seq`` counting."""
    data = ascii_bytes(text)
    chunks = [data[i : i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    ident = ident if len(chunks) > 1 else 0
    mav = dialect()
    return [
        mav.MAVLink_statustext_message(severity, chunk, ident, k)
        for k, chunk in enumerate(chunks or [b""])
    ]


# ------------------------------------------------------------------ the schedule


class StreamSchedule:
    """When each streamed message is due [s, simulated]; ``periods`` by name (0: off)."""

    def __init__(self) -> None:
        self.periods = dict(STREAM_PERIODS_S)
        self.next_due = {k: 0.0 for k in self.periods}

    def streamed(self, msg_id: int) -> str | None:
        """The name of the streamed message of id ``msg_id``, None if it is not one."""
        name = dialect().mavlink_map.get(msg_id)
        name = getattr(name, "msgname", None) if name is not None else None
        return name if name in self.periods else None

    def due(self, boot_s: float) -> Iterator[str]:
        """The names due at ``boot_s``, each then scheduled one period on (or one period
        after ``boot_s`` where the stream fell behind)."""
        for name, period in self.periods.items():
            if period <= 0.0 or boot_s + 1e-9 < self.next_due[name]:
                continue
            yield name
            nxt = self.next_due[name] + period
            self.next_due[name] = nxt if nxt > boot_s else boot_s + period

    def set_interval(self, name: str, interval_us: float, boot_s: float) -> None:
        """``MAV_CMD_SET_MESSAGE_INTERVAL`` of a streamed message: 0 restores the default,
        a negative interval turns it off, a positive one sets it [us] (no faster than
        :data:`MIN_STREAM_PERIOD_S`); the message is due at once."""
        if interval_us == 0:
            period = STREAM_PERIODS_S[name]
        elif interval_us < 0:
            period = 0.0  # off
        else:
            period = max(interval_us * 1e-6, MIN_STREAM_PERIOD_S)
        self.periods[name] = period
        self.next_due[name] = boot_s


#: Wall-clock ceilings [Hz] of the streams a ground station draws fastest (the map and
#: the HUD); every other stream is held to its own rate [Hz of simulated time] and at
#: most :data:`WALL_MAX_HZ`.
WALL_CEILING_HZ = {"ATTITUDE": 50.0, "GLOBAL_POSITION_INT": 50.0}
WALL_MAX_HZ = 10.0
#: With offboard control on, the streams a peer closes its loop on keep their rates in
#: simulated time on the wire (as a lockstep SITL gives them): its position, the target.
OFFBOARD_STREAMS = frozenset({"LOCAL_POSITION_NED", "ADSB_VEHICLE"})


class WallClockLimit:
    """Which due streamed messages go on the wire at ``--speed X``: each stream at most
    its wall-clock ceiling (:meth:`ceiling_hz`), so that a ground station is never fed
    more than it would get from an autopilot in real time; the rest is decimated off the
    wire (the tlog keeps it: its rates stay those of simulated time). The streams in
    ``exempt`` are not limited (:data:`OFFBOARD_STREAMS` with offboard control on).

    The latest message held back of each stream is :attr:`pending`: the vehicle sends
    it (:meth:`due_pending`) after the episode, once its ceiling allows, so that the
    last state of an episode reaches the ground station too."""

    def __init__(self, schedule: StreamSchedule, exempt: frozenset[str] = frozenset()) -> None:
        self.schedule = schedule
        self.exempt = exempt
        self.pending: dict[str, Any] = {}  # name -> the latest message held back
        self._next: dict[str, float] = {}  # name -> earliest next send [s, monotonic]

    def ceiling_hz(self, name: str) -> float:
        """The most messages ``name`` per second of wall clock."""
        if name in self.exempt:
            return math.inf
        if name in WALL_CEILING_HZ:
            return WALL_CEILING_HZ[name]
        period = self.schedule.periods.get(name, 0.0)
        return WALL_MAX_HZ if period <= 0.0 else min(1.0 / period, WALL_MAX_HZ)

    def admit(self, name: str, now: float) -> bool:
        """Whether ``name``, due at ``now`` [s, monotonic], goes on the wire (then the
        next one waits at least one wall-clock period)."""
        if now < self._next.get(name, -math.inf):
            return False
        self._next[name] = now + 1.0 / self.ceiling_hz(name)
        self.pending.pop(name, None)  # (superseded)
        return True

    def hold(self, name: str, msg: Any) -> None:
        """``msg`` of stream ``name`` was held back: the one to send when allowed."""
        self.pending[name] = msg

    def due_pending(self, now: float) -> list[Any]:
        """The held messages whose ceiling allows them at ``now`` (taken from
        :attr:`pending`)."""
        return [msg for name, msg in list(self.pending.items()) if self.admit(name, now)]
