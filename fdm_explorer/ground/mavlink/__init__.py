"""MAVLink ground tools: the simulation as a MAVLink vehicle (SPEC §9).

:mod:`fdm_explorer.ground.mavlink.vehicle` streams telemetry and answers ground stations,
composing one module per concern as MAVProxy does:
:mod:`~fdm_explorer.ground.mavlink.link` (socket, bounded parser, dispatch, send),
:mod:`~fdm_explorer.ground.mavlink.messages` (encoders of a telemetry sample, the stream
schedule), :mod:`~fdm_explorer.ground.mavlink.params` (parameter protocol),
:mod:`~fdm_explorer.ground.mavlink.commands` (commands, mission, time sync),
:mod:`~fdm_explorer.ground.mavlink.offboard` (setpoint checks) and
:mod:`~fdm_explorer.ground.mavlink.stations` (ground stations heard);
:mod:`~fdm_explorer.ground.mavlink.tlog` writes and reads ``.tlog`` files;
:mod:`~fdm_explorer.ground.mavlink.replay` streams one again;
:mod:`~fdm_explorer.ground.mavlink.signing` is MAVLink 2 signing with a verify-first check.

pymavlink speaks MAVLink 1 unless ``MAVLINK20`` is set before its dialect is chosen:
:func:`mavutil` sets it and selects the common dialect, so every connection made
through it speaks MAVLink 2.
"""

from __future__ import annotations

import os
from types import ModuleType

#: The dialect every message of the package belongs to.
DIALECT = "common"


def mavutil() -> ModuleType:
    """pymavlink's ``mavutil`` with MAVLink 2 and the common dialect selected (one-line
    ``ValueError`` where pymavlink is not installed)."""
    os.environ["MAVLINK20"] = "1"
    try:
        from pymavlink import mavutil as mu
    except ModuleNotFoundError as exc:
        raise ValueError(
            f"MAVLink needs pymavlink ({exc}): pip install 'fdm-explorer[mavlink]'"
        ) from None
    if (
        getattr(mu, "current_dialect", None) != DIALECT
        or getattr(mu.mavlink, "WIRE_PROTOCOL_VERSION", "") != "2.0"
    ):
        mu.set_dialect(DIALECT)
    return mu


def dialect() -> ModuleType:
    """The MAVLink 2 common dialect module (message classes and enums)."""
    return mavutil().mavlink
