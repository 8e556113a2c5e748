"""The vehicle's command, mission and time-sync protocols, as ArduPilot or PX4 SITL answer.

- **commands** (COMMAND_LONG and COMMAND_INT, one COMMAND_ACK each, to the sender):
  ``MAV_CMD_REQUEST_MESSAGE`` (AUTOPILOT_VERSION, HOME_POSITION, SYS_STATUS and the
  streamed messages; denied for others), ``MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES``,
  ``MAV_CMD_GET_HOME_POSITION``, ``MAV_CMD_SET_MESSAGE_INTERVAL`` and
  ``MAV_CMD_GET_MESSAGE_INTERVAL`` of a streamed message, the mode and arming commands
  (:mod:`~fdm_explorer.ground.mavlink.modes`); ``MAV_RESULT_UNSUPPORTED`` for
  any other command (``PROTOCOL_VERSION`` is not in the common dialect of pymavlink, so
  its request is unsupported, as on ArduPilot). The reply follows its ACK.
- **mission**: an empty list of every mission type; uploads refused
  (``MAV_MISSION_UNSUPPORTED``), a clear accepted, item requests an invalid sequence.
- **file transfer**: every FILE_TRANSFER_PROTOCOL request answered with a NAK
  (unknown command): no FTP server, so a client (MAVProxy's ftp module, QGroundControl)
  falls back to the parameter protocol at once instead of timing out.
- **time sync**: a TIMESYNC request (``tc1 == 0``) answered with ``tc1`` the vehicle's
  clock [ns, simulated time since the start; at least 1] and ``ts1`` the request's; a
  PING request answered to its sender.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from fdm_explorer.ground.mavlink import dialect
from fdm_explorer.ground.mavlink.messages import StreamSchedule, ftp_nak


class CommandProtocol:
    """COMMAND_LONG and COMMAND_INT.

    Args:
        send: sends one message.
        schedule: the streams' schedule (message intervals).
        requested: the message of a ``MAV_CMD_REQUEST_MESSAGE`` by id, None if there is
            none to give.
        clock: the vehicle's simulated time [s] (a new interval is due from it).
        more: other commands answered, by ``MAV_CMD``: ``handler(params) -> MAV_RESULT``
            (:class:`~fdm_explorer.ground.mavlink.modes.Modes`: mode and arming).
    """

    def __init__(
        self,
        send: Callable[[Any], None],
        schedule: StreamSchedule,
        requested: Callable[[int], Any],
        clock: Callable[[], float],
        more: dict[int, Callable[[list[float]], int]] | None = None,
    ) -> None:
        self._send = send
        self.more = dict(more or {})
        self.schedule = schedule
        self._requested = requested
        self._clock = clock

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"COMMAND_LONG": self.on_command_long, "COMMAND_INT": self.on_command_int}

    def on_command_long(self, msg: Any) -> None:
        self.command(
            msg,
            [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7],
        )

    def on_command_int(self, msg: Any) -> None:
        self.command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z])

    def command(self, msg: Any, p: list[float]) -> None:
        """Answer command ``msg.command`` with parameters ``p`` (seven): its COMMAND_ACK
        to the sender, then the reply, if any."""
        mav = dialect()
        cmd = msg.command
        result = mav.MAV_RESULT_UNSUPPORTED
        reply: Any = None
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            reply = self._requested(int(p[0]))
            result = mav.MAV_RESULT_ACCEPTED if reply is not None else mav.MAV_RESULT_DENIED
        elif cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            reply = self._requested(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            result = mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_GET_HOME_POSITION:
            reply = self._requested(mav.MAVLINK_MSG_ID_HOME_POSITION)
            result = mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.set_interval(int(p[0]), float(p[1]))
        elif cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            reply = self.interval(int(p[0]))
            result = mav.MAV_RESULT_ACCEPTED if reply is not None else mav.MAV_RESULT_DENIED
        elif cmd in self.more:
            result = self.more[cmd](p)
        self._send(
            mav.MAVLink_command_ack_message(
                cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )
        if reply is not None:
            self._send(reply)

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """``MAV_CMD_SET_MESSAGE_INTERVAL``: the ``MAV_RESULT``."""
        mav = dialect()
        name = self.schedule.streamed(msg_id)
        if name is None or not math.isfinite(interval_us):
            return mav.MAV_RESULT_DENIED
        self.schedule.set_interval(name, interval_us, self._clock())
        return mav.MAV_RESULT_ACCEPTED

    def interval(self, msg_id: int) -> Any:
        """MESSAGE_INTERVAL of a streamed message [us; -1: off], None if not streamed."""
        name = self.schedule.streamed(msg_id)
        if name is None:
            return None
        period = self.schedule.periods[name]
        return dialect().MAVLink_message_interval_message(
            msg_id, int(period * 1e6) if period > 0 else -1
        )


class MissionProtocol:
    """The mission protocol of a vehicle that flies no missions (``send`` sends one
    message)."""

    def __init__(self, send: Callable[[Any], None]) -> None:
        self._send = send

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {
            "MISSION_REQUEST_LIST": self.on_request_list,
            "MISSION_COUNT": self.on_count,
            "MISSION_CLEAR_ALL": self.on_clear_all,
            "MISSION_REQUEST_INT": self.on_request_item,
            "MISSION_REQUEST": self.on_request_item,
        }

    def _ack(self, msg: Any, result: int) -> None:
        self._send(
            dialect().MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), result, getattr(msg, "mission_type", 0)
            )
        )

    def on_request_list(self, msg: Any) -> None:
        """An empty list of the type asked for."""
        self._send(
            dialect().MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
            )
        )

    def on_count(self, msg: Any) -> None:
        """An upload: no missions are flown."""
        self._ack(msg, dialect().MAV_MISSION_UNSUPPORTED)

    def on_clear_all(self, msg: Any) -> None:
        self._ack(msg, dialect().MAV_MISSION_ACCEPTED)

    def on_request_item(self, msg: Any) -> None:
        """MISSION_REQUEST(_INT): no items to give."""
        self._ack(msg, dialect().MAV_MISSION_INVALID_SEQUENCE)


class TimeSync:
    """TIMESYNC requests answered with ``clock()`` [s, simulated] in ns."""

    def __init__(self, send: Callable[[Any], None], clock: Callable[[], float]) -> None:
        self._send = send
        self._clock = clock

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"TIMESYNC": self.on_timesync, "PING": self.on_ping}

    def on_ping(self, msg: Any) -> None:
        """A PING request (target 0/0, MAVSDK's link check): answered to its sender with
        its ``seq`` and ``time_usec``, as PX4 does; a reply is not answered."""
        if msg.target_system == 0 and msg.target_component == 0:
            self._send(
                dialect().MAVLink_ping_message(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )

    def on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock [ns], its ts1 echoed
            # (never 0 in tc1, which would read as a request again; pymavlink 2.4's
            # TIMESYNC has no target fields: the reply goes to every peer, as PX4's)
            self._send(
                dialect().MAVLink_timesync_message(max(1, int(round(self._clock() * 1e9))), msg.ts1)
            )


class FileTransfer:
    """FILE_TRANSFER_PROTOCOL: every request NAKed (:func:`~fdm_explorer.ground.mavlink.
    messages.ftp_nak`), replies left alone; ``send`` sends one message."""

    def __init__(self, send: Callable[[Any], None]) -> None:
        self._send = send

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"FILE_TRANSFER_PROTOCOL": self.on_ftp}

    def on_ftp(self, msg: Any) -> None:
        if msg.target_network != 0:
            return  # for another network
        nak = ftp_nak(msg)
        if nak is not None:
            self._send(nak)
