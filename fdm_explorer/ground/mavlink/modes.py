"""Flight modes and arming: what the heartbeat declares, what a ground station may ask.

The vehicle declares itself ``MAV_AUTOPILOT_PX4`` with PX4's custom modes (main mode in
bits 16-23 of ``custom_mode``, sub mode in bits 24-31): AUTO / MISSION while the policy
flies, OFFBOARD under ``--offboard``, fixed for the run. ``MAV_CMD_DO_SET_MODE`` (and
SET_MODE) to the mode in force is accepted, any other refused (``MAV_RESULT_DENIED`` and a
STATUSTEXT); arming is accepted, disarming refused, as PX4 answers in the air. How
MAVSDK, MAVProxy and QGroundControl see this is in docs/ground-tools.md ("Flight modes")."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from fdm_explorer.ground.mavlink import dialect

#: PX4's custom main modes (``px4_custom_mode.h``) and the AUTO sub modes used here.
PX4_MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
}
PX4_AUTO_SUB_MODES = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOWME",
    9: "PRECLAND",
}
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
PX4_SUB_AUTO_MISSION = 4


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4's ``custom_mode`` of main mode ``main`` and sub mode ``sub``."""
    return (int(main) << 16) | (int(sub) << 24)


#: The two modes of this vehicle: the policy flies (MISSION), a peer flies (OFFBOARD).
MISSION = custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION)
OFFBOARD = custom_mode(PX4_MAIN_OFFBOARD)


def mode_name(custom: int) -> str:
    """The name PX4's tools give ``custom`` (``MISSION``, ``OFFBOARD``, ``POSCTL``...;
    ``MODE(main/sub)`` for one PX4 has not)."""
    main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
    if main == PX4_MAIN_AUTO and sub in PX4_AUTO_SUB_MODES:
        return PX4_AUTO_SUB_MODES[sub]
    if main in PX4_MAIN_MODES and main != PX4_MAIN_AUTO:
        return PX4_MAIN_MODES[main]
    return f"MODE({main}/{sub})"


def base_mode() -> int:
    """The heartbeat's base mode: custom mode, armed, PX4's flags of an autonomous mode."""
    mav = dialect()
    return (
        mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | mav.MAV_MODE_FLAG_SAFETY_ARMED
        | mav.MAV_MODE_FLAG_AUTO_ENABLED
        | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
    )


class Modes:
    """The mode in force (fixed by ``offboard``) and the answers to mode and arming
    requests; ``statustext(text, severity, key)`` tells the ground station why a request
    was refused."""

    def __init__(
        self, offboard: bool, statustext: Callable[[str, int | None, str | None], None]
    ) -> None:
        self.offboard = offboard
        self.custom_mode = OFFBOARD if offboard else MISSION
        self._statustext = statustext

    @property
    def name(self) -> str:
        """The mode in force, as ground stations name it."""
        return mode_name(self.custom_mode)

    def commands(self) -> dict[int, Callable[[list[float]], int]]:
        """The commands answered here, by ``MAV_CMD``: ``handler(params) -> MAV_RESULT``."""
        mav = dialect()
        return {
            mav.MAV_CMD_DO_SET_MODE: self.on_do_set_mode,
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self.on_arm_disarm,
        }

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"SET_MODE": self.on_set_mode}

    def refusal(self, base: float, custom: float) -> str | None:
        """Why a change to base mode ``base`` / custom mode ``custom`` is refused (one
        line), None if it is the mode in force."""
        if not (math.isfinite(base) and math.isfinite(custom)):
            return "mode refused: base or custom mode not finite"
        if not int(base) & dialect().MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return (
                f"mode refused: base mode {int(base)} lacks "
                "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (PX4 custom modes only)"
            )
        want = int(custom) & 0xFFFF0000
        if want == self.custom_mode:
            return None
        name = mode_name(want)
        if want == OFFBOARD:
            return "mode OFFBOARD refused: offboard control is off (run with --offboard)"
        if want == MISSION:
            return (
                "mode MISSION refused: an external peer flies this run (--offboard), "
                "the mode is OFFBOARD"
            )
        return (
            f"mode {name} refused: this run flies {self.name} only (MISSION: the "
            "policy; OFFBOARD: a peer, with --offboard)"
        )

    def on_do_set_mode(self, p: list[float]) -> int:
        """``MAV_CMD_DO_SET_MODE`` (param1 base mode, param2 PX4 main mode, param3 sub
        mode): the ``MAV_RESULT``."""
        mav = dialect()
        main, sub = p[1], p[2]
        if not (math.isfinite(main) and math.isfinite(sub)):
            why = self.refusal(p[0], math.nan)
        else:
            why = self.refusal(p[0], custom_mode(int(main) & 0xFF, int(sub) & 0xFF))
        if why is None:
            return mav.MAV_RESULT_ACCEPTED
        self._statustext(why, mav.MAV_SEVERITY_WARNING, "mode-refused")
        return mav.MAV_RESULT_DENIED

    def on_set_mode(self, msg: Any) -> None:
        """SET_MODE (no acknowledgement in MAVLink): a refusal said in a STATUSTEXT."""
        if msg.target_system not in (0, 1):
            return
        why = self.refusal(float(msg.base_mode), float(msg.custom_mode))
        if why is not None:
            self._statustext(why, dialect().MAV_SEVERITY_WARNING, "mode-refused")

    def on_arm_disarm(self, p: list[float]) -> int:
        """``MAV_CMD_COMPONENT_ARM_DISARM``: arm accepted (armed already), disarm denied."""
        mav = dialect()
        if p[0] == 1.0:
            return mav.MAV_RESULT_ACCEPTED
        if p[0] != 0.0:
            self._statustext(
                f"arm/disarm refused: param1 {p[0]:g} is neither 1 (arm) nor 0 (disarm)",
                mav.MAV_SEVERITY_WARNING,
                "arm-refused",
            )
            return mav.MAV_RESULT_DENIED
        self._statustext(
            "disarm refused: the aircraft is in flight (it is armed for the whole run)",
            mav.MAV_SEVERITY_WARNING,
            "disarm-refused",
        )
        return mav.MAV_RESULT_DENIED
