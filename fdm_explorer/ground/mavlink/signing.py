"""MAVLink 2 message signing with a verify-first check (SPEC §9).

A signed MAVLink 2 frame ends in a 13-byte block: link id (1 byte), timestamp (6 bytes,
10 us units since 2015-01-01 00:00 UTC) and the first 6 bytes of
``SHA-256(secret_key + frame_up_to_the_timestamp)``. A receiver keeps the newest
timestamp of each stream ``(link id, system, component)`` and rejects a frame whose
timestamp is not newer, so a recorded frame cannot be replayed.

pymavlink's stock ``MAVLink.check_signature`` stores a stream's timestamp *before* it
checks the hash: one forged frame carrying the ground station's ids and a timestamp far
in the future makes every later genuine frame "old", and the real ground station is
locked out. :func:`enable_signing` installs a check that verifies the hash first; only a
verified frame may move a stream's timestamp or the link's own.

The key file (``--signing-key FILE``) holds the 32-byte secret key as 64 hex digits;
:func:`write_signing_key` makes one.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdm_explorer.ground.mavlink import dialect

#: Length of a MAVLink 2 secret key [bytes].
KEY_BYTES = 32
#: Unix time of the MAVLink signing epoch, 2015-01-01 00:00:00 UTC [s].
SIGNING_EPOCH_UNIX_S = 1420070400
#: Signing timestamp units per second (one unit is 10 us).
TIMESTAMP_UNITS_PER_S = 100_000
#: Largest signing timestamp (48 bits) [10 us].
TIMESTAMP_MAX = 2**48 - 1
#: A stream not seen before is accepted when its timestamp is at most this far behind the
#: link's own timestamp (the MAVLink rule pymavlink keeps) [10 us]: one minute.
NEW_STREAM_WINDOW = 60 * TIMESTAMP_UNITS_PER_S
#: ``reason`` of the ``BAD_DATA`` message pymavlink returns for a dropped frame.
DROPPED_REASON = "Invalid signature"

_SIGNATURE_BLOCK_BYTES = 13  # link id (1) + timestamp (6) + hash (6)
_HASH_BYTES = 6
_IFLAG_SIGNED = 0x01
_MAGIC_V2 = 0xFD
_KEY_FILE_MAX_BYTES = 4096  # a key file is 64 hex digits; anything this long is not one
_KEY_FORM = (
    f"exactly {2 * KEY_BYTES} hex digits (the {KEY_BYTES}-byte secret key; "
    "no passphrases or other forms)"
)


def signing_timestamp(unix_time_s: float) -> int:
    """The MAVLink signing timestamp [10 us since 2015-01-01 UTC] of a Unix time [s]."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S))


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte secret key in ``path``: a file of exactly 64 hex digits (whitespace
    around them allowed). One-line ``ValueError`` for anything else."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = f.read(_KEY_FILE_MAX_BYTES + 1)
    except FileNotFoundError:
        raise ValueError(
            f"signing key file {path} does not exist; it must hold {_KEY_FORM}"
        ) from None
    except OSError as exc:
        raise ValueError(
            f"signing key file {path} cannot be read ({exc.strerror or exc}); "
            f"it must hold {_KEY_FORM}"
        ) from None
    if len(data) > _KEY_FILE_MAX_BYTES:
        raise ValueError(
            f"signing key file {path} is over {_KEY_FILE_MAX_BYTES} bytes; it must hold {_KEY_FORM}"
        )
    try:
        text = data.decode("ascii").strip()
    except UnicodeDecodeError:
        raise ValueError(
            f"signing key file {path} holds non-ASCII bytes; it must hold {_KEY_FORM}"
        ) from None
    if not text:
        raise ValueError(f"signing key file {path} is empty; it must hold {_KEY_FORM}")
    bad = next((c for c in text if c not in "0123456789abcdefABCDEF"), None)
    if bad is not None:
        raise ValueError(
            f"signing key file {path} holds {bad!r}, not a hex digit; it must hold {_KEY_FORM}"
        )
    if len(text) != 2 * KEY_BYTES:
        raise ValueError(
            f"signing key file {path} holds {len(text)} hex digits; it must hold {_KEY_FORM}"
        )
    return bytes.fromhex(text)


def write_signing_key(path: str | Path, key: bytes | None = None) -> bytes:
    """Write ``key`` (a fresh random one when ``None``) to a new file ``path`` as 64 hex
    digits and a newline, readable by its owner only (mode 0600); returns the key.
    Refuses (``ValueError``) to overwrite an existing file."""
    key = secrets.token_bytes(KEY_BYTES) if key is None else _checked_key(key)
    path = Path(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise ValueError(
            f"signing key file {path} already exists; remove it or choose another path"
        ) from None
    except OSError as exc:
        raise ValueError(
            f"signing key file {path} cannot be created ({exc.strerror or exc})"
        ) from None
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


@dataclass
class SigningStats:
    """What the verify-first check did with incoming frames (counts since
    :func:`enable_signing`); ``last_drop`` says why the latest frame was dropped."""

    link_id: int
    accepted: int = 0
    dropped_unsigned: int = 0
    dropped_bad_signature: int = 0
    dropped_replay: int = 0
    last_drop: str = ""

    @property
    def dropped(self) -> int:
        """All dropped frames."""
        return self.dropped_unsigned + self.dropped_bad_signature + self.dropped_replay


def is_dropped(msg: Any) -> bool:
    """Whether ``msg`` (from ``parse_buffer``/``parse_char`` with ``robust_parsing``)
    stands for a frame the signing check dropped."""
    return msg.get_type() == "BAD_DATA" and getattr(msg, "reason", None) == DROPPED_REASON


def enable_signing(
    mav: Any,
    key: bytes,
    *,
    link_id: int = 0,
    initial_timestamp: int | None = None,
    clock: Callable[[], float] | None = time.time,
) -> SigningStats:
    """Sign what ``mav`` sends and accept only verified signed frames; returns the live
    counters.

    ``mav`` is a pymavlink ``MAVLink`` object (or a ``mavutil`` connection, whose ``.mav``
    is used); ``key`` the 32-byte secret (:func:`load_signing_key`); ``link_id`` the link
    id of outgoing frames (0 for the vehicle's telemetry). ``initial_timestamp`` [10 us
    since 2015-01-01 UTC] starts the outgoing timestamp (``clock()`` when ``None``);
    ``clock`` gives the Unix time [s] that the outgoing timestamp never falls behind when a
    frame is sent through ``mav.send`` (every ``*_send`` method does), so that a ground
    station connecting later does not take the vehicle's stream for a stale one; ``None``
    leaves the timestamp to count frames only, as pymavlink does.

    Installed on this ``mav`` instance only (not on the class):

    - ``mav.signing``: secret key, link id, timestamp, ``sign_outgoing=True``;
    - ``mav.check_signature``: the verify-first check. Hash first; then the stream's
      timestamp must be newer than the last verified one, or, for a stream not yet seen,
      at most :data:`NEW_STREAM_WINDOW` behind the link's timestamp; only then do the
      stream's and the link's timestamps move;
    - ``mav.signing.allow_unsigned_callback``: rejects every unsigned frame (MAVLink 1
      included) and counts it;
    - ``mav.decode``: pymavlink returns frames of message ids outside the dialect
      (``UNKNOWN_<id>``) before any signature check; the wrapper applies the same rules
      to them;
    - ``mav.send`` (only with ``clock``): moves the timestamp up to ``clock()`` first.

    A dropped frame is counted once in the returned :class:`SigningStats`. With
    ``robust_parsing=True`` (``mavutil.mavlink_connection``'s default) pymavlink's
    ``parse_buffer``/``parse_char`` then returns, in its place, a ``MAVLink_bad_data``
    message: ``get_type() == "BAD_DATA"``, ``reason == "Invalid signature"``
    (:data:`DROPPED_REASON`, :func:`is_dropped`), ``data`` the frame's bytes; pymavlink
    also adds 1 to ``mav.total_receive_errors``. Other ``BAD_DATA`` (a bad CRC, a bad
    prefix) are not signing drops and are not counted. Without ``robust_parsing``
    pymavlink raises ``MAVError("Invalid signature")`` instead, and ``parse_buffer``
    loses the frames it had already parsed in that call. A frame that passes has
    ``msg._signed`` true and ``msg._link_id`` its link id.

    Do not call ``mavutil``'s ``setup_signing`` on the same connection afterwards: it
    replaces the unsigned-frame rule.
    """
    mav = getattr(mav, "mav", mav)
    if not hasattr(mav, "signing") or not hasattr(mav, "decode"):
        raise ValueError(
            f"enable_signing needs a pymavlink MAVLink object or mavutil "
            f"connection, got {type(mav).__name__}"
        )
    key = _checked_key(key)
    if isinstance(link_id, bool) or not isinstance(link_id, int) or not 0 <= link_id <= 255:
        raise ValueError(f"signing link id must be an integer in 0..255, got {link_id!r}")
    if initial_timestamp is None:
        initial_timestamp = signing_timestamp(time.time() if clock is None else clock())
    elif (
        isinstance(initial_timestamp, bool)
        or not isinstance(initial_timestamp, int)
        or not 0 <= initial_timestamp <= TIMESTAMP_MAX
    ):
        raise ValueError(
            "signing initial_timestamp must be an integer in 0..2**48-1 "
            f"[10 us since 2015-01-01 UTC], got {initial_timestamp!r}"
        )

    signing = mav.signing
    signing.secret_key = key
    signing.link_id = link_id
    signing.timestamp = initial_timestamp
    signing.sign_outgoing = True
    signing.stream_timestamps = {}
    stats = SigningStats(link_id=link_id)
    check = VerifyFirst(signing, stats, mav.decode)
    # pymavlink has no hook for these: its MAVLink object calls self.check_signature,
    # self.decode and self.signing.allow_unsigned_callback, so they are replaced on this
    # instance (the one place the package changes pymavlink's behaviour)
    mav.check_signature = check.check_signature
    signing.allow_unsigned_callback = check.reject_unsigned
    mav.decode = check.decode
    if clock is not None:
        mav.send = _clocked_send(mav.send, signing, clock)
    return stats


class VerifyFirst:
    """The verify-first check of one link's incoming frames (see :func:`enable_signing`).

    ``signing`` is pymavlink's ``MAVLinkSigning`` of the link (key, timestamps),
    ``stats`` the counters it updates, ``stock_decode`` pymavlink's own ``decode`` of the
    link, wrapped by :meth:`decode`.
    """

    def __init__(
        self, signing: Any, stats: SigningStats, stock_decode: Callable[[bytearray], Any]
    ) -> None:
        self.signing = signing
        self.stats = stats
        self._stock_decode = stock_decode
        self._mavlink = dialect()
        # a failed check_signature is followed by the unsigned callback: counted once
        self._failed_check = False

    def verify(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """The verify-first check of one signed frame; counts its verdict."""
        signing, stats = self.signing, self.stats
        signature = bytes(msgbuf[-_SIGNATURE_BLOCK_BYTES:])
        link, timestamp = signature[0], int.from_bytes(signature[1:7], "little")
        expected = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-_HASH_BYTES])).digest()
        if not hmac.compare_digest(expected[:_HASH_BYTES], signature[7:]):
            stats.dropped_bad_signature += 1
            stats.last_drop = (
                f"bad signature (link {link}, system {src_system}, component {src_component})"
            )
            return False
        stream = (link, src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            stats.dropped_replay += 1
            stats.last_drop = (
                f"replayed or old timestamp {timestamp} <= {last} (link {link}, "
                f"system {src_system}, component {src_component})"
            )
            return False
        if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
            stats.dropped_replay += 1
            stats.last_drop = (
                f"new stream over a minute behind: timestamp {timestamp} < "
                f"{signing.timestamp} - {NEW_STREAM_WINDOW} (link {link}, "
                f"system {src_system}, component {src_component})"
            )
            return False
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        stats.accepted += 1
        return True

    def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's ``MAVLink.check_signature``, verifying first."""
        ok = self.verify(msgbuf, src_system, src_component)
        self._failed_check = not ok
        return ok

    def reject_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's ``allow_unsigned_callback``: no unsigned frame is accepted."""
        if self._failed_check:  # a signed frame that check_signature has counted already
            self._failed_check = False
        else:
            self.stats.dropped_unsigned += 1
            self.stats.last_drop = f"unsigned message id {msg_id}"
        return False

    def decode(self, msgbuf: bytearray) -> Any:
        """pymavlink's ``MAVLink.decode``, with the signing rules applied to frames of
        message ids outside the dialect too (``MAVError`` for a dropped one)."""
        mavlink = self._mavlink
        msg = self._stock_decode(msgbuf)
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_UNKNOWN:
            signed = (
                msgbuf[0] == _MAGIC_V2
                and msgbuf[2] & _IFLAG_SIGNED
                and len(msgbuf) > _SIGNATURE_BLOCK_BYTES
            )
            if not signed:
                self.stats.dropped_unsigned += 1
                self.stats.last_drop = "unsigned message of an unknown id"
                raise mavlink.MAVError(DROPPED_REASON)
            if not self.verify(msgbuf, msgbuf[5], msgbuf[6]):
                raise mavlink.MAVError(DROPPED_REASON)
        return msg


def _clocked_send(
    stock_send: Callable[..., None], signing: Any, clock: Callable[[], float]
) -> Callable[..., None]:
    """``stock_send`` (pymavlink's ``MAVLink.send``) moving the signing timestamp up to
    ``clock()`` [Unix s] first."""

    def send(mavmsg: Any, force_mavlink1: bool = False) -> None:
        signing.timestamp = max(signing.timestamp, signing_timestamp(clock()))
        stock_send(mavmsg, force_mavlink1=force_mavlink1)

    return send


def _checked_key(key: bytes) -> bytes:
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
        size = f"{len(key)} bytes" if isinstance(key, bytes | bytearray) else type(key).__name__
        raise ValueError(f"a MAVLink signing key is {KEY_BYTES} bytes, got {size}")
    return bytes(key)
