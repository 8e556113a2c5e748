"""Telemetry logs in the ``.tlog`` format of MAVProxy, QGroundControl and MAVExplorer.

A ``.tlog`` is a sequence of MAVLink frames, each preceded by its time as an 8-byte
big-endian count of microseconds since the Unix epoch; pymavlink's ``mavlogdump.py``
and MAVExplorer read it (``mavutil.mavlink_connection(path)``).
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.files import naming_errors
from fdm_explorer.ground.mavlink import mavutil

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append frames to a ``.tlog`` file (created or truncated on opening)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self.frames = 0

    def write(self, time_us: int, frame: bytes) -> None:
        """One MAVLink frame ``frame`` (as on the wire) stamped ``time_us`` [us since epoch]."""
        with naming_errors(self.path):  # a full disk names the log
            self._file.write(_STAMP.pack(int(time_us)) + bytes(frame))
        self.frames += 1

    def flush(self) -> None:
        with naming_errors(self.path):
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            with naming_errors(self.path):
                self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading ---------------------------------------------------------------------------

#: STATUSTEXT's text field [characters]; a longer text comes in chunks of this size.
STATUSTEXT_CHUNK_CHARS = 50
#: "unknown" in GLOBAL_POSITION_INT.hdg and ADSB_VEHICLE.heading [cdeg].
UNKNOWN_CDEG = 65535
#: Degrees per unit of a ``degE7`` field.
DEG_PER_DEGE7 = 1e-7
M_PER_MM = 1e-3
MPS_PER_CMPS = 1e-2
DEG_PER_CDEG = 1e-2
S_PER_MS = 1e-3
US_PER_S = 1_000_000

_EPISODE_TEXT = re.compile(r"episode (\d+) (start|end)\b")


def read_tlog(
    path: str | Path, on_bad: Callable[[int], None] | None = None
) -> Iterator[tuple[int, Any]]:
    """Every MAVLink message of the ``.tlog`` at ``path`` with its tlog time [us since epoch].

    Frames pymavlink cannot decode (``BAD_DATA``: a broken or foreign byte run) are
    skipped; pymavlink resynchronises after one, losing that frame or the next. Messages
    outside the common dialect come as pymavlink's ``UNKNOWN_<id>`` (their checksum cannot
    be checked). The file is checked on the call, before the first message is yielded:
    a missing file, a directory, or a file with no message of the dialect at all (empty,
    text, another format) is a one-line ``ValueError``. ``on_bad`` is called with the byte
    offset reached at each skipped ``BAD_DATA`` (a frame failing its CRC, a foreign run).

    The file is read with pymavlink's log reader ``mavutil.mavlogfile``, which
    ``mavutil.mavlink_connection(path)`` opens for a tlog, but directly: the latter picks
    its reader from the name (``.bin``/``.log`` as dataflash, a ``:`` as a UDP address, a
    file under a ``/bin/`` directory is executed).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"tlog {str(path)!r}: no such file")
    if not path.is_file():
        raise ValueError(f"tlog {str(path)!r}: not a file")
    mu = mavutil()
    conn = mu.mavlogfile(str(path))
    head: list[Any] = []  # up to the first message of the dialect (whose CRC was checked)
    try:
        while not head or isinstance(head[-1], mu.mavlink.MAVLink_unknown):
            msg = _next_message(conn, on_bad)
            if msg is None:
                raise ValueError(
                    f"tlog {str(path)!r}: no MAVLink message in its "
                    f"{path.stat().st_size} bytes (not a .tlog: 8-byte big-endian "
                    "microsecond stamps, each before a MAVLink frame)"
                )
            head.append(msg)
    except BaseException:
        conn.close()
        raise
    return _messages(conn, head, on_bad)


def _next_message(conn: Any, on_bad: Callable[[int], None] | None = None) -> Any | None:
    """The next decoded message of ``conn``, or None at the end of the file."""
    while True:
        msg = conn.recv_msg()
        if msg is None or msg.get_type() != "BAD_DATA":
            return msg
        if on_bad is not None:
            on_bad(conn.f.tell())


def _stamp_us(msg: Any) -> int:
    """The tlog stamp [us since epoch] of a message read by ``mavutil.mavlogfile``.

    pymavlink's log reader keeps it in the message's ``_timestamp`` [s] (what its own
    ``mavlogdump.py`` prints; there is no getter): the one place the package reads it.
    """
    return round(msg._timestamp * US_PER_S)


def _messages(
    conn: Any, head: list[Any], on_bad: Callable[[int], None] | None
) -> Iterator[tuple[int, Any]]:
    try:
        yield from ((_stamp_us(msg), msg) for msg in head)
        while (msg := _next_message(conn, on_bad)) is not None:
            yield _stamp_us(msg), msg
    finally:
        conn.close()


def tlog_tracks(path: str | Path, system: int = 1, component: int = 1) -> dict[str, Any]:
    """What a ground station sees of the vehicle ``(system, component)`` in a ``.tlog``.

    Returns a dict; each track is a dict of equally long numpy arrays, one entry per
    message, in file order, with ``time_us`` (the tlog stamp [us since epoch]),
    ``time_s`` (the vehicle's time [s], see below) and ``episode`` (int, -1 outside one):

    ============== =============================================================
    ``vehicle``    GLOBAL_POSITION_INT: ``lat_deg``, ``lon_deg``, ``alt_m`` (MSL),
                   ``relative_alt_m`` (above home), ``vel_ned_mps`` (n, 3),
                   ``heading_deg`` (NaN where unknown)
    ``attitude``   ATTITUDE: ``roll_rad``, ``pitch_rad``, ``yaw_rad``
    ``target``     ADSB_VEHICLE: ``lat_deg``, ``lon_deg``, ``alt_m``,
                   ``heading_deg`` (NaN where unknown), ``hor_speed_mps``,
                   ``climb_mps`` (up positive), ``icao_address``, ``callsign``
    ``statustext`` STATUSTEXT: ``severity``, ``text`` (chunks joined; the time and
                   the episode are the first chunk's)
    ``episodes``   ``episode``, ``start_s``, ``end_s`` (NaN where the log ends first)
    ``home``       the last HOME_POSITION: ``lat_deg``, ``lon_deg``, ``alt_m``
                   (floats), or None where there is none
    ``counts``     ``{message type: count}`` over every source
    ``sources``    ``{(system, component): {message type: count}}``
    ``messages``   the number of messages (int)
    ============== =============================================================

    Only the vehicle's own messages make the tracks; the others (a ground station's
    heartbeats, another vehicle) are counted. ``time_s`` is the vehicle's ``time_boot_ms``
    for GLOBAL_POSITION_INT and ATTITUDE. ADSB_VEHICLE and STATUSTEXT carry no time: theirs
    is the ``time_boot_ms`` of the vehicle's latest message before them that has one plus
    the tlog time elapsed since that message (the first such message of the log anchors
    those before it; in a log without any, the time is the tlog time since its first
    message). Anchored to the latest, the time holds in a log recorded by a
    ground station, whose clock is its own wall time, as well as in the vehicle's own log
    (whose clock is the simulated time): the error is the clock difference over one
    message interval, not over the whole log.

    Episodes: a vehicle STATUSTEXT ``"episode N start ..."`` opens episode N for the
    messages after it in the file, ``"episode N end ..."`` closes it (itself included).
    """
    for name, value in (("system", system), ("component", component)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
            raise ValueError(f"tlog_tracks: {name} must be an int in [0, 255], got {value!r}")
    tracks = TrackBuilder(system, component)
    for stamp, msg in read_tlog(path):
        tracks.feed(stamp, msg)
    return tracks.result()


class TrackBuilder:
    """The tracks of :func:`tlog_tracks` of the vehicle ``(system, component)``, built
    one message at a time (:meth:`feed` in file order, then :meth:`result`).

    Rows hold, in place of the time of a message without ``time_boot_ms``, the index of
    the latest anchor (a ``(tlog us, vehicle s)`` pair of a message with one) before it;
    :meth:`result` turns it into the vehicle's time.
    """

    def __init__(self, system: int = 1, component: int = 1) -> None:
        self.me = (system, component)
        self.counts: dict[str, int] = {}
        self.sources: dict[tuple[int, int], dict[str, int]] = {}
        self.rows: dict[str, list[tuple]] = {
            "vehicle": [],
            "attitude": [],
            "target": [],
            "statustext": [],
        }
        self.anchors: list[tuple[int, float]] = []  # (tlog us, vehicle time s)
        self.episodes: dict[int, list] = {}  # episode -> [start (stamp, anchor), end]
        self.episode = -1
        self.home: dict[str, float] | None = None
        # STATUSTEXT id -> [stamp, anchor, episode, severity, text] of a chunked text
        self.chunks: dict[int, list] = {}
        self.messages = 0
        self.first_us = 0

    def feed(self, stamp: int, msg: Any) -> None:
        """One message of the log, stamped ``stamp`` [tlog us]."""
        if self.messages == 0:
            self.first_us = stamp
        self.messages += 1
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        self.counts[kind] = self.counts.get(kind, 0) + 1
        per = self.sources.setdefault(src, {})
        per[kind] = per.get(kind, 0) + 1
        if src != self.me:
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.anchors.append((stamp, boot_ms * S_PER_MS))
        anchor = len(self.anchors) - 1  # index of the latest anchor (-1: none yet)
        episode = self.episode
        if kind == "GLOBAL_POSITION_INT":
            self.rows["vehicle"].append(
                (
                    stamp,
                    msg.time_boot_ms * S_PER_MS,
                    episode,
                    msg.lat * DEG_PER_DEGE7,
                    msg.lon * DEG_PER_DEGE7,
                    msg.alt * M_PER_MM,
                    msg.relative_alt * M_PER_MM,
                    (msg.vx * MPS_PER_CMPS, msg.vy * MPS_PER_CMPS, msg.vz * MPS_PER_CMPS),
                    _cdeg(msg.hdg),
                )
            )
        elif kind == "ATTITUDE":
            self.rows["attitude"].append(
                (stamp, msg.time_boot_ms * S_PER_MS, episode, msg.roll, msg.pitch, msg.yaw)
            )
        elif kind == "ADSB_VEHICLE":
            self.rows["target"].append(
                (
                    stamp,
                    anchor,
                    episode,
                    msg.lat * DEG_PER_DEGE7,
                    msg.lon * DEG_PER_DEGE7,
                    msg.altitude * M_PER_MM,
                    _cdeg(msg.heading),
                    msg.hor_velocity * MPS_PER_CMPS,
                    msg.ver_velocity * MPS_PER_CMPS,
                    msg.ICAO_address,
                    _text(msg.callsign),
                )
            )
        elif kind == "HOME_POSITION":
            self.home = {
                "lat_deg": msg.latitude * DEG_PER_DEGE7,
                "lon_deg": msg.longitude * DEG_PER_DEGE7,
                "alt_m": msg.altitude * M_PER_MM,
            }
        elif kind == "STATUSTEXT":
            self._statustext(stamp, anchor, msg)

    def _statustext(self, stamp: int, anchor: int, msg: Any) -> None:
        """A STATUSTEXT chunk: chunks joined, episodes opened and closed."""
        text = _text(msg.text)
        chunks = self.chunks
        if msg.chunk_seq == 0:
            if msg.id in chunks:  # a new text under a pending one's id: that one ended
                self.rows["statustext"].append(tuple(chunks.pop(msg.id)))
            match = _EPISODE_TEXT.match(text)
            if match and match.group(2) == "start":
                self.episode = int(match.group(1))
                self.episodes[self.episode] = [(stamp, anchor), None]
            elif match and int(match.group(1)) in self.episodes:
                self.episodes[int(match.group(1))][1] = (stamp, anchor)
            entry = [stamp, anchor, self.episode, msg.severity, text]
            if match and match.group(2) == "end":
                self.episode = -1
        else:
            pending = chunks.get(msg.id)
            if pending is None:  # its first chunk is lost: start from this one
                pending = [stamp, anchor, self.episode, msg.severity, ""]
            entry = pending
            entry[4] += text
        if msg.id != 0 and len(text) == STATUSTEXT_CHUNK_CHARS:
            chunks[msg.id] = entry  # more to come
        else:
            chunks.pop(msg.id, None)
            self.rows["statustext"].append(tuple(entry))

    def _anchored(self, stamp: int, anchor: int) -> float:
        """The vehicle's time [s] of a message stamped ``stamp`` after anchor ``anchor``."""
        a_us, a_s = self.anchors[max(anchor, 0)]
        return a_s + (stamp - a_us) / US_PER_S

    def result(self) -> dict[str, Any]:
        """The tracks of the messages fed (see :func:`tlog_tracks`)."""
        rows = self.rows
        for entry in self.chunks.values():  # the log ended inside a chunked text
            rows["statustext"].append(tuple(entry))
        self.chunks = {}
        if not self.anchors:  # no time_boot_ms at all: the tlog time since the first message
            self.anchors.append((self.first_us, 0.0))
        anchored = self._anchored
        tracks: dict[str, Any] = {
            "vehicle": _columns(
                rows["vehicle"],
                (
                    "time_us",
                    "time_s",
                    "episode",
                    "lat_deg",
                    "lon_deg",
                    "alt_m",
                    "relative_alt_m",
                    "vel_ned_mps",
                    "heading_deg",
                ),
            ),
            "attitude": _columns(
                rows["attitude"],
                ("time_us", "time_s", "episode", "roll_rad", "pitch_rad", "yaw_rad"),
            ),
        }
        target = [(s, anchored(s, a), *rest) for s, a, *rest in rows["target"]]
        tracks["target"] = _columns(
            target,
            (
                "time_us",
                "time_s",
                "episode",
                "lat_deg",
                "lon_deg",
                "alt_m",
                "heading_deg",
                "hor_speed_mps",
                "climb_mps",
                "icao_address",
                "callsign",
            ),
        )
        texts = sorted(rows["statustext"], key=lambda r: r[0])
        texts = [(s, anchored(s, a), *rest) for s, a, *rest in texts]
        tracks["statustext"] = _columns(texts, ("time_us", "time_s", "episode", "severity", "text"))
        eps = self.episodes
        order = sorted(eps)
        tracks["episodes"] = {
            "episode": np.array(order, dtype=int),
            "start_s": np.array([anchored(*eps[k][0]) for k in order], dtype=float),
            "end_s": np.array(
                [math.nan if eps[k][1] is None else anchored(*eps[k][1]) for k in order],
                dtype=float,
            ),
        }
        tracks.update(
            home=self.home, counts=self.counts, sources=self.sources, messages=self.messages
        )
        return tracks


def _cdeg(value: int) -> float:
    """A heading [cdeg] in degrees, NaN where unknown."""
    return math.nan if value == UNKNOWN_CDEG else value * DEG_PER_CDEG


def _text(value: str | bytes) -> str:
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="replace")
    return value.split("\0", 1)[0]


_INT_COLUMNS = {"time_us", "episode", "severity", "icao_address"}
_STR_COLUMNS = {"callsign", "text"}


def _columns(rows: list[tuple], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Rows of tuples -> a dict of one numpy array per column."""
    out = {}
    for i, name in enumerate(names):
        values = [row[i] for row in rows]
        if name in _INT_COLUMNS:
            out[name] = np.array(values, dtype=np.int64)
        elif name in _STR_COLUMNS:
            out[name] = np.array(values, dtype=str)
        elif name == "vel_ned_mps":
            out[name] = np.array(values, dtype=float).reshape(len(rows), 3)
        else:
            out[name] = np.array(values, dtype=float)
    return out
