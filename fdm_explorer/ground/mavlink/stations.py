"""The ground stations a vehicle hears: HEARTBEAT of ``MAV_TYPE_GCS``, noticed and lost.

A ground station's first heartbeat (or its first after it was lost) is logged; one silent
for :data:`GCS_TIMEOUT_S` of wall clock is logged as lost. No listener at all is normal.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from fdm_explorer.ground.mavlink import dialect

#: A ground station silent this long [s, wall clock] is reported lost.
GCS_TIMEOUT_S = 5.0


class GroundStations:
    """``(system, component)`` of the ground stations heard; ``on_log`` takes the lines,
    ``on_new(system, component)`` is called at a station's first heartbeat (or its first
    after it was lost)."""

    def __init__(
        self, on_log: Callable[[str], None], on_new: Callable[[int, int], None] | None = None
    ) -> None:
        self._log = on_log
        self._on_new = on_new
        self.seen: dict[tuple[int, int], float] = {}  # (sys, comp) -> last heartbeat [s]
        self._lost: set[tuple[int, int]] = set()

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The message types handled, by name, and their handlers."""
        return {"HEARTBEAT": self.on_heartbeat}

    def on_heartbeat(self, msg: Any) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.type != dialect().MAV_TYPE_GCS:
            return
        if key not in self.seen or key in self._lost:
            self._log(f"ground station heartbeat from system {key[0]} component {key[1]}")
            self._lost.discard(key)
            self.seen[key] = time.monotonic()  # (present before it is greeted)
            if self._on_new is not None:
                self._on_new(*key)
        self.seen[key] = time.monotonic()

    def check_lost(self, now: float) -> None:
        """Log the stations silent for :data:`GCS_TIMEOUT_S` at ``now`` [s, monotonic]."""
        for key, seen in self.seen.items():
            if key not in self._lost and now - seen > GCS_TIMEOUT_S:
                self._lost.add(key)
                self._log(
                    f"ground station system {key[0]} component {key[1]} silent for "
                    f"{GCS_TIMEOUT_S:g} s"
                )

    @property
    def present(self) -> list[tuple[int, int]]:
        """``(system, component)`` of the ground stations heard and not lost."""
        return [k for k in self.seen if k not in self._lost]
