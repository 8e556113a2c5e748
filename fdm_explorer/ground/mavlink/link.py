"""The vehicle's MAVLink link: the socket, the bounded parser, dispatch, send.

A :class:`Link` is system :data:`SYSTEM_ID` component :data:`COMPONENT_ID` on a pymavlink
connection (MAVLink 2, common dialect). It sends messages (signed when signing is on,
:mod:`fdm_explorer.ground.mavlink.signing`, link id 0) and hands what it receives to the
handler registered for its type (:meth:`Link.handle`); the protocols live in their own
modules (:mod:`~fdm_explorer.ground.mavlink.params`,
:mod:`~fdm_explorer.ground.mavlink.commands`, :mod:`~fdm_explorer.ground.mavlink.offboard`,
:mod:`~fdm_explorer.ground.mavlink.stations`). Every frame sent and received goes to the
``.tlog`` when there is one, stamped with the vehicle's clock.

Input is read when the run polls (:meth:`Link.poll`): per poll at most
:data:`INPUT_BUDGET_S` of work plus the message in hand, and :data:`INPUT_BUDGET_BYTES`
plus one datagram; what is left waits for the next poll. Garbage, floods, truncated
frames, bad CRCs, unknown message ids and values no handler expects cost that bounded
time and are counted (:attr:`Link.bad_frames`, by reason in :attr:`Link.bad_reasons`),
never raised; a message type limited by :meth:`Link.limit` is handled at most once per
its period per sender (no amplification).
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import select
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fdm_explorer.ground.mavlink import dialect, mavutil
from fdm_explorer.ground.mavlink.signing import DROPPED_REASON as SIGNATURE_DROPPED
from fdm_explorer.ground.mavlink.signing import enable_signing
from fdm_explorer.ground.mavlink.tlog import TlogWriter

SYSTEM_ID, COMPONENT_ID = 1, 1
#: Where QGroundControl listens by default.
DEFAULT_URL = "udpout:127.0.0.1:14550"
#: Connection strings accepted (pymavlink's): ``scheme:host:port``.
URL_SCHEMES = ("udpout", "udpin", "udp", "udpbcast", "tcp", "tcpin")
#: Most work [s] and bytes one poll spends on input (the flood bound).
INPUT_BUDGET_S = 0.002
INPUT_BUDGET_BYTES = 65_536


def check_url(url: str, flag: str = "--mavlink") -> str:
    """``url`` if it is a connection string ``scheme:host:port`` of :data:`URL_SCHEMES`;
    one-line ``ValueError`` otherwise."""
    m = re.fullmatch(r"([a-z]+):([^:\s]+):(\d{1,5})", str(url).strip())
    if m is None or m.group(1) not in URL_SCHEMES or not 0 < int(m.group(3)) < 65536:
        raise ValueError(
            f"{flag} {url!r} must be a connection string SCHEME:HOST:PORT with "
            f"SCHEME one of {', '.join(URL_SCHEMES)} and PORT in 1-65535 "
            f"(e.g. {DEFAULT_URL}, where QGroundControl listens)"
        )
    return str(url).strip()


def open_connection(url: str) -> Any:
    """pymavlink's connection on the checked ``url`` as :data:`SYSTEM_ID`:
    :data:`COMPONENT_ID`, robust parsing on; one-line ``ValueError`` for a host that
    cannot be resolved or a connection that cannot be opened."""
    host = url.split(":")[1]
    try:  # pymavlink would drop every frame to a host it cannot resolve, silently
        socket.getaddrinfo(host, None)
    except OSError as exc:
        raise ValueError(
            f"--mavlink {url!r}: host {host!r} cannot be resolved ({exc.strerror or exc})"
        ) from None
    try:  # pymavlink print()s its retries ("Connection refused sleeping"): kept out of
        # stdout (--json) and stderr, whose one line says why the link did not open
        with contextlib.redirect_stdout(io.StringIO()):
            conn = mavutil().mavlink_connection(
                url, source_system=SYSTEM_ID, source_component=COMPONENT_ID, robust_parsing=True
            )
    except Exception as exc:  # noqa: BLE001 (socket, resolver, tcp refusal: one line)
        raise ValueError(
            f"--mavlink {url!r}: cannot open it ({type(exc).__name__}: {exc})"
        ) from None
    conn.mav.robust_parsing = True
    return conn


def reset_parser(mav: Any) -> None:
    """Empty the input buffer of pymavlink's parser ``mav`` (a ``MAVLink`` object).

    The one place that touches pymavlink's parser internals: its ``MAVLink`` class has no
    public reset, and the link needs one where a datagram ends inside a frame (its
    remainder would swallow the next datagram's frames) and where the parser raised on
    garbage. The fields are those ``MAVLink.__init__`` sets (pymavlink 2.4).
    """
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = dialect().HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


def reason_key(reason: str) -> str:
    """A parser's ``BAD_DATA`` reason without its numbers and quotes: one counter key per
    kind of fault, not one per frame."""
    return re.split(r"[\d:=.('\"]", reason, maxsplit=1)[0].strip()


class Link:
    """System 1 component 1 on ``url`` (see the module docstring).

    Args:
        url: pymavlink connection string (:func:`check_url`).
        clock_us: the vehicle's clock [us since the epoch] (the tlog's stamps).
        tlog: path of a ``.tlog`` recording every frame sent and received.
        signing_key: 32-byte MAVLink 2 secret key (signing on, link id 0): unsigned or
            badly signed input is dropped and counted in :attr:`signing`.
        on_error: ``on_error(kind, exc)`` where handling a message of type ``kind``
            raised ``exc`` (counted; the run goes on).
    """

    def __init__(
        self,
        url: str,
        clock_us: Callable[[], int],
        *,
        tlog: str | Path | None = None,
        signing_key: bytes | None = None,
        on_error: Callable[[str, Exception], None] | None = None,
    ) -> None:
        self.url = check_url(url)
        self.conn = open_connection(self.url)
        self.mav = self.conn.mav
        self._unknown = dialect().MAVLink_unknown  # (looked up once: the input loop's)
        self._datagrams = isinstance(self.conn, mavutil().mavudp)
        self.signing: Any = None
        if signing_key is not None:
            self.signing = enable_signing(self.mav, signing_key, link_id=0)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self._clock_us = clock_us
        self._on_error = on_error
        self.handlers: dict[str, Callable[[Any], None]] = {}
        self.sent: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.bad_frames = 0
        self.bad_reasons: Counter[str] = Counter()
        self.send_errors = 0
        self.max_poll_bytes = 0  # the most input bytes one poll read (the flood bound)
        self.decimated: Counter[str] = Counter()  # logged, kept off the wire (by type)
        #: held while sending and while handling input: the heartbeat's thread and the
        #: run's share the connection and the tlog
        self.lock = threading.RLock()
        self._limits: dict[str, float] = {}  # message type -> period [s, wall clock]
        self._answered: dict[tuple[str, int, int], float] = {}  # (type, sender) -> wall s

    def handle(self, handlers: dict[str, Callable[[Any], None]]) -> None:
        """Register handlers by message type (``get_type()``); one per type."""
        for kind in handlers:
            if kind in self.handlers:
                raise ValueError(f"two handlers for {kind}")
        self.handlers.update(handlers)

    def limit(self, kind: str, period_s: float) -> None:
        """Handle messages of type ``kind`` at most once per ``period_s`` [s, wall clock]
        per sender; the others are counted as ``"<kind> repeated"`` and dropped."""
        self._limits[kind] = period_s

    def send(self, msg: Any, wire: bool = True, log: bool = True) -> None:
        """Send one message (signed when signing is on) and log it. A link that refuses
        (a peer gone) loses the message, counted in :attr:`send_errors`, and the run goes
        on. ``wire=False``: to the tlog only (a stream decimated for the wall clock; its
        sequence number not spent, so a ground station counts no loss), counted in
        :attr:`decimated`. ``log=False``: to the wire only (a held message sent late,
        logged when it was made)."""
        with self.lock:
            if not wire:
                self.decimated[msg.get_type()] += 1
                if self.tlog is not None:
                    msg.pack(self.mav)  # (the frame as it would go, seq not advanced)
                    self.tlog.write(self._clock_us(), msg.get_msgbuf())
                return
            try:
                self.mav.send(msg)
            except OSError:
                self.send_errors += 1
                return
            self.sent[msg.get_type()] += 1
            if log and self.tlog is not None:
                self.tlog.write(self._clock_us(), msg.get_msgbuf())

    def poll(self, timeout_s: float = 0.0) -> None:
        """Handle the input waiting now, then wait up to ``timeout_s`` for more (handling
        it too); at most :data:`INPUT_BUDGET_S` of work per call beyond the wait."""
        self.read()
        if timeout_s > 0.0:
            fd = getattr(self.conn, "fd", None)
            if fd is None:
                time.sleep(timeout_s)
            else:
                try:
                    ready, _, _ = select.select([fd], [], [], timeout_s)
                except (OSError, ValueError):
                    ready = []
                    time.sleep(timeout_s)
                if ready:
                    self.read()

    def read(self) -> None:
        """Handle input for at most :data:`INPUT_BUDGET_S` (checked after each message,
        so one always is, and before each read but the first) and
        :data:`INPUT_BUDGET_BYTES` (checked before each read: one datagram more at most).
        What a datagram holds beyond the time budget stays in the parser for the next
        poll; a frame cut short ends with its datagram. Unknown message ids and repeated
        limited messages are counted and dropped."""
        start = time.perf_counter()
        got = 0
        data = b""  # fed to the parser with its first parse_char call
        while True:
            while True:  # the messages in the parser (what the last read or poll left)
                try:
                    msg = self.mav.parse_char(data)
                except Exception:  # noqa: BLE001 (whatever pymavlink raises on garbage)
                    self.bad_frames += 1
                    self.bad_reasons["unparsable"] += 1
                    reset_parser(self.mav)
                    msg = None
                data = b""
                if msg is None:
                    break
                self._admit(msg)
                if time.perf_counter() - start >= INPUT_BUDGET_S:
                    return
            if self._datagrams:  # one datagram is whole frames: a truncated one ends here
                if self.mav.buf_len() > 0:
                    self.bad_frames += 1
                    self.bad_reasons["truncated frame"] += 1
                reset_parser(self.mav)
            if got >= INPUT_BUDGET_BYTES or (got and time.perf_counter() - start >= INPUT_BUDGET_S):
                return  # (datagrams of no whole frame: time checked per datagram too)
            try:
                data = self.conn.recv(INPUT_BUDGET_BYTES)
            except (OSError, ValueError):  # a peer gone (tcp): nothing to read
                return
            if not data:
                return
            got += len(data)
            self.max_poll_bytes = max(self.max_poll_bytes, got)

    def feed(self, data: bytes) -> None:
        """Handle ``data`` as one datagram read from the connection, all of it, with no
        budget (a test's input that must not depend on a socket's delivery; a replay's):
        garbage, a truncated tail and handlers that raise are counted as :meth:`read`
        counts them."""
        with self.lock:
            while True:
                try:
                    msg = self.mav.parse_char(data)
                except Exception:  # noqa: BLE001 (whatever pymavlink raises on garbage)
                    self.bad_frames += 1
                    self.bad_reasons["unparsable"] += 1
                    reset_parser(self.mav)
                    msg = None
                data = b""
                if msg is None:
                    break
                self._admit(msg)
            if self.mav.buf_len() > 0:
                self.bad_frames += 1
                self.bad_reasons["truncated frame"] += 1
            reset_parser(self.mav)

    def _admit(self, msg: Any) -> None:
        """One parsed message: dropped (unknown id, a limited type repeated) or handled."""
        kind, now = msg.get_type(), time.monotonic()
        key = (kind, msg.get_srcSystem(), msg.get_srcComponent())
        if isinstance(msg, self._unknown):
            self.bad_frames += 1
            self.bad_reasons["unknown message id"] += 1
        elif kind in self._limits and now - self._answered.get(key, -math.inf) < self._limits[kind]:
            self.bad_reasons[f"{kind} repeated"] += 1  # no amplification
        else:
            if kind in self._limits:
                self._answered[key] = now
            try:
                with self.lock:
                    self.dispatch(msg)
            except Exception as exc:  # noqa: BLE001 (odd values: one line, no stop)
                self._failed(kind, exc)

    def _failed(self, kind: str, exc: Exception) -> None:
        self.bad_frames += 1
        self.bad_reasons[f"unhandled {kind}"] += 1
        if self._on_error is not None:
            self._on_error(kind, exc)

    def dispatch(self, msg: Any) -> None:
        """Count, log and hand ``msg`` to its handler when it is for this vehicle; a
        handler that raises is counted (the run goes on)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", "bad data"))
            if self.signing is not None and reason == SIGNATURE_DROPPED:
                return  # unsigned, badly signed or replayed: counted by self.signing
            self.bad_frames += 1  # keyed by the reason without its numbers: a few keys
            self.bad_reasons[reason_key(reason)] += 1
            return
        if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() == COMPONENT_ID:
            return  # our own frames (a looped-back link)
        self.received[kind] += 1
        if self.tlog is not None:
            self.tlog.write(self._clock_us(), msg.get_msgbuf())
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if tsys not in (0, SYSTEM_ID) or tcomp not in (0, COMPONENT_ID):
            return  # for another vehicle or component
        handler = self.handlers.get(kind)
        if handler is not None:
            try:
                handler(msg)
            except Exception as exc:  # noqa: BLE001 (a peer's message never stops the run)
                self._failed(kind, exc)

    def close(self) -> None:
        """Close the tlog and the connection."""
        try:
            if self.tlog is not None:
                self.tlog.close()
        finally:
            try:
                self.conn.close()
            except OSError:
                pass


class LinkState:
    """The counters and objects of a :class:`Link` as attributes of the object that holds
    it as ``self.link`` (the vehicle's read-only view of its link)."""

    link: Link

    @property
    def conn(self) -> Any:
        """pymavlink's connection."""
        return self.link.conn

    @property
    def mav(self) -> Any:
        """pymavlink's ``MAVLink`` object of the connection."""
        return self.link.mav

    @property
    def signing(self) -> Any:
        """The signing counters (:class:`~fdm_explorer.ground.mavlink.signing.SigningStats`),
        None without signing."""
        return self.link.signing

    @property
    def tlog(self) -> Any:
        """The :class:`~fdm_explorer.ground.mavlink.tlog.TlogWriter`, None without one."""
        return self.link.tlog

    @property
    def sent(self) -> Counter[str]:
        """Messages sent, by type."""
        return self.link.sent

    @property
    def received(self) -> Counter[str]:
        """Messages received from others, by type."""
        return self.link.received

    @property
    def bad_reasons(self) -> Counter[str]:
        """Input dropped, by reason."""
        return self.link.bad_reasons

    @property
    def bad_frames(self) -> int:
        """Input frames dropped (garbage, bad CRCs, unknown ids, handlers that raised)."""
        return self.link.bad_frames

    @property
    def send_errors(self) -> int:
        """Messages the link refused to send."""
        return self.link.send_errors

    @property
    def max_poll_bytes(self) -> int:
        """The most input bytes one poll read (the flood bound); settable (0 to restart)."""
        return self.link.max_poll_bytes

    @max_poll_bytes.setter
    def max_poll_bytes(self, value: int) -> None:
        self.link.max_poll_bytes = value
