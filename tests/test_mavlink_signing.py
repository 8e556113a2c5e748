"""MAVLink 2 signing: key files, and the verify-first check between a ground station and
the vehicle (real pymavlink frames)."""

from __future__ import annotations

import hashlib
import os
import stat

import pytest

from fdm_explorer.ground.mavlink.signing import (
    DROPPED_REASON,
    NEW_STREAM_WINDOW,
    SIGNING_EPOCH_UNIX_S,
    enable_signing,
    is_dropped,
    load_signing_key,
    signing_timestamp,
    write_signing_key,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
T0 = 10**12  # a signing timestamp [10 us since 2015], about 2018
GCS_SYSTEM, GCS_COMPONENT = 255, 190


# --- key files -------------------------------------------------------------------------


def test_key_file_round_trip_is_owner_only(tmp_path):
    path = tmp_path / "key"
    key = write_signing_key(path)
    assert len(key) == 32
    assert load_signing_key(path) == key
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert write_signing_key(tmp_path / "k2") != key  # random, not a fixed default
    with pytest.raises(ValueError, match="already exists"):
        write_signing_key(path)


def test_key_file_allows_surrounding_whitespace_and_upper_case(tmp_path):
    path = tmp_path / "key"
    path.write_text("\n  " + KEY.hex().upper() + "  \r\n")
    assert load_signing_key(path) == KEY


@pytest.mark.parametrize(
    "content, problem",
    [
        ("", "is empty"),
        ("  \n", "is empty"),
        ("ab" * 31, "holds 62 hex digits"),
        ("ab" * 33, "holds 66 hex digits"),
        ("correct horse battery staple", "not a hex digit"),
        ("0x" + "ab" * 31, "'x', not a hex digit"),
        ("ab" * 16 + " " + "ab" * 16, "' ', not a hex digit"),
        ("é" * 64, "non-ASCII"),
    ],
)
def test_bad_key_file_is_a_one_line_error(tmp_path, content, problem):
    path = tmp_path / "key"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError, match=problem) as info:
        load_signing_key(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert "exactly 64 hex digits" in message and "no passphrases" in message


def test_missing_or_unreadable_key_file_is_a_one_line_error(tmp_path):
    with pytest.raises(ValueError, match="does not exist.*64 hex digits"):
        load_signing_key(tmp_path / "nope")
    with pytest.raises(ValueError, match="cannot be read"):
        load_signing_key(tmp_path)  # a directory


def test_signing_timestamp_units():
    assert signing_timestamp(SIGNING_EPOCH_UNIX_S) == 0
    assert signing_timestamp(SIGNING_EPOCH_UNIX_S + 1.5) == 150_000  # 10 us units


# --- pymavlink ends of the link ----------------------------------------------------------


@pytest.fixture(scope="module")
def mavlink():
    pytest.importorskip("pymavlink")
    from fdm_explorer.ground.mavlink import dialect

    return dialect()


class _Wire:
    """A file for ``MAVLink(file)``: keeps each frame written."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


def _gcs(mavlink, key=KEY, timestamp=T0, system=GCS_SYSTEM, link_id=0):
    """A ground station with pymavlink's own signing state."""
    mav = mavlink.MAVLink(_Wire(), srcSystem=system, srcComponent=GCS_COMPONENT)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    mav.signing.sign_outgoing = True
    mav.robust_parsing = True
    return mav


def _vehicle(mavlink, **kwargs):
    mav = mavlink.MAVLink(_Wire(), srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    kwargs.setdefault("initial_timestamp", T0)
    kwargs.setdefault("clock", None)
    return mav, enable_signing(mav, KEY, **kwargs)


def _command(mavlink, mav) -> bytes:
    """One COMMAND_LONG frame (arm) as ``mav`` sends it."""
    msg = mav.command_long_encode(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    return msg.pack(mav)


def _received(mav, frame: bytes):
    """The one message ``mav`` parses out of ``frame``."""
    msgs = mav.parse_buffer(frame)
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


def _accepted(mav, frame: bytes) -> bool:
    msg = _received(mav, frame)
    if is_dropped(msg):
        return False
    assert msg.get_type() != "BAD_DATA", msg
    return True


def test_signed_commands_are_accepted(mavlink):
    vehicle, stats = _vehicle(mavlink)
    gcs = _gcs(mavlink)
    for _ in range(3):
        msg = _received(vehicle, _command(mavlink, gcs))
        assert msg.get_type() == "COMMAND_LONG" and msg._signed
        assert msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    setpoint = gcs.set_position_target_global_int_encode(
        0,
        1,
        1,
        mavlink.MAV_FRAME_GLOBAL_INT,
        0,
        473_000_000,
        85_000_000,
        500.0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    ).pack(gcs)
    assert _received(vehicle, setpoint).get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert (stats.accepted, stats.dropped) == (4, 0)


def test_unsigned_frames_are_dropped_and_counted(mavlink):
    vehicle, stats = _vehicle(mavlink)
    plain = mavlink.MAVLink(_Wire(), srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
    msg = _received(vehicle, _command(mavlink, plain))
    assert msg.get_type() == "BAD_DATA" and msg.reason == DROPPED_REASON and is_dropped(msg)
    mavlink1 = plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(
        plain, force_mavlink1=True
    )
    assert not _accepted(vehicle, mavlink1)
    # an unknown message id: pymavlink would hand it over before any signature check
    unknown = bytes([0xFD, 1, 0, 0, 0, GCS_SYSTEM, GCS_COMPONENT, 0x60, 0xEA, 0, 7, 0, 0])
    assert not _accepted(vehicle, unknown)
    assert (stats.dropped_unsigned, stats.dropped, stats.accepted) == (3, 3, 0)
    assert "unsigned" in stats.last_drop


def test_unknown_message_ids_signed_with_the_key_pass(mavlink):
    vehicle, stats = _vehicle(mavlink)
    gcs = _gcs(mavlink)
    frame = bytearray(_command(mavlink, gcs))
    frame[7:10] = (60000).to_bytes(3, "little")  # an id outside the dialect, then re-sign
    frame[-6:] = hashlib.sha256(KEY + bytes(frame[:-6])).digest()[:6]
    assert _received(vehicle, bytes(frame)).get_type() == "UNKNOWN_60000"
    assert stats.accepted == 1
    frame[-1] ^= 0xFF
    assert not _accepted(vehicle, bytes(frame))
    assert stats.dropped_bad_signature == 1


def test_wrong_key_is_dropped_and_counted(mavlink):
    vehicle, stats = _vehicle(mavlink)
    assert not _accepted(vehicle, _command(mavlink, _gcs(mavlink, key=OTHER_KEY)))
    tampered = bytearray(_command(mavlink, _gcs(mavlink)))
    tampered[-1] ^= 0x01
    assert not _accepted(vehicle, bytes(tampered))
    assert (stats.dropped_bad_signature, stats.dropped, stats.accepted) == (2, 2, 0)
    assert "bad signature" in stats.last_drop


def test_replayed_signed_frame_is_dropped(mavlink):
    vehicle, stats = _vehicle(mavlink)
    gcs = _gcs(mavlink)
    first, second = _command(mavlink, gcs), _command(mavlink, gcs)
    assert _accepted(vehicle, first) and _accepted(vehicle, second)
    assert not _accepted(vehicle, first)  # older than the stream's newest
    assert not _accepted(vehicle, second)  # the same timestamp again
    assert (stats.accepted, stats.dropped_replay, stats.dropped) == (2, 2, 2)
    assert "replayed" in stats.last_drop


def test_each_link_id_of_a_system_is_its_own_stream(mavlink):
    """One ground station on two links (link ids 0 and 1, same system and component),
    link 1's clock behind link 0's: each link's frames are checked against its own
    stream's newest timestamp (MAVLink's stream is link id, system, component), so both
    are accepted in any interleaving, and a replay is caught per link."""
    vehicle, stats = _vehicle(mavlink)
    ahead = _gcs(mavlink, timestamp=T0 + 50_000, link_id=0)
    behind = _gcs(mavlink, timestamp=T0 + 100, link_id=1)
    a1, b1 = _command(mavlink, ahead), _command(mavlink, behind)
    assert _accepted(vehicle, a1)
    assert _accepted(vehicle, b1)  # older than link 0's newest: another stream
    a2, b2 = _command(mavlink, ahead), _command(mavlink, behind)
    assert _accepted(vehicle, b2) and _accepted(vehicle, a2)
    assert not _accepted(vehicle, b1)  # link 1's own replay
    assert (stats.accepted, stats.dropped_replay) == (4, 1)
    assert set(vehicle.signing.stream_timestamps) == {
        (0, GCS_SYSTEM, GCS_COMPONENT),
        (1, GCS_SYSTEM, GCS_COMPONENT),
    }


def test_new_stream_at_most_a_minute_behind(mavlink):
    vehicle, stats = _vehicle(mavlink)
    stale = _gcs(mavlink, timestamp=T0 - 2 * NEW_STREAM_WINDOW)
    assert not _accepted(vehicle, _command(mavlink, stale))
    assert stats.dropped_replay == 1 and "over a minute behind" in stats.last_drop
    recent = _gcs(mavlink, timestamp=T0 - NEW_STREAM_WINDOW // 2)  # same ids
    assert _accepted(vehicle, _command(mavlink, recent))
    assert stats.accepted == 1


def test_forged_future_timestamp_locks_no_one_out(mavlink):
    """An attacker copies the ground station's link id, system and component and sends
    one frame stamped far in the future with a hash it cannot compute. pymavlink's stock
    check stores that timestamp before it finds the hash wrong, and rejects every later
    genuine frame as old; the verify-first check does not."""
    future = T0 + 10**9  # about 2.8 hours ahead
    for verify_first in (False, True):
        if verify_first:
            vehicle, stats = _vehicle(mavlink)
        else:  # pymavlink's own signing state and check, as mavutil's setup_signing leaves it
            vehicle = _gcs(mavlink, system=1)
        gcs = _gcs(mavlink)
        attacker = _gcs(mavlink, key=OTHER_KEY, timestamp=future)
        assert _accepted(vehicle, _command(mavlink, gcs))
        assert not _accepted(vehicle, _command(mavlink, attacker))
        assert _accepted(vehicle, _command(mavlink, gcs)) is verify_first
        # nor does it move the link's own timestamp: a new ground station still gets in
        newcomer = _gcs(mavlink, system=254, timestamp=T0 + 10)
        assert _accepted(vehicle, _command(mavlink, newcomer))
    assert (stats.accepted, stats.dropped_bad_signature, stats.dropped) == (3, 1, 1)
    assert vehicle.signing.timestamp < future


def test_a_mavutil_connection_is_signed_through_its_mav(mavlink):
    class Connection:  # what mavutil.mavlink_connection returns, as far as signing goes
        mav = mavlink.MAVLink(_Wire(), srcSystem=1, srcComponent=1)

    stats = enable_signing(Connection(), KEY, initial_timestamp=T0, clock=None)
    assert Connection.mav.signing.secret_key == KEY and Connection.mav.signing.sign_outgoing
    Connection.mav.robust_parsing = True
    assert _accepted(Connection.mav, _command(mavlink, _gcs(mavlink))) and stats.accepted == 1


def test_telemetry_is_signed_on_link_zero(mavlink):
    vehicle, _ = _vehicle(mavlink)
    vehicle.heartbeat_send(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, mavlink.MAV_STATE_ACTIVE
    )
    gcs = _gcs(mavlink, timestamp=T0)
    msg = _received(gcs, vehicle.file.frames[-1])
    assert msg.get_type() == "HEARTBEAT" and msg._signed and msg._link_id == 0
    other = _gcs(mavlink, key=OTHER_KEY)
    assert _received(other, vehicle.file.frames[-1]).get_type() == "BAD_DATA"


def test_outgoing_timestamp_follows_the_clock(mavlink):
    now = [SIGNING_EPOCH_UNIX_S + 100.0]
    vehicle, _ = _vehicle(mavlink, initial_timestamp=None, clock=lambda: now[0])
    assert vehicle.signing.timestamp == signing_timestamp(now[0])
    stamps = []
    for _ in range(2):
        now[0] += 3600.0  # an hour later, a few frames sent
        vehicle.heartbeat_send(0, 0, 0, 0, 0)
        stamps.append(int.from_bytes(vehicle.file.frames[-1][-12:-6], "little"))
    assert stamps == [signing_timestamp(SIGNING_EPOCH_UNIX_S + 100 + 3600 * k) for k in (1, 2)]
    # a ground station started now (wall-clock timestamp) takes it as a fresh stream
    gcs = _gcs(mavlink, timestamp=signing_timestamp(now[0]))
    assert _received(gcs, vehicle.file.frames[-1]).get_type() == "HEARTBEAT"


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        ({"key": b"short"}, "32 bytes, got 5 bytes"),
        ({"key": KEY.hex()}, "32 bytes, got str"),
        ({"link_id": 256}, "link id"),
        ({"initial_timestamp": -1}, "initial_timestamp"),
        ({"initial_timestamp": 2**48}, "initial_timestamp"),
    ],
)
def test_bad_arguments_are_one_line_errors(mavlink, kwargs, problem):
    mav = mavlink.MAVLink(_Wire(), srcSystem=1, srcComponent=1)
    kwargs = {"key": KEY, **kwargs}
    with pytest.raises(ValueError, match=problem):
        enable_signing(mav, kwargs.pop("key"), **kwargs)
    with pytest.raises(ValueError, match="pymavlink MAVLink object"):
        enable_signing(object(), KEY)


def test_without_robust_parsing_a_drop_raises(mavlink):
    vehicle, stats = _vehicle(mavlink)
    vehicle.robust_parsing = False
    plain = mavlink.MAVLink(_Wire(), srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
    with pytest.raises(mavlink.MAVError, match=DROPPED_REASON):
        vehicle.parse_buffer(_command(mavlink, plain))
    assert stats.dropped_unsigned == 1
