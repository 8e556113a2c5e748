"""Slowdown of a live episode under abuse of the MAVLink vehicle's input port.

Flies the same episode (level 3, kinematic, pursuit, seed 0, ``--speed max``, the vehicle
streaming to a UDP socket nobody reads) clean and while a sender process of its own sends,
at full rate, to the vehicle's input port one of:

- ``random``: random datagrams (1-1400 bytes);
- ``truncated``: valid frames (PARAM_REQUEST_READ, COMMAND_LONG) cut short;
- ``bad-crc``: valid frames with a wrong CRC;
- ``unknown-id``: valid MAVLink 2 frames of a message id not in the common dialect;
- ``heartbeat``, ``param-list``, ``command``: valid HEARTBEAT, PARAM_REQUEST_LIST,
  COMMAND_LONG (an unsupported command), one per datagram;
- ``packed-heartbeat``, ``packed-param-list``: 60 kB datagrams packed with those frames;
- ``elsewhere`` (the control): the ``heartbeat`` sender aimed at another socket nobody
  reads, so the vehicle gets nothing: what the sender's CPU and the kernel's cost the
  episode on this machine, not the vehicle's work.

Prints per case the wall time of the episode and its ratio to the clean one (measured in
the same run, before and after the others; their mean is the reference), the polls, the
messages handled, the time spent in polls (wall clock, and the CPU time of the polls:
the vehicle's own work, without the waits of a busy machine), the median and longest
poll (wall clock; the budget is wall clock too), the most bytes
read in one poll, whether the episode's metrics equal the clean one's, and the stated
bound: at ``--speed max`` the input is polled once per agent step, each poll working at
most ``INPUT_BUDGET_S`` plus one message (the budget is checked after each message) and
reading at most ``INPUT_BUDGET_BYTES`` plus one datagram, so the abuse adds at most about
``polls x INPUT_BUDGET_S`` to an episode, whatever arrives. The sender shares the
machine's cores with the episode: on a machine with few cores part of the slowdown is
the sender's CPU, not the vehicle's work.

Usage::

    python scripts/benchmarks/bench_mavlink_input.py [--duration 400] [--cases random,heartbeat,...]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import random
import socket
import time

from fdm_explorer.config import load_scenario
from fdm_explorer.evaluation.runner import resolve, run_episodes
from fdm_explorer.ground.live import LiveStream
from fdm_explorer.ground.mavlink import dialect
from fdm_explorer.ground.mavlink import link as link_mod
from fdm_explorer.ground.mavlink.vehicle import Vehicle
from fdm_explorer.policies.baselines import make_baseline

CASES = (
    "elsewhere",
    "random",
    "truncated",
    "bad-crc",
    "unknown-id",
    "heartbeat",
    "param-list",
    "command",
    "packed-heartbeat",
    "packed-param-list",
)
UNKNOWN_ID = 0xABCDE
PACKED_BYTES = 60_000


def _datagrams(case: str, rng: random.Random) -> list[bytes]:
    """A pool of datagrams of ``case`` (sent round and round)."""
    mod = dialect()
    mav = mod.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mod.MAVLink_heartbeat_message(
        mod.MAV_TYPE_GCS, mod.MAV_AUTOPILOT_INVALID, 0, 0, mod.MAV_STATE_ACTIVE, 3
    )
    plist = mod.MAVLink_param_request_list_message(1, 1)
    cmd = mod.MAVLink_command_long_message(1, 1, 31_999, 0, 0, 0, 0, 0, 0, 0, 0)
    read = mod.MAVLink_param_request_read_message(1, 1, b"", 0)
    out = []
    for k in range(500):
        if case == "random":
            out.append(rng.randbytes(rng.randint(1, 1400)))
            continue
        msg = {
            "heartbeat": hb,
            "elsewhere": hb,
            "packed-heartbeat": hb,
            "param-list": plist,
            "packed-param-list": plist,
            "command": cmd,
        }.get(case, read if k % 2 else cmd)
        buf = bytearray(msg.pack(mav))
        if case == "truncated":
            buf = buf[: rng.randint(1, len(buf) - 1)]
        elif case == "bad-crc":
            buf[-1] ^= 0x5A
        elif case == "unknown-id":
            buf[7:10] = UNKNOWN_ID.to_bytes(3, "little")
        elif case.startswith("packed-"):
            buf = buf * (PACKED_BYTES // len(buf))
        out.append(bytes(buf))
    return out


def _send(case: str, port: int, sent, ready) -> None:
    """The sender process: ``case`` to 127.0.0.1:``port`` as fast as it goes."""
    pool = _datagrams(case, random.Random(0))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ready.set()
    n = 0
    while True:
        for buf in pool:
            try:
                sock.sendto(buf, ("127.0.0.1", port))
            except OSError:
                pass
        n += len(pool)
        sent.value = n


def _episode(case: str | None, sc, prof) -> dict:
    """One episode with the vehicle (and a sender for ``case``): its figures."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # telemetry goes here, unread
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    v = Vehicle(
        f"udpout:127.0.0.1:{sink.getsockname()[1]}",
        sc,
        prof,
        "kinematic",
        speed=math.inf,
        on_log=lambda _: None,
    )
    v.poll()  # its first heartbeat: where its input port is
    _, addr = sink.recvfrom(65536)
    polls: list[float] = []
    cpu = [0.0]

    def poller(timeout_s: float) -> None:
        t, c = time.perf_counter(), time.thread_time()
        v.poll(timeout_s)
        polls.append(time.perf_counter() - t)
        cpu[0] += time.thread_time() - c

    proc, sent = None, mp.Value("q", 0)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the control's target
    other.bind(("127.0.0.1", 0))
    if case is not None:
        ready = mp.Event()
        port = other.getsockname()[1] if case == "elsewhere" else addr[1]
        proc = mp.Process(target=_send, args=(case, port, sent, ready), daemon=True)
        proc.start()
        ready.wait(30.0)
        time.sleep(0.2)  # the input socket full before the episode starts
    try:
        stream = LiveStream(sc, [v], speed=math.inf, poller=poller)
        t0 = time.perf_counter()
        metrics, _ = run_episodes(
            make_baseline("pursuit", sc, prof, seed=0), sc, prof, "kinematic", 1, 0, stream=stream
        )
        wall = time.perf_counter() - t0
    finally:
        if proc is not None:
            proc.kill()
            proc.join()
        v.close()
        sink.close()
        other.close()
    handled = sum(v.received.values()) + v.bad_frames + v.bad_reasons["PARAM_REQUEST_LIST repeated"]
    return {
        "wall": wall,
        "polls": len(polls),
        "max_poll": max(polls),
        "median_poll": sorted(polls)[len(polls) // 2],
        "poll_s": sum(polls),
        "poll_cpu_s": cpu[0],
        "handled": handled,
        "bad": v.bad_frames,
        "max_bytes": getattr(v, "max_poll_bytes", 0),
        "sent": sent.value,
        "metrics": metrics[0],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=400.0, help="episode length [s]")
    p.add_argument(
        "--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}"
    )
    a = p.parse_args()
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad:
        p.error(f"--cases {','.join(bad)}: not one of {', '.join(CASES)}")
    sc, prof = resolve(
        "kinematic",
        level=3,
        scenario=load_scenario("explorer").replace(episode={"duration_s": a.duration}),
    )
    print(
        f"cores: {os.cpu_count()}; episode: level 3 kinematic pursuit, "
        f"{a.duration:g} s simulated, --speed max; INPUT_BUDGET_S = "
        f"{link_mod.INPUT_BUDGET_S * 1e3:g} ms, INPUT_BUDGET_BYTES = "
        f"{link_mod.INPUT_BUDGET_BYTES}"
    )
    _episode(None, sc, prof)  # warm-up (numba, imports)
    first = _episode(None, sc, prof)
    rows = [(c, _episode(c, sc, prof)) for c in cases]
    last = _episode(None, sc, prof)
    ref = (first["wall"] + last["wall"]) / 2
    bound = first["polls"] * link_mod.INPUT_BUDGET_S
    print(
        f"clean: {first['wall']:.2f} s and {last['wall']:.2f} s (reference {ref:.2f} s), "
        f"{first['polls']} polls; stated bound on the extra: polls x INPUT_BUDGET_S = "
        f"{bound:.2f} s (ratio <= {(ref + bound) / ref:.2f}x, plus one message a poll)"
    )
    print(
        f"{'case':<18} {'wall s':>7} {'ratio':>6} {'extra s':>8} {'in polls s':>10} "
        f"{'cpu s':>6} {'median ms':>9} {'max poll ms':>11} {'max poll B':>10} {'handled':>8} "
        f"{'bad':>7} {'sent':>9} {'same':>5}"
    )
    for case, r in [("clean", first)] + rows:
        same = repr(r["metrics"]) == repr(first["metrics"])  # (NaN-safe)
        print(
            f"{case:<18} {r['wall']:7.2f} {r['wall'] / ref:6.2f} {r['wall'] - ref:8.2f} "
            f"{r['poll_s']:10.2f} {r['poll_cpu_s']:6.2f} {r['median_poll'] * 1e3:9.2f} "
            f"{r['max_poll'] * 1e3:11.1f} {r['max_bytes']:10d} {r['handled']:8d} "
            f"{r['bad']:7d} {r['sent']:9d} {str(same):>5}"
        )


if __name__ == "__main__":
    main()
