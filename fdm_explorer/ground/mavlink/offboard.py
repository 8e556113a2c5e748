"""Offboard control: SET_POSITION_TARGET_LOCAL_NED acceleration setpoints flown.

A setpoint is flown when it is in ``MAV_FRAME_LOCAL_NED`` and its ``type_mask`` uses all
three acceleration fields, not as a force (:func:`setpoint_rejection`); its acceleration
[m/s^2, NED] becomes the command of aircraft 0 through the shared action
(:meth:`~fdm_explorer.core.command.AccelerationCommand.to_action`, turn direction kept),
so the overload limits apply. Position, velocity and yaw fields are not flown (said once
in a STATUSTEXT). With no accepted setpoint for ``OFFB_TIMEOUT`` seconds of simulated time
the command is zero acceleration, said in a STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from fdm_explorer.core.geometry import ned_to_enu
from fdm_explorer.ground.mavlink import dialect

#: Default offboard setpoint timeout [s, simulated].
OFFBOARD_TIMEOUT_S = 1.0


def setpoint_rejection(msg: Any) -> str | None:
    """Why the SET_POSITION_TARGET_LOCAL_NED ``msg`` is not flown (one line), None if it
    is: the frame, a mask ignoring an acceleration field or asking for a force, or an
    acceleration that is not finite."""
    mav = dialect()
    mask = int(msg.type_mask)
    acc_bits = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
    if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
        return (f"frame {msg.coordinate_frame}: only MAV_FRAME_LOCAL_NED "
                f"({mav.MAV_FRAME_LOCAL_NED}) is flown")
    if mask & acc_bits:
        return f"type_mask 0x{mask:04x} ignores acceleration: only acceleration setpoints are flown"
    if mask & mav.POSITION_TARGET_TYPEMASK_FORCE_SET:
        return f"type_mask 0x{mask:04x} asks for a force: only accelerations are flown"
    if not np.isfinite(setpoint_accel_ned(msg)).all():
        return "acceleration is not finite"
    return None


def setpoint_accel_ned(msg: Any) -> np.ndarray:
    """The acceleration ``(3,)`` [m/s^2, NED] of a SET_POSITION_TARGET_LOCAL_NED."""
    return np.array([msg.afx, msg.afy, msg.afz], dtype=float)


def asks_for_more(msg: Any) -> bool:
    """Whether the setpoint's mask uses position, velocity or yaw fields (not flown)."""
    mav = dialect()
    other = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
             | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE | mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
             | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE
             | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
             | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    return bool(~int(msg.type_mask) & other)


class Offboard:
    """The latest accepted setpoint and its timeout.

    Args:
        enabled: offboard mode (``--offboard``); without it every setpoint is rejected.
        clock: the vehicle's simulated time [s since the stream started].
        in_episode: whether an episode is being flown.
        timeout_s: the ``OFFB_TIMEOUT`` parameter in force [s, simulated].
        statustext: ``statustext(text, severity, key)`` tells the ground station
            (rate-limited by ``key``; ``key`` None: every time).
    """

    def __init__(self, enabled: bool, clock: Callable[[], float],
                 in_episode: Callable[[], bool], timeout_s: Callable[[], float],
                 statustext: Callable[[str, int | None, str | None], None]) -> None:
        self.enabled = enabled
        self._clock = clock
        self._in_episode = in_episode
        self._timeout_s = timeout_s
        self._statustext = statustext
        self.rejected = 0
        self.setpoint_ned: np.ndarray | None = None
        self._setpoint_boot_s = -math.inf
        self._timed_out = True
        self._warned_fields = False

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"SET_POSITION_TARGET_LOCAL_NED": self.on_setpoint}

    def begin_episode(self) -> None:
        """A new episode: no setpoint yet."""
        self.setpoint_ned = None
        self._setpoint_boot_s = -math.inf
        self._timed_out = True

    def on_setpoint(self, msg: Any) -> None:
        """Accept or reject one SET_POSITION_TARGET_LOCAL_NED."""
        warn = dialect().MAV_SEVERITY_WARNING
        if not self.enabled:
            self._statustext("setpoint ignored: not in offboard mode (start with --offboard)",
                             warn, "sp-off")
            self.rejected += 1
            return
        why = setpoint_rejection(msg)
        if why is not None:
            self.rejected += 1
            self._statustext(f"setpoint rejected: {why}", warn, f"sp-{why[:12]}")
            return
        if asks_for_more(msg) and not self._warned_fields:  # fields it asks for, not flown
            self._warned_fields = True
            self._statustext("setpoint: position, velocity and yaw fields are not flown, "
                             "only the acceleration", warn, None)
        self.setpoint_ned = setpoint_accel_ned(msg)
        self._setpoint_boot_s = self._clock()
        if self._timed_out and self._in_episode():
            self._timed_out = False
            self._statustext("offboard: following acceleration setpoints", None, None)

    def accel_ned(self) -> np.ndarray:
        """The acceleration command ``(3,)`` [m/s^2, NED] now: the latest setpoint, zero
        once none came for ``OFFB_TIMEOUT`` s of simulated time (said once)."""
        timeout = self._timeout_s()
        if self.setpoint_ned is None or self._clock() - self._setpoint_boot_s > timeout:
            if not self._timed_out or self.setpoint_ned is None:
                what = ("no setpoint yet" if self.setpoint_ned is None
                        else f"no setpoint for {timeout:g} s")
                self._statustext(f"offboard: {what}: zero acceleration command",
                                 dialect().MAV_SEVERITY_WARNING,
                                 "sp-none" if self.setpoint_ned is None else "sp-timeout")
            self._timed_out = True
            return np.zeros(3)
        return self.setpoint_ned

    def action(self, sim: Any) -> np.ndarray:
        """The action ``(1, 3)`` of :meth:`accel_ned` for aircraft 0 of ``sim``."""
        accel_enu = ned_to_enu(self.accel_ned())[None, :]
        return sim.command.to_action(accel_enu, sim.ucav.vel_mps[:1], keep_turn_direction=True)
