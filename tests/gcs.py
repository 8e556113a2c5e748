"""A minimal ground station for the MAVLink tests: one UDP socket, pymavlink's parser.

``Gcs(port)`` listens on 127.0.0.1 (port 0: any free one, see :attr:`Gcs.port`); the
vehicle streams to it with ``udpout:127.0.0.1:<port>``; :meth:`Gcs.send` answers to
where the vehicle's frames came from.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from fdm_explorer.ground.mavlink import dialect


class _Out:
    """The file pymavlink writes to: the socket, towards the vehicle."""

    def __init__(self, gcs: Gcs) -> None:
        self.gcs = gcs

    def write(self, buf: bytes) -> None:
        self.gcs.send_raw(bytes(buf))


class Gcs:
    """System 255 component 190, as MAVProxy or QGroundControl."""

    def __init__(self, port: int = 0, system: int = 255, component: int = 190) -> None:
        self.mod = dialect()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.url = f"udpout:127.0.0.1:{self.port}"
        self.mav = self.mod.MAVLink(_Out(self), srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.frames: list[bytes] = []  # every datagram received
        self.msgs: list[Any] = []  # every message parsed, in order
        self.stamps: list[float] = []  # time.monotonic() of each message

    def send_raw(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        dest = to or self.peer
        assert dest is not None, "no frame from the vehicle yet: nowhere to send"
        self.sock.sendto(data, dest)

    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    def heartbeat(self) -> None:
        m = self.mod
        self.send(
            m.MAVLink_heartbeat_message(
                m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3
            )
        )

    def pump(self, timeout_s: float = 0.0) -> list[Any]:
        """Read what arrives within ``timeout_s`` (at least what is waiting now)."""
        out = []
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left > 0:
                self.sock.settimeout(left)
            else:
                self.sock.setblocking(False)
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, TimeoutError):
                if time.monotonic() >= end:
                    break
                continue
            self.peer = addr
            self.frames.append(data)
            for msg in self.mav.parse_buffer(bytearray(data)) or []:
                if msg.get_type() != "BAD_DATA":
                    out.append(msg)
                    self.msgs.append(msg)
                    self.stamps.append(time.monotonic())
        return out

    def wait_for(
        self, kind: str, timeout_s: float = 5.0, pred: Callable[[Any], bool] | None = None
    ) -> Any:
        """The first new message of type ``kind`` (matching ``pred``) within ``timeout_s``;
        None if none came."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for msg in self.pump(min(0.05, max(0.0, end - time.monotonic()))):
                if msg.get_type() == kind and (pred is None or pred(msg)):
                    return msg
        return None

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == kind]

    def close(self) -> None:
        self.sock.close()
