"""Telemetry logs in the ``.tlog`` format of MAVProxy, QGroundControl and MAVExplorer.

A ``.tlog`` is a sequence of MAVLink frames, each preceded by its time as an 8-byte
big-endian count of microseconds since the Unix epoch; pymavlink's ``mavlogdump.py``
and MAVExplorer read it (``mavutil.mavlink_connection(path)``).
"""

from __future__ import annotations

import struct
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append frames to a ``.tlog`` file (created or truncated on opening)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self.frames = 0

    def write(self, time_us: int, frame: bytes) -> None:
        """One MAVLink frame ``frame`` (as on the wire) stamped ``time_us`` [us since epoch]."""
        self._file.write(_STAMP.pack(int(time_us)) + bytes(frame))
        self.frames += 1

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
