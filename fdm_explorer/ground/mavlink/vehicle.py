"""The simulation as a MAVLink vehicle: telemetry out, ground-station protocol, offboard in.

A :class:`Vehicle` is a :class:`~fdm_explorer.ground.telemetry.SampleSink`: fed the samples
of a live run (:class:`~fdm_explorer.ground.live.LiveStream`), it streams MAVLink 2 (common
dialect, system 1 component 1) at an autopilot's rates (:data:`STREAM_PERIODS_S`, simulated
time; on the wire at most :data:`WALL_CEILING_HZ` / :data:`WALL_MAX_HZ`), answers a ground
station as PX4 SITL would (parameters, commands, modes, offboard setpoints, signing) and reads
input only when the run polls (:meth:`Vehicle.poll`), within :data:`INPUT_BUDGET_S` and
:data:`INPUT_BUDGET_BYTES`; bad input is counted, never raised. One module per protocol, as
in MAVProxy. The messages, rates and protocol are in docs/ground-tools.md."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, OriginConfig, Scenario
from fdm_explorer.ground.live import PACE_TOLERANCE
from fdm_explorer.ground.mavlink import dialect, messages
from fdm_explorer.ground.mavlink.commands import (
    CommandProtocol,
    FileTransfer,
    MissionProtocol,
    TimeSync,
)
from fdm_explorer.ground.mavlink.link import (
    COMPONENT_ID,
    DEFAULT_URL,
    INPUT_BUDGET_BYTES,
    INPUT_BUDGET_S,
    SYSTEM_ID,
    URL_SCHEMES,
    Link,
    LinkState,
    check_url,
)
from fdm_explorer.ground.mavlink.messages import (
    OFFBOARD_STREAMS,
    STREAM_PERIODS_S,
    WALL_CEILING_HZ,
    WALL_MAX_HZ,
    StreamSchedule,
    WallClockLimit,
)
from fdm_explorer.ground.mavlink.modes import Modes
from fdm_explorer.ground.mavlink.offboard import OFFBOARD_TIMEOUT_S, Offboard
from fdm_explorer.ground.mavlink.params import (
    MIN_SPEED,
    PARAM_LIST_EVERY_S,
    Param,
    ParamProtocol,
    vehicle_params,
)
from fdm_explorer.ground.mavlink.stations import GCS_TIMEOUT_S, GroundStations
from fdm_explorer.ground.telemetry import Sample

__all__ = [
    "COMPONENT_ID",
    "DEFAULT_URL",
    "GCS_TIMEOUT_S",
    "HEARTBEAT_PERIOD_S",
    "INPUT_BUDGET_BYTES",
    "INPUT_BUDGET_S",
    "MIN_SPEED",
    "OFFBOARD_TIMEOUT_S",
    "PARAM_LIST_EVERY_S",
    "STATUSTEXT_EVERY_S",
    "STREAM_PERIODS_S",
    "SYSTEM_ID",
    "URL_SCHEMES",
    "WALL_CEILING_HZ",
    "WALL_MAX_HZ",
    "Param",
    "Vehicle",
    "check_url",
    "vehicle_params",
]

log = logging.getLogger("fdm_explorer.ground.mavlink")

HEARTBEAT_PERIOD_S = 1.0
#: The same STATUSTEXT (by reason) at most once per this many seconds [wall clock].
STATUSTEXT_EVERY_S = 1.0
#: Outside an episode, a run that has not polled its input for this long [s, wall clock]
#: has it read by the heartbeat's thread.
IDLE_POLL_AFTER_S = 1.0
#: A pace below the requested one is said at most once per this many seconds.
PACE_SAID_EVERY_S = 10.0


class Vehicle(LinkState):
    """System 1 component 1 on ``url`` (see the module docstring).

    Args:
        url: pymavlink connection string (:func:`check_url`).
        scenario, profile, dynamics: what flies (parameters, home, messages); a replay gives
            ``scenario = profile = None`` and the ``params`` and ``origin`` of its log.
        tlog: path of a ``.tlog`` recording every frame sent and received.
        signing_key: 32-byte MAVLink 2 secret key (signing on, link id 0).
        offboard: fly ``SET_POSITION_TARGET_LOCAL_NED`` setpoints (mode OFFBOARD).
        speed: the run's pace (``SIM_SPEED``); ``on_speed`` is called when a station sets it.
        on_log: where the vehicle's log lines go (default: the module logger).
        wall_clock_limit: hold each stream to its wall-clock ceiling (False: send every due
            message at any ``--speed``); idle_input: outside an episode, read the input from
            the heartbeat's thread after :data:`IDLE_POLL_AFTER_S` (False: only :meth:`poll`);
            clock: the wall clock [s] of the STATUSTEXT rate limit (tests set these)."""

    def __init__(
        self,
        url: str,
        scenario: Scenario | None,
        profile: AircraftProfile | None,
        dynamics: str,
        *,
        tlog: str | Path | None = None,
        params: list[Param] | None = None,
        origin: OriginConfig | None = None,
        signing_key: bytes | None = None,
        offboard: bool = False,
        speed: float = 1.0,
        offboard_timeout_s: float = OFFBOARD_TIMEOUT_S,
        on_speed: Callable[[float], None] | None = None,
        on_log: Callable[[str], None] | None = None,
        wall_clock_limit: bool = True,
        idle_input: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.url, self.clock = check_url(url), clock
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
            self.params = vehicle_params(
                scenario, profile, dynamics, speed=speed, offboard_timeout_s=offboard_timeout_s
            )
            self.origin = scenario.origin
        self.link = Link(
            self.url, self.now_us, tlog=tlog, signing_key=signing_key, on_error=self._unhandled
        )
        self.epoch_us = int(time.time() * 1e6)
        self.boot_s = 0.0
        self.in_episode = False
        self.sample_now: Sample | None = None
        self._prev_sample: Sample | None = None
        self._next_heartbeat = 0.0
        self._said: dict[str, float] = {}
        self._statustext_id = 0
        self.schedule = StreamSchedule()
        self.wall_limit = (
            WallClockLimit(self.schedule, OFFBOARD_STREAMS if offboard else frozenset())
            if wall_clock_limit
            else None
        )
        self.param_protocol = ParamProtocol(
            self.params, self.send, self.statustext, self._log, self._param_set
        )
        self.offboard_control = Offboard(
            offboard, lambda: self.in_episode, lambda: self.param("OFFB_TIMEOUT"), self.statustext
        )
        self.modes = Modes(offboard, self.statustext)
        self.stations = GroundStations(self._log, on_new=self._greet)
        for protocol in (
            self.stations,
            self.param_protocol,
            MissionProtocol(self.send),
            FileTransfer(self.send),
            TimeSync(self.send, lambda: self.boot_s),
            CommandProtocol(
                self.send, self.schedule, self.requested, lambda: self.boot_s, self.modes.commands()
            ),
            self.modes,
            self.offboard_control,
        ):
            self.link.handle(protocol.handlers())
        self.link.limit("PARAM_REQUEST_LIST", PARAM_LIST_EVERY_S)
        self._last_poll = time.monotonic()
        self.idle_input = idle_input
        self._stop_beat = threading.Event()  # the heartbeat's own thread: 1 Hz wall clock
        self._beat = threading.Thread(
            target=self._beat_loop, name="mavlink-heartbeat", daemon=True
        )  # between episodes and until exit too
        self._beat.start()
        self._log(
            f"vehicle {SYSTEM_ID}:{COMPONENT_ID} streaming MAVLink 2 to {self.url}"
            + (" (signed, link id 0)" if self.signing is not None else "")
            + (f", log {tlog}" if tlog is not None else "")
        )

    @property
    def periods(self) -> dict[str, float]:
        """The streamed messages' periods [s, simulated; 0: off]."""
        return self.schedule.periods

    @property
    def handled_messages(self) -> frozenset[str]:
        """The message types the vehicle answers or acts on."""
        return frozenset(self.link.handlers)

    @property
    def ground_stations(self) -> list[tuple[int, int]]:
        """``(system, component)`` of the ground stations heard and not lost."""
        return self.stations.present

    @property
    def setpoint_ned(self) -> np.ndarray | None:
        """The latest accepted offboard setpoint [m/s^2, NED], None before one."""
        return self.offboard_control.setpoint_ned

    @property
    def rejected_setpoints(self) -> int:
        """Setpoints rejected (not in offboard mode, or not flown)."""
        return self.offboard_control.rejected

    # ------------------------------------------------------------------ clocks, sending

    def now_us(self) -> int:
        """The vehicle's clock [us since the epoch]: the wall time at the start plus the
        simulated time elapsed (the tlog's stamps)."""
        return self.epoch_us + int(round(self.boot_s * 1e6))

    @property
    def time_boot_ms(self) -> int:
        return messages.time_boot_ms(self.boot_s)

    def send(self, msg: Any) -> None:
        """Send one message (:meth:`~fdm_explorer.ground.mavlink.link.Link.send`)."""
        self.link.send(msg)

    def param(self, name: str) -> float:
        """The value in force of parameter ``name``."""
        return self.param_protocol.value(name)

    def statustext(
        self,
        text: str,
        severity: int | None = None,
        key: str | None = None,
        every_s: float = STATUSTEXT_EVERY_S,
    ) -> None:
        """Send ``text`` as STATUSTEXT (chunked beyond 50 characters) and log it; with
        ``key``, at most once per ``every_s`` [s, wall clock] per key."""
        if key is not None:
            now = self.clock()
            if now - self._said.get(key, -math.inf) < every_s:
                return
            self._said[key] = now
        sev = self.mav_mod.MAV_SEVERITY_INFO if severity is None else severity
        self._log(text)
        self._statustext_id = (self._statustext_id % messages.UINT16_MAX) + 1
        for msg in messages.statustext(text, sev, self._statustext_id):
            self.send(msg)

    def report_pace(self, pace: float, speed: float) -> None:
        """A new measure of the pace flown [times real time] at ``speed`` requested:
        ``SIM_PACE`` (read-only) holds it; below :data:`~fdm_explorer.ground.live.
        PACE_TOLERANCE` times ``speed``, a STATUSTEXT says so (once per
        :data:`PACE_SAID_EVERY_S`)."""
        self.param_protocol.params[self.param_protocol.index("SIM_PACE")].value = float(
            np.float32(pace)
        )
        if math.isfinite(speed) and pace < PACE_TOLERANCE * speed:
            self.statustext(
                f"pace {pace:.1f}x real time, below the {speed:g}x requested "
                "(SIM_SPEED): the machine cannot keep up",
                self.mav_mod.MAV_SEVERITY_WARNING,
                "pace-slow",
                PACE_SAID_EVERY_S,
            )

    def _unhandled(self, kind: str, exc: Exception) -> None:
        self.statustext(
            f"{kind} not handled: {type(exc).__name__}: {exc}",
            self.mav_mod.MAV_SEVERITY_ERROR,
            key=f"err-{kind}",
        )

    def _param_set(self, p: Param) -> None:
        if p.name == "SIM_SPEED" and self.on_speed is not None:
            self.on_speed(math.inf if p.value == 0.0 else p.value)

    # ------------------------------------------------------------------ the sink

    def begin_episode(self, episode: int, scenario: Scenario | None, what: str) -> None:
        self.in_episode = True
        self.offboard_control.begin_episode()
        self._prev_sample = None
        if self.wall_limit is not None:
            self.wall_limit.pending.clear()  # (the last episode's)
        self.statustext(f"episode {episode} start: {what}" if what else f"episode {episode} start")
        self._heartbeat(force=True)  # (the new state at once, as at the episode's end)

    def sample(self, s: Sample) -> None:
        """The state at ``s.boot_s``: send what is due."""
        self.boot_s = s.boot_s
        self._prev_sample, self.sample_now = self.sample_now, s
        self._heartbeat_if_due()
        now, limit = time.monotonic(), self.wall_limit
        with self.link.lock:
            for name in self.schedule.due(s.boot_s):  # the tlog: every one; the wire: a
                msg = self.telemetry(name, s)  # ceiling per stream, wall clock
                wire = limit is None or limit.admit(name, now)
                self.link.send(msg, wire=wire)
                if not wire and limit is not None:
                    limit.hold(name, msg)

    def _send_pending(self, now: float) -> None:
        """After an episode: its last messages held back, as their wall-clock ceilings
        allow them now (wire only: the tlog has them). Within an episode a newer one
        supersedes them (never sent: a ground station's clock never goes back)."""
        if self.wall_limit is not None and not self.in_episode:
            with self.link.lock:
                for msg in self.wall_limit.due_pending(now):
                    self.link.decimated[msg.get_type()] -= 1  # (logged and now sent)
                    self.link.send(msg, log=False)

    def end_episode(self, episode: int, metrics: dict[str, Any]) -> None:
        self.in_episode = False
        self._send_pending(time.monotonic())  # (the rest from the heartbeat's thread)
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
        with self.link.lock:  # (the run's thread and the heartbeat's)
            now = time.monotonic()
            if not force and now < self._next_heartbeat:
                return
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
            self.send(messages.heartbeat(in_episode=self.in_episode, offboard=self.offboard))
            self.stations.check_lost(now)

    def _beat_loop(self) -> None:
        """The heartbeat thread: due heartbeats while the run computes, waits between
        episodes or renders its figures, until :meth:`close`; outside an episode, the
        input too once the run has not polled for :data:`IDLE_POLL_AFTER_S` (a ground
        station's parameter list answered while the run loads its model)."""
        while not self._stop_beat.wait(0.1):
            try:
                self._heartbeat_if_due()
                self._send_pending(time.monotonic())
                if (
                    self.idle_input
                    and not self.in_episode
                    and (time.monotonic() - self._last_poll >= IDLE_POLL_AFTER_S)
                ):
                    with self.link.lock:
                        self.link.read()
            except Exception:  # noqa: BLE001 (a closed link at exit: nothing to beat)
                return

    def telemetry(self, name: str, s: Sample | None) -> Any:
        """The streamed message ``name`` of sample ``s`` (None will do for the vehicle's
        own, :data:`~fdm_explorer.ground.mavlink.messages.VEHICLE_STREAMS`; ``KeyError``
        for another name)."""
        if name == "SYS_STATUS":
            return messages.sys_status(sum(self.received.values()), self.bad_frames)
        if name == "HOME_POSITION":
            return messages.home_position(self.origin, self.boot_s)
        if name == "GPS_GLOBAL_ORIGIN":
            return messages.gps_global_origin(self.origin, self.boot_s)
        if name == "EXTENDED_SYS_STATE":
            return messages.extended_sys_state()
        if name == "SYSTEM_TIME":
            return messages.system_time(self.now_us(), self.boot_s)
        encode = messages.SAMPLE_ENCODERS[name]
        if s is None:
            raise ValueError(f"telemetry {name!r} needs a sample")
        return encode(s, self._prev_sample)

    def _greet(self, system: int, component: int) -> None:
        """A ground station heard for the first time: home and the map's origin now."""
        self.send(messages.home_position(self.origin, self.boot_s))
        self.send(messages.gps_global_origin(self.origin, self.boot_s))

    def requested(self, msg_id: int) -> Any:
        """The message of id ``msg_id`` a ``MAV_CMD_REQUEST_MESSAGE`` gets now, None if
        there is none to give (a streamed one before the first sample)."""
        mav = self.mav_mod
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        name = self.schedule.streamed(msg_id)
        if name in messages.VEHICLE_STREAMS or (name is not None and self.sample_now is not None):
            return self.telemetry(name, self.sample_now)
        return None

    def autopilot_version(self) -> Any:
        """AUTOPILOT_VERSION (:func:`~fdm_explorer.ground.mavlink.messages.autopilot_version`)."""
        return messages.autopilot_version()

    # ------------------------------------------------------------------ input, offboard

    def poll(self, timeout_s: float = 0.0) -> None:
        """The heartbeat when due, then the input
        (:meth:`~fdm_explorer.ground.mavlink.link.Link.poll`)."""
        self._heartbeat_if_due()
        self._last_poll = time.monotonic()
        with self.link.lock:  # (the heartbeat's thread reads the input of an idle run)
            self.link.poll(timeout_s)
        self._last_poll = time.monotonic()

    def offboard_action(self, sim: Any) -> np.ndarray:
        """The action ``(1, 3)`` of the latest setpoint for aircraft 0 of ``sim``; zero
        acceleration once no setpoint came for ``OFFB_TIMEOUT`` s of wall clock."""
        return self.offboard_control.action(sim)

    # ------------------------------------------------------------------ end

    def summary(self) -> str:
        """One line: what was sent, received and dropped."""
        parts = [
            f"sent {sum(self.sent.values())} messages",
            f"received {sum(self.received.values())}",
        ]
        if self.link.decimated:
            parts.append(
                f"{sum(self.link.decimated.values())} more logged only (wall-clock ceilings)"
            )
        if self.bad_frames:
            parts.append(f"dropped {self.bad_frames} bad frames")
        if self.signing is not None and self.signing.dropped:
            g = self.signing
            parts.append(
                f"dropped {g.dropped} unsigned or badly signed ({g.dropped_unsigned} "
                f"unsigned, {g.dropped_bad_signature} bad signature, "
                f"{g.dropped_replay} replayed)"
            )
        if self.rejected_setpoints:
            parts.append(f"rejected {self.rejected_setpoints} setpoints")
        gcs = ", ".join(f"{s}:{c}" for s, c in self.stations.seen) or "none"
        parts.append(f"ground stations heard: {gcs}")
        return "; ".join(parts)

    def close(self) -> None:
        """Send the last heartbeat (standby), close the tlog and the link."""
        self._stop_beat.set()
        self._beat.join(timeout=1.0)
        try:
            self.in_episode = False
            self._heartbeat(force=True)
        finally:
            self.link.close()
