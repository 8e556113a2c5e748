"""Robustness of the vehicle's input port (issue 9 item 6): random bytes, truncated frames,
wrong CRCs, unknown message ids, fuzzed values and floods never stop an episode nor change
its trajectory; they are counted; telemetry and answers to valid requests go on; the work
and bytes of one poll are bounded (checked by counts, never by timing)."""

from __future__ import annotations

import math
import random
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from gcs import Gcs  # noqa: E402

from fdm_explorer.config import load_scenario  # noqa: E402
from fdm_explorer.evaluation.runner import resolve, run_episodes  # noqa: E402
from fdm_explorer.ground.live import LiveStream, Pacer  # noqa: E402
from fdm_explorer.ground.mavlink import dialect  # noqa: E402
from fdm_explorer.ground.mavlink import link as link_mod  # noqa: E402
from fdm_explorer.ground.mavlink.vehicle import PARAM_LIST_EVERY_S, Vehicle  # noqa: E402
from fdm_explorer.policies.baselines import make_baseline  # noqa: E402

MOD = dialect()
#: Frames are packed as the ground station 255:190 would (its own sequence numbers).
PACKER = MOD.MAVLink(None, srcSystem=255, srcComponent=190)
#: A message id the common dialect does not have.
UNKNOWN_ID = 0xABCDE
assert UNKNOWN_ID not in MOD.mavlink_map


def frame(msg) -> bytes:
    return bytes(msg.pack(PACKER))


def read_req(index: int) -> bytes:
    return frame(MOD.MAVLink_param_request_read_message(1, 1, b"", index))


def wrong_crc(buf: bytes) -> bytes:
    b = bytearray(buf)
    b[-1] ^= 0x5A  # MAVLink 2, unsigned: the last two bytes are the CRC
    return bytes(b)


def unknown_id(buf: bytes) -> bytes:
    b = bytearray(buf)
    b[7:10] = UNKNOWN_ID.to_bytes(3, "little")  # the CRC is now a made-up one for that id
    return bytes(b)


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("explorer").replace(episode={"duration_s": 12.0})
    return resolve("kinematic", scenario=sc)


@pytest.fixture
def link(setup):
    sc, prof = setup
    gcs = Gcs()
    v = Vehicle(
        gcs.url,
        sc,
        prof,
        "kinematic",
        speed=math.inf,
        on_log=lambda _: None,
        wall_clock_limit=False,  # every sample on the wire: the stream checked
        idle_input=False,
    )  # only the test's polls read: what each one reads counts
    v.poll()  # the first heartbeat: the ground station learns the vehicle's address
    assert gcs.wait_for("HEARTBEAT", 2.0) is not None and gcs.peer is not None
    yield gcs, v
    v.close()
    gcs.close()


def drain(gcs: Gcs, v: Vehicle) -> None:
    """Poll until the vehicle's input has been empty for a few polls."""
    quiet = 0
    while quiet < 5:
        before = sum(v.received.values()) + v.bad_frames + sum(v.bad_reasons.values())
        v.poll(0.002)
        gcs.pump(0.0)
        quiet = (
            quiet + 1
            if before == sum(v.received.values()) + v.bad_frames + sum(v.bad_reasons.values())
            else 0
        )


def fly(setup, link, abuse=None, *, then_drain: bool = True):
    """One live episode at ``--speed max``; ``abuse(gcs, step)`` sends, from the ground
    station's socket, right before each poll (loopback UDP: there when the poll reads).
    Returns metrics, trajectory and the index of the first message the GCS got after the
    abuse started."""
    sc, prof = setup
    gcs, v = link
    state = {"step": 0, "mark": None}

    def poller(timeout_s: float) -> None:
        gcs.pump(0.0)
        if abuse is not None:
            if state["mark"] is None:
                state["mark"] = len(gcs.msgs)
            abuse(gcs, state["step"])
        state["step"] += 1
        v.poll(timeout_s)
        gcs.pump(0.0)

    stream = LiveStream(sc, [v], speed=math.inf, poller=poller)
    metrics, trajs = run_episodes(
        make_baseline("pursuit", sc, prof, seed=0),
        sc,
        prof,
        "kinematic",
        1,
        0,
        record=1,
        stream=stream,
    )
    if then_drain:
        drain(gcs, v)
    return metrics, trajs[0], state["mark"] or 0


@pytest.fixture(scope="module")
def clean(setup):
    gcs = Gcs()
    sc, prof = setup
    v = Vehicle(
        gcs.url,
        sc,
        prof,
        "kinematic",
        speed=math.inf,
        on_log=lambda _: None,
        wall_clock_limit=False,
    )  # every sample on the wire: the stream checked
    try:
        v.poll()
        gcs.wait_for("HEARTBEAT", 2.0)
        metrics, traj, _ = fly(setup, (gcs, v))
        assert v.bad_frames == 0
        return metrics, traj
    finally:
        v.close()
        gcs.close()


def assert_same_episode(clean, metrics, traj) -> None:
    c_metrics, c_traj = clean
    assert len(traj.time_s) == len(c_traj.time_s) > 10  # it ran to its end
    a, b = traj.arrays(), c_traj.arrays()
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_equal(metrics, c_metrics)


def assert_kept_streaming(gcs: Gcs, mark: int, setup) -> None:
    """Telemetry arrived after the abuse started, up to the episode's last second; no
    handler raised."""
    sc, _ = setup
    after = [m for m in gcs.msgs[mark:] if m.get_type() == "GLOBAL_POSITION_INT"]
    assert after, "no telemetry after the abuse started"
    assert max(m.time_boot_ms for m in after) >= 1000 * (sc.episode.duration_s - 1.0)
    assert not any("not handled" in m.text for m in gcs.of("STATUSTEXT"))  # no handler raised


# ------------------------------------------------------------------ each abuse in an episode


def test_random_bytes(setup, link, clean):
    gcs, v = link
    rng = random.Random(1)
    sent = [0]

    def abuse(g, step):
        for _ in range(4):
            g.send_raw(rng.randbytes(rng.randint(1, 1400)))
            sent[0] += 1

    metrics, traj, mark = fly(setup, link, abuse)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert v.bad_frames >= sent[0] > 100  # every datagram counted (some hold several)
    assert v.bad_frames == sum(
        n for k, n in v.bad_reasons.items() if k != "PARAM_REQUEST_LIST repeated"
    )
    assert len(v.bad_reasons) <= 10, list(v.bad_reasons)  # by kind, not one key a frame


def test_truncated_frames_do_not_eat_the_next_datagram(setup, link, clean):
    gcs, v = link
    n = len(v.params)
    rng = random.Random(2)
    asked = []

    def abuse(g, step):
        cut = read_req((step + 5) % n)
        g.send_raw(cut[: rng.randint(1, len(cut) - 1)])  # a valid frame cut short
        asked.append(step % n)
        g.send_raw(read_req(step % n))  # then a whole one

    metrics, traj, mark = fly(setup, link, abuse)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert v.bad_reasons["truncated frame"] == len(asked)
    answered = [m.param_index for m in gcs.of("PARAM_VALUE")]
    assert answered == asked  # each whole request answered, none of the cut ones


def test_wrong_crc(setup, link, clean):
    gcs, v = link
    sent = [0]

    def abuse(g, step):
        for k in range(3):
            g.send_raw(wrong_crc(read_req(k)))
            g.send_raw(
                wrong_crc(
                    frame(
                        MOD.MAVLink_command_long_message(
                            1,
                            1,
                            MOD.MAV_CMD_REQUEST_MESSAGE,
                            0,
                            MOD.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                            0,
                            0,
                            0,
                            0,
                            0,
                            0,
                        )
                    )
                )
            )
            sent[0] += 2

    metrics, traj, mark = fly(setup, link, abuse)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert v.bad_frames == sent[0] and sum(v.received.values()) == 0
    assert list(v.bad_reasons) == ["invalid MAVLink CRC in msgID"]  # not one key a CRC
    assert not gcs.of("PARAM_VALUE") and not gcs.of("COMMAND_ACK")


def test_unknown_message_ids(setup, link, clean):
    gcs, v = link
    sent = [0]

    def abuse(g, step):
        g.send_raw(
            unknown_id(read_req(0))
            + unknown_id(frame(MOD.MAVLink_heartbeat_message(MOD.MAV_TYPE_GCS, 8, 0, 0, 4, 3)))
        )
        sent[0] += 2

    metrics, traj, mark = fly(setup, link, abuse)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert v.bad_reasons["unknown message id"] == v.bad_frames == sent[0]
    assert not v.received  # nothing counted as received, no key per made-up id


def test_garbage_among_valid_traffic_valid_requests_answered(setup, link, clean):
    gcs, v = link
    n = len(v.params)
    rng = random.Random(3)
    asked = []

    def abuse(g, step):
        k = step % n
        junk = rng.randbytes(rng.randint(1, 300))
        g.send_raw(junk)
        # a valid frame after garbage in one datagram (garbage without a start byte: one
        # that starts a frame may swallow what follows, MAVLink has no resync within it)
        g.send_raw(junk.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00") + read_req((k + 1) % n))
        asked.append((k + 1) % n)
        g.send_raw(wrong_crc(read_req(k)))
        g.send_raw(read_req(k)[:7])
        g.send_raw(read_req(k))
        asked.append(k)
        g.send_raw(unknown_id(read_req(k)))

    metrics, traj, mark = fly(setup, link, abuse)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert [m.param_index for m in gcs.of("PARAM_VALUE")] == asked
    assert v.received["PARAM_REQUEST_READ"] == len(asked)
    assert v.bad_reasons["truncated frame"] >= len(asked) // 2
    assert v.bad_reasons["unknown message id"] >= len(asked) // 2  # (and some in the junk)


FLOOD = {
    "HEARTBEAT": MOD.MAVLink_heartbeat_message(MOD.MAV_TYPE_GCS, 8, 0, 0, 4, 3),
    "PARAM_REQUEST_LIST": MOD.MAVLink_param_request_list_message(1, 1),
    "COMMAND_LONG": MOD.MAVLink_command_long_message(  # an unsupported command
        1, 1, 31_999, 0, 0, 0, 0, 0, 0, 0, 0
    ),
}


@pytest.mark.parametrize("kind", sorted(FLOOD))
def test_flood_between_steps(setup, link, clean, kind):
    """Before every poll: 100 datagrams of one message and one datagram packed with 4 000
    (what the socket's buffer cannot hold the kernel drops)."""
    gcs, v = link
    one = frame(FLOOD[kind])
    packed = one * (60_000 // len(one))
    sent = [0]

    def abuse(g, step):
        for _ in range(100):
            g.send_raw(one)
        g.send_raw(packed)
        sent[0] += 100 + 60_000 // len(one)

    t0 = time.monotonic()
    metrics, traj, mark = fly(setup, link, abuse)
    elapsed = time.monotonic() - t0
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, mark, setup)
    assert sent[0] > 20_000  # tens of thousands of messages in a 12 s episode
    got = v.received[kind]
    assert 1000 < got + v.bad_reasons["PARAM_REQUEST_LIST repeated"] <= sent[0]
    assert v.bad_frames == 0
    if kind == "PARAM_REQUEST_LIST":  # answered once per sender per PARAM_LIST_EVERY_S
        assert v.sent["PARAM_VALUE"] == got * len(v.params)
        assert 1 <= got <= 1 + math.ceil(elapsed / PARAM_LIST_EVERY_S)
    if kind == "COMMAND_LONG":
        assert v.sent["COMMAND_ACK"] == got  # one ACK each (unsupported), no more


FLOODER = """
import socket, sys
frames = [bytes.fromhex(h) for h in sys.argv[2:]]
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
port = int(sys.argv[1])
print("go", flush=True)
while True:
    for f in frames:
        try:
            sock.sendto(f, ("127.0.0.1", port))
        except OSError:
            pass
"""


def test_flood_from_another_process(setup, link, clean):
    """HEARTBEAT, PARAM_REQUEST_LIST and COMMAND_LONG at full rate from a process of its
    own, before and during the episode (what arrives depends on timing; the episode
    must not)."""
    gcs, v = link
    frames = [frame(m).hex() for m in FLOOD.values()]
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOODER, str(gcs.peer[1]), *frames],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "go"
        time.sleep(0.2)  # the socket's buffer full before the episode starts
        metrics, traj, _ = fly(setup, link, None, then_drain=False)
    finally:
        proc.kill()
        proc.wait()
    drain(gcs, v)
    assert_same_episode(clean, metrics, traj)
    assert_kept_streaming(gcs, 0, setup)
    assert all(v.received[k] > 0 for k in ("HEARTBEAT", "COMMAND_LONG"))
    assert v.received["PARAM_REQUEST_LIST"] >= 1
    assert v.bad_reasons["PARAM_REQUEST_LIST repeated"] > 0


# ------------------------------------------------------------------ values, bounds


def fuzzed(rng: random.Random, msgtype) -> bytes:
    """A valid frame of ``msgtype`` for vehicle 1:1 with random field values (floats from
    random bit patterns: NaN, inf, huge and tiny ones)."""
    fmt = {
        "float": "<f",
        "double": "<d",
        "int8_t": "<b",
        "uint8_t": "<B",
        "int16_t": "<h",
        "uint16_t": "<H",
        "int32_t": "<i",
        "uint32_t": "<I",
        "int64_t": "<q",
        "uint64_t": "<Q",
    }

    def value(ftype):
        size = struct.calcsize(fmt[ftype])
        return struct.unpack(fmt[ftype], rng.randbytes(size))[0]

    args = []
    lengths = dict(zip(msgtype.ordered_fieldnames, msgtype.array_lengths, strict=True))
    for name, ftype in zip(msgtype.fieldnames, msgtype.fieldtypes, strict=True):
        if name in ("target_system", "target_component"):
            args.append(1)
        elif name == "target_network":  # (FTP: this network, so that it is answered)
            args.append(0)
        elif ftype == "char":
            args.append(bytes(rng.randrange(32, 127) for _ in range(rng.randint(0, 16))))
        elif lengths[name]:  # an array field (FILE_TRANSFER_PROTOCOL's payload)
            args.append([value(ftype) for _ in range(lengths[name])])
        else:
            args.append(value(ftype))
    return frame(msgtype(*args))


def test_fuzzed_values_never_raise(link):
    """Valid frames of every message the vehicle handles, with random values (and the
    known troublemakers: NaN and inf as a message id), handed to the vehicle's link as
    datagrams read (:meth:`~fdm_explorer.ground.mavlink.link.Link.feed`): every one is
    handled, whatever a loopback socket's buffer would have dropped."""
    gcs, v = link
    rng = random.Random(4)
    handled = [
        MOD.mavlink_map[i]
        for i in MOD.mavlink_map
        if MOD.mavlink_map[i].msgname in v.handled_messages
    ]
    assert len(handled) >= 8
    got = sum(v.received.values())
    for k in range(600):
        v.link.feed(fuzzed(rng, handled[k % len(handled)]))
        if k % 20 == 0:
            gcs.pump(0.0)  # (its answers: the ground station's buffer drained)
    for p1 in (math.nan, math.inf, -math.inf, 1e30):
        v.link.feed(
            frame(
                MOD.MAVLink_command_long_message(
                    1, 1, MOD.MAV_CMD_REQUEST_MESSAGE, 0, p1, 0, 0, 0, 0, 0, 0
                )
            )
        )
    repeated = v.bad_reasons["PARAM_REQUEST_LIST repeated"]  # (no amplification)
    assert sum(v.received.values()) - got + repeated == 604  # each one read
    assert v.bad_reasons["unhandled COMMAND_LONG"] >= 2  # NaN and inf: counted, not raised
    drain(gcs, v)
    gcs.send_raw(read_req(3))
    drain(gcs, v)
    assert gcs.of("PARAM_VALUE")[-1].param_index == 3


def test_sim_speed_out_of_the_pacers_range_is_refused(link):
    """SIM_SPEED below the slowest pace the pacer takes: refused with a STATUSTEXT, the
    value in force echoed, the pace unchanged, the run never stopped."""
    gcs, v = link
    pacer = Pacer(math.inf)
    v.on_speed = lambda s: setattr(pacer, "speed", s)
    before = v.param("SIM_SPEED")
    gcs.send_raw(
        frame(MOD.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 1e-4, MOD.MAV_PARAM_TYPE_REAL32))
    )
    drain(gcs, v)
    assert v.bad_reasons["unhandled PARAM_SET"] == 0 and math.isinf(pacer.speed)
    assert v.param("SIM_SPEED") == before
    assert gcs.of("PARAM_VALUE")[-1].param_value == pytest.approx(before)
    assert any("SIM_SPEED = 0.0001 refused" in m.text for m in gcs.of("STATUSTEXT"))


@pytest.mark.parametrize(
    "name, value", [("SIM_SPEED", 2e6), ("OFFB_TIMEOUT", 3601.0), ("OFFB_TIMEOUT", 0.01)]
)
def test_param_set_outside_its_range_is_refused(link, name, value):
    """A PARAM_SET beyond a writable parameter's upper or lower bound: refused with a
    STATUSTEXT naming the range, the value in force echoed and kept."""
    gcs, v = link
    before = v.param(name)
    v.link.feed(
        frame(MOD.MAVLink_param_set_message(1, 1, name.encode(), value, MOD.MAV_PARAM_TYPE_REAL32))
    )
    drain(gcs, v)
    assert v.param(name) == before
    echoed = [m for m in gcs.of("PARAM_VALUE") if m.param_id == name]
    assert echoed and echoed[-1].param_value == pytest.approx(before)
    assert any(f"{name} = {value:g} refused: allowed" in m.text for m in gcs.of("STATUSTEXT"))


def test_bytes_per_poll_bounded(link, monkeypatch):
    """One poll reads at most INPUT_BUDGET_BYTES and one datagram more; the rest waits."""
    gcs, v = link
    monkeypatch.setattr(link_mod, "INPUT_BUDGET_S", 60.0)  # only the bytes bound counts
    monkeypatch.setattr(link_mod, "INPUT_BUDGET_BYTES", 1000)
    for k in range(20):
        req = read_req(k % len(v.params))
        gcs.send_raw(req + b"\x00" * (300 - len(req)))  # 300 bytes each
    v.max_poll_bytes = 0
    v.poll()
    assert v.max_poll_bytes == 1200  # 300, 600, 900 < 1000: a fourth, then stop
    assert v.received["PARAM_REQUEST_READ"] == 4
    drain(gcs, v)
    assert v.received["PARAM_REQUEST_READ"] == 20 and v.max_poll_bytes <= 1300


def test_time_budget_is_checked_per_message(link, monkeypatch):
    """With no time budget, one poll handles one message (or reads one datagram): a
    datagram packed with frames is worked off over several polls, in order, none lost;
    its cut tail is dropped."""
    gcs, v = link
    monkeypatch.setattr(link_mod, "INPUT_BUDGET_S", 0.0)
    reqs = [read_req(k) for k in range(10)]
    gcs.send_raw(b"".join(reqs) + reqs[0][:9])
    gcs.send_raw(read_req(11))
    for k in range(10):
        v.poll()
        assert v.received["PARAM_REQUEST_READ"] == k + 1
    v.poll()  # the cut tail ends with its datagram; the next datagram's frame follows
    assert v.bad_reasons["truncated frame"] == 1
    assert v.received["PARAM_REQUEST_READ"] == 11
    gcs.pump(0.5)
    assert [m.param_index for m in gcs.of("PARAM_VALUE")] == list(range(10)) + [11]
    # datagrams holding no whole frame (no message to check the time after): one a poll
    for k in range(5):
        gcs.send_raw(read_req(k)[:-3])
    for k in range(5):
        v.poll()
        assert v.bad_reasons["truncated frame"] == 2 + k


def test_a_datagram_packed_with_list_requests_answers_one_list(link):
    """4 000 PARAM_REQUEST_LIST in one datagram (14 bytes in, 18 PARAM_VALUE out each,
    without the limit): one list answered."""
    gcs, v = link
    req = frame(MOD.MAVLink_param_request_list_message(1, 1))
    n = 60_000 // len(req)
    t0 = time.monotonic()
    gcs.send_raw(req * n)
    while v.received["PARAM_REQUEST_LIST"] + v.bad_reasons["PARAM_REQUEST_LIST repeated"] < n:
        v.poll()
    elapsed = time.monotonic() - t0
    lists = v.sent["PARAM_VALUE"] / len(v.params)
    assert lists == v.received["PARAM_REQUEST_LIST"]
    assert 1 <= lists <= 1 + math.ceil(elapsed / PARAM_LIST_EVERY_S)
    # another ground station (its own system id) still gets its list at once
    other = MOD.MAVLink(None, srcSystem=254, srcComponent=190)
    gcs.send_raw(bytes(MOD.MAVLink_param_request_list_message(1, 1).pack(other)))
    drain(gcs, v)
    assert v.sent["PARAM_VALUE"] == (lists + 1) * len(v.params)
