"""Offboard control: SET_POSITION_TARGET_LOCAL_NED setpoints flown through the shared command.

A setpoint in ``MAV_FRAME_LOCAL_NED`` (x north, y east, z down about the origin) may use
its position, velocity and acceleration fields, each group all three or none
(:func:`setpoint_rejection`, as MAVSDK's ``set_*_ned`` send them). :func:`outer_loop`
turns it into one acceleration [m/s^2, NED] (position gain :data:`POSITION_GAIN_PER_S`,
velocity gain :data:`VELOCITY_GAIN_PER_S`, feed-forward as in PX4), flown through the
shared action, so the overload limits apply. Yaw is not flown; a setpoint that cannot be
flown is rejected with a STATUSTEXT naming the field. With no accepted setpoint for
``OFFB_TIMEOUT`` s of wall clock (:attr:`Offboard.clock`) the command is zero acceleration.
docs/ground-tools.md ("Fly it from outside") has the loop in full."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdm_explorer.core.geometry import enu_to_ned, ned_to_enu
from fdm_explorer.ground.mavlink import dialect

#: Default offboard setpoint timeout [s, wall clock].
OFFBOARD_TIMEOUT_S = 1.0
#: The outer loops' gains [1/s]: a velocity error's acceleration, a position error's
#: velocity (heading settles in about 1 / K_v; full speed beyond v_max / K_p of the point).
VELOCITY_GAIN_PER_S = 1.0
POSITION_GAIN_PER_S = 0.2
#: The fields of each group, with their ``type_mask`` ignore bits (bit k ignores field k).
GROUPS = {
    "position": ("x", "y", "z"),
    "velocity": ("vx", "vy", "vz"),
    "acceleration": ("afx", "afy", "afz"),
}
FIELD_BITS = {
    f: 1 << k for k, f in enumerate(("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz"))
}
FORCE_BIT, YAW_BIT, YAW_RATE_BIT = 1 << 9, 1 << 10, 1 << 11


@dataclass(frozen=True)
class Setpoint:
    """The groups one setpoint uses [m, m/s, m/s^2; NED], None for those it ignores."""

    pos: np.ndarray | None = None
    vel: np.ndarray | None = None
    acc: np.ndarray | None = None


def used_groups(mask: int) -> tuple[list[str], str | None]:
    """The groups ``mask`` uses, and why it cannot be flown (a group used in part, none
    used, a force), None if it can."""
    used: list[str] = []
    for group, fields in GROUPS.items():
        on = [f for f in fields if not mask & FIELD_BITS[f]]
        if on and len(on) < 3:
            off = [f for f in fields if f not in on]
            return used, (
                f"type_mask 0x{mask:04x} uses {', '.join(on)} but ignores "
                f"{', '.join(off)}: a {group} needs all three fields or none"
            )
        if on:
            used.append(group)
    if mask & FORCE_BIT:
        return used, f"type_mask 0x{mask:04x} asks for a force: only accelerations are flown"
    if not used:
        return used, (
            f"type_mask 0x{mask:04x} ignores every position, velocity and acceleration field"
        )
    return used, None


def setpoint_rejection(msg: Any) -> str | None:
    """Why the SET_POSITION_TARGET_LOCAL_NED ``msg`` is not flown (one line naming the
    frame or the field), None if it is."""
    mav = dialect()
    if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
        name = mav.enums["MAV_FRAME"].get(msg.coordinate_frame)
        name = f" ({name.name})" if name is not None else ""
        return (
            f"frame {msg.coordinate_frame}{name}: only MAV_FRAME_LOCAL_NED "
            f"({mav.MAV_FRAME_LOCAL_NED}) is flown"
        )
    used, why = used_groups(int(msg.type_mask))
    if why is not None:
        return why
    for group in used:
        for f in GROUPS[group]:
            if not math.isfinite(getattr(msg, f)):
                return f"{f} = {getattr(msg, f)} is not finite"
    return None


def setpoint_of(msg: Any) -> Setpoint:
    """The :class:`Setpoint` of an accepted SET_POSITION_TARGET_LOCAL_NED."""
    used, _ = used_groups(int(msg.type_mask))

    def vec(group: str) -> np.ndarray | None:
        return (
            np.array([getattr(msg, f) for f in GROUPS[group]], dtype=float)
            if group in used
            else None
        )

    return Setpoint(vec("position"), vec("velocity"), vec("acceleration"))


def asks_for_yaw(msg: Any) -> bool:
    """Whether the setpoint's mask uses yaw or yaw rate (not flown)."""
    return bool(~int(msg.type_mask) & (YAW_BIT | YAW_RATE_BIT))


def outer_loop(
    sp: Setpoint, pos_ned: np.ndarray, vel_ned: np.ndarray, v_min: float, v_max: float
) -> np.ndarray:
    """The acceleration [m/s^2, NED] that flies ``sp`` from position ``pos_ned`` and
    velocity ``vel_ned`` (see the module docstring; speeds [m/s] of the envelope)."""
    acc = np.zeros(3) if sp.acc is None else sp.acc
    v_sp = sp.vel
    if sp.pos is not None:
        v_dem = (np.zeros(3) if v_sp is None else v_sp) + POSITION_GAIN_PER_S * (sp.pos - pos_ned)
        speed = float(np.linalg.norm(v_dem))
        v_sp = vel_ned if speed < 1e-9 else v_dem * (min(max(speed, v_min), v_max) / speed)
    if v_sp is None:
        return acc
    return acc + VELOCITY_GAIN_PER_S * (v_sp - vel_ned)


class Offboard:
    """The latest accepted setpoint and its timeout.

    Args:
        enabled: offboard mode (``--offboard``); without it every setpoint is rejected.
        in_episode: whether an episode is being flown.
        timeout_s: the ``OFFB_TIMEOUT`` parameter in force [s, wall clock].
        statustext: ``statustext(text, severity, key)`` tells the ground station
            (rate-limited by ``key``; ``key`` None: every time).
        clock: the timeout's clock [s] (``time.monotonic``: wall clock); settable as
            :attr:`clock`.
    """

    def __init__(
        self,
        enabled: bool,
        in_episode: Callable[[], bool],
        timeout_s: Callable[[], float],
        statustext: Callable[[str, int | None, str | None], None],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.enabled = enabled
        self.clock = clock
        self._in_episode = in_episode
        self._timeout_s = timeout_s
        self._statustext = statustext
        self.rejected = 0
        self.setpoint: Setpoint | None = None
        self._setpoint_s = -math.inf
        self._timed_out = True
        self._warned_yaw = False

    @property
    def setpoint_ned(self) -> np.ndarray | None:
        """The acceleration field [m/s^2, NED] of the latest accepted setpoint (None
        before one, or where it sets none)."""
        return None if self.setpoint is None else self.setpoint.acc

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"SET_POSITION_TARGET_LOCAL_NED": self.on_setpoint}

    def begin_episode(self) -> None:
        """A new episode: no setpoint yet."""
        self.setpoint = None
        self._setpoint_s = -math.inf
        self._timed_out = True

    def on_setpoint(self, msg: Any) -> None:
        """Accept or reject one SET_POSITION_TARGET_LOCAL_NED."""
        warn = dialect().MAV_SEVERITY_WARNING
        if not self.enabled:
            self._statustext(
                "setpoint ignored: not in offboard mode (start with --offboard)", warn, "sp-off"
            )
            self.rejected += 1
            return
        why = setpoint_rejection(msg)
        if why is not None:
            self.rejected += 1  # (one STATUSTEXT key per reason, whatever its mask)
            self._statustext(
                f"setpoint rejected: {why}",
                warn,
                "sp-" + re.sub(r"0x[0-9a-f]+|[-+.\w]+ is not", "", why),
            )
            return
        if asks_for_yaw(msg) and not self._warned_yaw:
            self._warned_yaw = True
            self._statustext(
                "setpoint: yaw and yaw rate are not flown (the heading follows the velocity)",
                warn,
                None,
            )
        self.setpoint = setpoint_of(msg)
        self._setpoint_s = self.clock()
        if self._timed_out and self._in_episode():
            self._timed_out = False
            self._statustext("offboard: following setpoints", None, None)

    def current(self) -> Setpoint | None:
        """The setpoint in force now: the latest, None once none came for
        ``OFFB_TIMEOUT`` s of :attr:`clock` (said once)."""
        timeout = self._timeout_s()
        if self.setpoint is None or self.clock() - self._setpoint_s > timeout:
            if not self._timed_out or self.setpoint is None:
                what = (
                    "no setpoint yet" if self.setpoint is None else f"no setpoint for {timeout:g} s"
                )
                self._statustext(
                    f"offboard: {what}: zero acceleration command",
                    dialect().MAV_SEVERITY_WARNING,
                    "sp-none" if self.setpoint is None else "sp-timeout",
                )
            self._timed_out = True
            return None
        return self.setpoint

    def accel_ned(
        self, pos_ned: np.ndarray, vel_ned: np.ndarray, v_min: float, v_max: float
    ) -> np.ndarray:
        """The acceleration command ``(3,)`` [m/s^2, NED] now (:func:`outer_loop` of
        :meth:`current`; zero without a setpoint in force)."""
        sp = self.current()
        return np.zeros(3) if sp is None else outer_loop(sp, pos_ned, vel_ned, v_min, v_max)

    def action(self, sim: Any) -> np.ndarray:
        """The action ``(1, 3)`` of :meth:`accel_ned` for aircraft 0 of ``sim``."""
        vel_enu = sim.ucav.vel_mps[:1]
        accel_ned = self.accel_ned(
            enu_to_ned(sim.ucav.pos_m[0]),
            enu_to_ned(vel_enu[0]),
            sim.profile.v_min_mps,
            sim.profile.v_max_mps,
        )
        return sim.command.to_action(
            ned_to_enu(accel_ned)[None, :], vel_enu, keep_turn_direction=True
        )
