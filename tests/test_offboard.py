"""Offboard input: SET_POSITION_TARGET_LOCAL_NED acceleration setpoints flown through the
shared command layer (limits, rejections, timeout), and ``scripts/examples/offboard_pursuit.py``
flying a live ``fdm-explorer demo --offboard`` from outside.

The in-process tests run the vehicle at ``--speed max``: the input is then polled once
at the episode start and once after every agent step, and a datagram sent on the loopback
is in the vehicle's socket when ``sendto`` returns, so a setpoint sent while the policy
of step k acts is flown from step k + 1 on, deterministically."""

from __future__ import annotations

import importlib.util
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fdm_explorer.config import load_scenario
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.core.geometry import map_to_geodetic
from fdm_explorer.evaluation.runner import initial_states, resolve, run_episodes
from fdm_explorer.ground.mavlink.offboard import Setpoint, outer_loop
from fdm_explorer.ground.tools import GroundTools

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gcs import Gcs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "examples" / "offboard_pursuit.py"
SEED = 3
TAU_S = 0.4  # level 3
#: type_mask ignoring position, velocity, yaw and yaw rate: acceleration used.
ACCEL_ONLY = 0b110000111111
#: The acceleration fields' ignore bits; MAVSDK's set_velocity_ned and set_position_ned
#: masks (yaw used, yaw rate ignored).
ACCEL_BITS = 0b000111000000
VELOCITY_ONLY = 0b100111000111
POSITION_ONLY = 0b100111111000


def _script() -> Any:
    spec = importlib.util.spec_from_file_location("offboard_pursuit", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def short(duration_s: float = 8.0) -> Any:
    sc = load_scenario("explorer").replace(episode={"duration_s": duration_s})
    return resolve(scenario=sc)


#: What the ground station sends while step k is chosen: ``plan(k, gcs)`` (k = -1: before
#: the episode starts).
Plan = Callable[[int, Gcs], list[Any]]


class Scripted:
    """The offboard policy, with the ground station sending ``plan(k)``'s messages while
    step k is chosen (read by the vehicle after step k, flown from step k + 1)."""

    name = "offboard"
    obs_size = None

    def __init__(self, inner: Any, gcs: Gcs, plan: Plan) -> None:
        self.inner, self.gcs, self.plan, self.k = inner, gcs, plan, 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        for msg in self.plan(self.k, self.gcs):
            self.gcs.send(msg)
        self.k += 1
        return self.inner.act(obs)


def setpoint(
    gcs: Gcs,
    accel_ned: tuple[float, float, float],
    mask: int = ACCEL_ONLY,
    frame: int | None = None,
) -> Any:
    m = gcs.mod
    return m.MAVLink_set_position_target_local_ned_message(
        0,
        1,
        1,
        m.MAV_FRAME_LOCAL_NED if frame is None else frame,
        mask,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        *accel_ned,
        0.0,
        0.0,
    )


def fly(plan: Plan, *, duration_s: float = 8.0, timeout_s: float | None = None) -> tuple[Any, Gcs]:
    """One offboard episode at speed max, the ground station sending ``plan``. The
    recorded trajectory and the ground station (every message it received).

    OFFB_TIMEOUT is wall-clock time; at speed max an episode lasts milliseconds, so the
    timeout's clock is set to the simulated time here (steps, not scheduling, decide;
    :func:`test_offboard_timeout_is_wall_clock_time` tests the wall clock)."""
    sc, prof = short(duration_s)
    gcs = Gcs()
    try:
        with GroundTools(
            sc,
            prof,
            "kinematic",
            mavlink=gcs.url,
            offboard=True,
            speed="max",
            offboard_timeout_s=timeout_s,
            on_log=lambda text: None,
        ) as ground:
            vehicle = ground.vehicle
            vehicle.offboard_control.clock = lambda: vehicle.boot_s  # (see above)
            vehicle.poll()  # its heartbeat: the ground station learns its address
            assert gcs.wait_for("HEARTBEAT", 2.0) is not None
            for msg in plan(-1, gcs):
                gcs.send(msg)
            policy = Scripted(ground.policy(), gcs, plan)
            _, trajs = run_episodes(
                policy, sc, prof, "kinematic", 1, SEED, record=1, stream=ground.stream
            )
        gcs.pump(0.2)
    except BaseException:
        gcs.close()
        raise
    gcs.close()
    return trajs[0], gcs


def texts(gcs: Gcs) -> list[str]:
    """The STATUSTEXTs received, MAVLink 2 chunks (same id) joined."""
    out: list[str] = []
    last_id = 0
    for m in gcs.of("STATUSTEXT"):
        if m.id != 0 and m.id == last_id:
            out[-1] += m.text
        else:
            out.append(m.text)
        last_id = m.id
    return out


def enu(ned: np.ndarray) -> np.ndarray:
    """NED -> ENU, written out: east, north, up."""
    return np.array([ned[1], ned[0], -ned[2]])


def constraint_parts(a_enu: np.ndarray, vel_enu: np.ndarray) -> np.ndarray:
    """(lateral, tangential, normal) components of ``a_enu`` in the constraint frame of
    ``vel_enu``: along the velocity, horizontal to its right, and up normal to both."""
    t = vel_enu / np.linalg.norm(vel_enu)
    lat = np.array([t[1], -t[0], 0.0]) / math.hypot(t[0], t[1])
    nor = np.cross(lat, t)
    return np.array([a_enu @ lat, a_enu @ t, a_enu @ nor])


# ------------------------------------------------------------------ flown setpoints


def test_setpoint_within_limits_is_flown_as_sent():
    """A constant NED setpoint (sent from step 1 on) inside the overload box is the
    UCAV's achieved acceleration (ENU) on every step after it arrived, and nothing
    before."""
    sc, prof = short()
    v0 = initial_states(sc, prof, 1, SEED)["ucav_vel"][0]
    # slowing (the UCAV starts at v_max, where a speed-up is rescaled away), turning left
    # and climbing: three distinct components
    v_hat = v0 / np.linalg.norm(v0)
    want_enu = -2.0 * v_hat + 1.5 * np.array([-v_hat[1], v_hat[0], 0.0]) + [0.0, 0.0, 0.7]
    want_ned = (want_enu[1], want_enu[0], -want_enu[2])
    tr, gcs = fly(lambda k, g: [setpoint(g, want_ned)] if k >= 1 else [])
    acc = np.asarray(tr.accel_enu)
    np.testing.assert_allclose(acc[:2], 0.0, atol=1e-9)  # before it came: zero
    np.testing.assert_allclose(acc[2:], np.tile(want_enu, (len(acc) - 2, 1)), atol=1e-6)
    np.testing.assert_allclose(np.asarray(tr.accel_cmd_enu)[2:], acc[2:], atol=1e-6)
    assert len(acc) == 20
    assert any("offboard: following setpoints" in t for t in texts(gcs))


@pytest.mark.parametrize(
    "want_ned", [(150.0, -200.0, -120.0), (3.4e38, -3.4e38, 3.4e38)], ids=["28 g", "float32 max"]
)
def test_setpoint_beyond_limits_is_clipped_by_the_command_layer(want_ned):
    """A setpoint far outside the overload box is flown saturated: lateral and normal
    scaled down together to the box (the turn direction kept), the tangential part clipped
    to its bound, every component within AccelerationCommand's bounds."""
    sc, prof = short()
    want_ned = np.array(want_ned)
    tr, _ = fly(lambda k, g: [setpoint(g, tuple(want_ned))])
    want = enu(want_ned)
    cmd = AccelerationCommand(prof.n_f, prof.n_g)
    vel = np.asarray(tr.vel_before_mps)
    bounds = cmd.bounds(vel)
    saturated = 0
    for a, v, b in zip(np.asarray(tr.accel_cmd_enu), vel, bounds, strict=True):
        got, asked = constraint_parts(a, v), constraint_parts(want, v)
        assert np.all(np.abs(got) <= b * (1 + 1e-9))
        turn, turn_asked = got[[0, 2]], asked[[0, 2]]
        over = np.abs(turn_asked / b[[0, 2]]).max()
        if over > 1.0:  # saturated, in the direction asked for
            saturated += 1
            assert np.abs(turn / b[[0, 2]]).max() == pytest.approx(1.0, abs=1e-9)
            cos = turn @ turn_asked / (np.linalg.norm(turn) * np.linalg.norm(turn_asked))
            assert cos == pytest.approx(1.0, abs=1e-9)
        else:  # the velocity has turned onto the setpoint: its turn part fits
            np.testing.assert_allclose(turn, turn_asked, atol=1e-6)
        assert got[1] == pytest.approx(np.clip(asked[1], -b[1], b[1]), abs=1e-6)
    assert saturated >= 3
    assert np.linalg.norm(np.asarray(tr.accel_cmd_enu), axis=1).max() < 0.5 * np.linalg.norm(
        want_ned
    )


@pytest.mark.parametrize("case", ["ignores afx", "ignores vz", "force", "body frame", "not finite"])
def test_setpoint_that_cannot_be_flown_is_rejected(case):
    """A setpoint using a group in part, asking for a force, in another frame or not
    finite is rejected: a STATUSTEXT names the field, and the UCAV flies a zero command."""

    def plan(k: int, g: Gcs) -> list[Any]:
        if k not in (-1, 4):
            return []
        m = g.mod
        if case == "ignores afx":
            return [setpoint(g, (5.0, 5.0, 5.0), ACCEL_ONLY | m.POSITION_TARGET_TYPEMASK_AX_IGNORE)]
        if case == "ignores vz":  # a velocity setpoint without its vz
            return [
                setpoint(
                    g,
                    (5.0, 5.0, 5.0),
                    VELOCITY_ONLY | ACCEL_BITS | m.POSITION_TARGET_TYPEMASK_VZ_IGNORE,
                )
            ]
        if case == "force":
            return [setpoint(g, (5.0, 5.0, 5.0), ACCEL_ONLY | m.POSITION_TARGET_TYPEMASK_FORCE_SET)]
        if case == "not finite":
            return [setpoint(g, (5.0, math.nan, 5.0))]
        return [setpoint(g, (5.0, 5.0, 5.0), frame=m.MAV_FRAME_BODY_NED)]

    tr, gcs = fly(plan)
    np.testing.assert_allclose(np.asarray(tr.accel_cmd_enu), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(tr.accel_enu), 0.0, atol=1e-12)
    said = [t for t in texts(gcs) if t.startswith("setpoint rejected")]
    assert said, texts(gcs)
    word = {
        "ignores afx": "uses afy, afz but ignores afx",
        "ignores vz": "uses vx, vy but ignores vz",
        "force": "force",
        "body frame": "frame 8 (MAV_FRAME_BODY_NED)",
        "not finite": "afy = nan is not finite",
    }[case]
    assert word in said[0]
    assert any("no setpoint yet: zero acceleration command" in t for t in texts(gcs))


@pytest.mark.parametrize("timeout", [0.6, 1.7])
def test_setpoints_stopping_time_out_to_zero_command(timeout):
    """Setpoints sent while steps 2-5 are chosen (the first read after step 2), then
    none: the command is the setpoint up to OFFB_TIMEOUT seconds after the last one
    arrived and zero after (the value in force, not the default 1 s), said in a
    STATUSTEXT (also after an earlier "no setpoint yet"); simulated time as the timeout's
    clock (see :func:`fly`)."""
    want_ned = (-1.0, 1.5, -0.5)
    tr, gcs = fly(lambda k, g: [setpoint(g, want_ned)] if 2 <= k <= 5 else [], timeout_s=timeout)
    cmd = np.asarray(tr.accel_cmd_enu)
    last_arrival_s = 6 * TAU_S  # read after step 5, at its end
    for k, a in enumerate(cmd):
        start_s = k * TAU_S
        if k < 3 or start_s - last_arrival_s > timeout + 1e-9:
            np.testing.assert_allclose(a, 0.0, atol=1e-12, err_msg=f"step {k}")
        else:
            np.testing.assert_allclose(a, enu(np.array(want_ned)), atol=1e-6, err_msg=f"step {k}")
    # steps 3 to 5 + 1 + floor(timeout / tau): 0.6 s -> 3-7, 1.7 s -> 3-10
    assert np.count_nonzero(np.abs(cmd).sum(axis=1)) == 4 + int(timeout / TAU_S)
    said = texts(gcs)
    assert any(f"no setpoint for {timeout:g} s: zero acceleration command" in t for t in said), said


def test_offboard_timeout_is_wall_clock_time():
    """OFFB_TIMEOUT counts wall-clock seconds: a vehicle whose simulated time runs far
    ahead (--speed max) keeps a setpoint a peer sent within the timeout of wall clock,
    and drops it to zero once that much wall clock passed without one."""
    sc, prof = short()
    gcs = Gcs()
    try:
        with GroundTools(
            sc,
            prof,
            "kinematic",
            mavlink=gcs.url,
            offboard=True,
            speed="max",
            offboard_timeout_s=0.5,
            on_log=lambda text: None,
        ) as ground:
            v = ground.vehicle
            assert v.param("OFFB_TIMEOUT") == 0.5
            v.poll()
            assert gcs.wait_for("HEARTBEAT", 2.0) is not None
            v.in_episode = True
            gcs.send(setpoint(gcs, (0.0, 0.0, -2.0)))
            deadline = time.monotonic() + 10.0
            while v.setpoint_ned is None and time.monotonic() < deadline:
                v.poll(0.05)
            sent_at = time.monotonic()
            v.boot_s += 1000.0  # simulated time far beyond the timeout: still in force
            got = v.offboard_control.current()
            if time.monotonic() - sent_at < 0.5:  # (a loaded machine may take longer)
                assert got is not None and list(got.acc) == [0.0, 0.0, -2.0]
            while time.monotonic() - sent_at <= 0.5:
                time.sleep(0.05)
            assert v.offboard_control.current() is None  # 0.5 s of wall clock: zero
    finally:
        gcs.close()


def test_no_offboard_means_setpoints_are_ignored():
    """Without ``--offboard`` a setpoint changes nothing and is answered with a
    STATUSTEXT (the policy flies)."""
    sc, prof = short(2.0)
    gcs = Gcs()
    try:
        with GroundTools(
            sc, prof, "kinematic", mavlink=gcs.url, speed="max", on_log=lambda text: None
        ) as ground:
            ground.vehicle.poll()
            assert gcs.wait_for("HEARTBEAT", 2.0) is not None
            gcs.send(setpoint(gcs, (1.0, 2.0, 3.0)))
            ground.vehicle.poll()
            assert ground.vehicle.setpoint_ned is None
        assert gcs.wait_for("STATUSTEXT", 1.0, lambda m: "not in offboard mode" in m.text)
    finally:
        gcs.close()


# ------------------------------------------------------------------ the script's pieces


def test_adsb_to_ned_inverts_the_vehicles_map_frame():
    """The script's geodetic -> local NED is the inverse of the vehicle's map frame
    (x east = NED y, y north = NED x, h up = -NED z), far from the origin too."""
    mod = _script()
    origin = load_scenario("explorer").origin
    home = (origin.lat_deg, origin.lon_deg, origin.ground_alt_m)
    for x, y, h in [(0.0, 0.0, 500.0), (7500.0, -7500.0, 8000.0), (-3000.0, 6000.0, 2500.0)]:
        lat, lon, alt = map_to_geodetic(np.array(x), np.array(y), np.array(h), origin)
        ned = mod.adsb_to_ned(float(lat), float(lon), float(alt), home)
        np.testing.assert_allclose(ned, [y, x, -h], atol=0.01)


def test_guidance_laws_turn_toward_the_target():
    """Pure pursuit is perpendicular to the velocity and toward the line of sight; PN on
    a collision course asks for nothing, and for a turn toward a target drifting aside."""
    mod = _script()
    vel = np.array([300.0, 0.0, 0.0])
    a = mod.pursuit_accel(np.array([1000.0, 1000.0, -200.0]), vel, 2.0)
    assert abs(a @ vel) < 1e-6 and a[1] > 0 and a[2] < 0
    assert np.linalg.norm(a) == pytest.approx(300.0 * 2.0 * math.acos(1000 / math.sqrt(2.04e6)))
    # target ahead-right flying so that the bearing stays fixed: no PN command
    rel = np.array([4000.0, 3000.0, 0.0])
    tvel = vel - 0.05 * rel  # closing along the line of sight
    np.testing.assert_allclose(mod.pn_accel(rel, vel, tvel, 4.0), 0.0, atol=1e-9)
    drift = mod.pn_accel(rel, vel, tvel + [0.0, 50.0, 0.0], 4.0)
    assert drift[1] > 0  # the line of sight turns right: so does the UCAV
    behind = mod.pn_accel(np.array([-1000.0, 10.0, 0.0]), vel, np.zeros(3), 4.0)
    assert behind[1] > 0 and abs(behind @ vel) < 1e-6  # outside the cone: pursuit


def test_script_tracks_the_simulated_target_in_process():
    """The script's peer, fed the vehicle's telemetry (both in this process, drained
    while each step is chosen): its target estimate (ADS-B in local NED, extrapolated
    between the 2 Hz reports) is where the simulated target is, its clock is the
    stream's, and the vehicle flies its setpoints (one per LOCAL_POSITION_NED)."""
    mod = _script()
    sc = load_scenario("explorer").replace(  # climbing or diving: vertical speed too
        episode={"duration_s": 8.0, "initial_flight_path_max_deg": 20.0},
        target={"model": "straight"},
    )
    sc, prof = resolve(scenario=sc)
    port = _free_port()
    peer = mod.OffboardPeer(f"udpin:127.0.0.1:{port}", "pursuit", 2.5, 80.0, 255, 190)
    errors, clock_errors = [], []
    try:
        with GroundTools(
            sc,
            prof,
            "kinematic",
            mavlink=f"udpout:127.0.0.1:{port}",
            offboard=True,
            speed="max",
            on_log=lambda text: None,
        ) as ground:
            stream = ground.stream
            offboard = ground.policy()

            class Peer:
                name, obs_size = "offboard", None

                def act(self, obs: np.ndarray) -> np.ndarray:
                    while (msg := peer.conn.recv_match(blocking=False)) is not None:
                        peer._handle(msg)
                    if peer.target is not None:
                        x, y, h = stream.sim.target.pos_m[0]
                        est = peer.target.at(peer.time_s)
                        errors.append(np.linalg.norm(est - [y, x, -h]))
                        clock_errors.append(abs(peer.time_s - stream.boot_s))
                    return offboard.act(obs)

            _, trajs = run_episodes(Peer(), sc, prof, "kinematic", 1, SEED, record=1, stream=stream)
            vehicle = ground.vehicle  # a setpoint sent while the last step was chosen is
            deadline = time.monotonic() + 10.0  # read by no poll of the episode: read on
            while (
                vehicle.received["SET_POSITION_TARGET_LOCAL_NED"] < peer.seen.setpoints
                and time.monotonic() < deadline
            ):  # (a loaded machine's loopback may
                vehicle.poll(0.05)  # deliver it after the step's poll too)
            received = vehicle.received["SET_POSITION_TARGET_LOCAL_NED"]
    finally:
        peer.close()
    assert len(errors) >= 15
    assert max(errors) < 1.0, errors  # m (positions in cm, velocities in cm/s)
    assert max(clock_errors) < 2e-3  # its clock is the stream's [s]
    assert peer.seen.setpoints >= 70 and received == peer.seen.setpoints
    assert np.abs(np.asarray(trajs[0].accel_cmd_enu)[3:]).sum(axis=1).min() > 1.0


@pytest.mark.parametrize(
    "args, words",
    [
        (["--mavlink", "udpin:127.0.0.1"], ["--mavlink", "SCHEME:HOST:PORT"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--gain", "-1"], ["--gain", "> 0"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--gain", "nan"], ["--gain", "> 0"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--thrust", "inf"], ["--thrust", ">= 0"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--episodes", "1.5"], ["--episodes"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--system", "0"], ["--system", "1-255"]),
        (["--mavlink", "udpin:127.0.0.1:14551", "--law", "lead"], ["--law", "pursuit"]),
        ([], ["--mavlink"]),
        (["--mavlink", "udpin:127.0.0.1:PORT", "--wait", "0.3"], ["no vehicle", "0.3 s"]),
    ],
)
def test_script_bad_input_is_one_line(args, words, capsys):
    mod = _script()
    args = [a.replace("PORT", str(_free_port())) for a in args]
    try:
        code = mod.main(args)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("offboard_pursuit: "), lines
    assert all(w in lines[0] for w in words), lines[0]


def test_script_bad_input_through_the_interpreter():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--mavlink", "udpin:nowhere:1"],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith(
        "offboard_pursuit: --mavlink 'udpin:nowhere:1': cannot open it"
    ), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------ the script, live


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _default_sigint() -> None:
    """In the child: Ctrl-C at its default (see tests/test_cli.py)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


LIVE = (
    'name = "offboard-live"\n[episode]\nduration_s = 30.0\n'
    '[target]\nmodel = "straight"\nspeed_mps = 150.0\n'
)


@pytest.mark.slow
def test_script_flies_a_live_demo_closer_than_doing_nothing(tmp_path):
    """``offboard_pursuit.py`` against ``fdm-explorer demo --offboard`` (paced, live):
    its setpoints are flown, the episode ends closer to the target than a zero command
    ends it, and the final distance it reports agrees with the demo's."""
    scen = tmp_path / "live.toml"
    scen.write_text(LIVE)
    port = _free_port()
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    peer = subprocess.Popen(
        [
            sys.executable,
            str(SCRIPT),
            "--mavlink",
            f"udpin:127.0.0.1:{port}",
            "--law",
            "pursuit",
            "--episodes",
            "1",
            "--wait",
            "30",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        preexec_fn=_default_sigint,
    )
    try:
        time.sleep(0.5)
        demo = subprocess.run(
            [
                sys.executable,
                "-m",
                "fdm_explorer.cli",
                "demo",
                "--offboard",
                "--mavlink",
                f"udpout:127.0.0.1:{port}",
                "--speed",
                "10",
                "--episodes",
                "1",
                "--offboard-timeout",
                "5",
                "--scenario",
                str(scen),
                "--figure",
                str(tmp_path / "demo.png"),
                "--seed",
                str(SEED),
            ],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=tmp_path,
            env=env,
            preexec_fn=_default_sigint,
        )
        out, err = peer.communicate(timeout=20)
    finally:
        if peer.poll() is None:
            peer.kill()
            peer.communicate()
    assert demo.returncode == 0, demo.stderr
    assert peer.returncode == 0, err
    # the vehicle read the peer (a run that falls behind its --speed stops polling)
    got = re.search(r"mavlink: sent \d+ messages; received (\d+)", demo.stdout)
    assert got is not None and int(got.group(1)) >= 250, demo.stdout
    final_demo = float(
        next(
            line.split()[-1]
            for line in demo.stdout.splitlines()
            if line.startswith("final distance [m]")
        )
    )
    last = out.strip().splitlines()[-1]
    assert "1 episodes ended" in last, out
    sent = int(last.split("offboard_pursuit: ")[1].split()[0])
    assert sent >= 250, out  # ~ every LOCAL_POSITION_NED of 30 s at 10 Hz
    final_peer = float(last.split("final distance ")[1].split()[0])
    assert final_peer == pytest.approx(final_demo, abs=200.0)  # ADS-B extrapolated 0.1 s
    assert "vehicle: episode 0 end" in out
    # the same episode with a zero command (the straight target flies the same path)
    sc, prof = resolve(scenario=str(scen))
    zero = type("Zero", (), {"name": "zero", "act": lambda self, obs: np.zeros((1, 3))})()
    eps, _ = run_episodes(zero, sc, prof, "kinematic", 1, SEED)
    # (at most half the distance doing nothing leaves: 682 m against 2630 m on this seed)
    assert final_demo < 0.5 * eps[0]["final_distance_m"], (demo.stdout, demo.stderr, out)


def _flown(tr: Any, k: int, sp_ned: dict[str, np.ndarray], prof: Any) -> np.ndarray:
    """The acceleration command [ENU] the outer loop gives step ``k`` of ``tr`` for the
    setpoint groups ``sp_ned``, through the shared command layer (k >= 1: the state
    before the step is the one after step k - 1)."""
    pos = np.asarray(tr.ucav_pos_m)[k - 1]
    vel = np.asarray(tr.vel_before_mps)[k]
    a = outer_loop(Setpoint(**sp_ned), enu(pos), enu(vel), prof.v_min_mps, prof.v_max_mps)
    cmd = AccelerationCommand(prof.n_f, prof.n_g)
    return cmd.to_enu(
        cmd.to_action(enu(a)[None, :], vel[None, :], keep_turn_direction=True), vel[None, :]
    )[0]


@pytest.mark.parametrize("kind", ["velocity", "position", "all"])
def test_velocity_and_position_setpoints_fly_through_the_outer_loop(kind):
    """MAVSDK's set_velocity_ned and set_position_ned masks (and every field at once):
    from the step after the setpoint arrived, the command is the outer loop's acceleration
    of the UCAV's state, clipped by the shared command layer (saturated where the loop
    asks for more), and the flight goes where it was asked (the heading turns onto the
    velocity; the distance to the point falls); the yaw field is said not to be flown."""
    sc, prof = short()
    v0 = initial_states(sc, prof, 1, SEED)["ucav_vel"][0]
    p0 = initial_states(sc, prof, 1, SEED)["ucav_pos"][0]
    side = np.array([-v0[1], v0[0], 0.0]) / np.linalg.norm(v0[:2])  # left of the start
    v_sp = enu(250.0 * side)  # NED: a 90-degree turn left, level
    p_sp = enu(p0 + 6000.0 * side + [0.0, 0.0, 300.0])
    masks = {"velocity": VELOCITY_ONLY, "position": POSITION_ONLY, "all": 0}
    groups = {
        "velocity": {"vel": v_sp},
        "position": {"pos": p_sp},
        "all": {"pos": p_sp, "vel": v_sp, "acc": np.array([0.0, 0.0, -1.0])},
    }[kind]
    groups = {g: v.astype(np.float32).astype(float) for g, v in groups.items()}  # (wire)

    def plan(k: int, g: Gcs) -> list[Any]:  # from step 1 on, as MAVSDK repeats it
        if k < 1:
            return []
        m = g.mod
        x, y, z = groups.get("pos", np.zeros(3))
        vx, vy, vz = groups.get("vel", np.zeros(3))
        ax, ay, az = groups.get("acc", np.zeros(3))
        return [
            m.MAVLink_set_position_target_local_ned_message(
                0,
                1,
                1,
                m.MAV_FRAME_LOCAL_NED,
                masks[kind],
                x,
                y,
                z,
                vx,
                vy,
                vz,
                ax,
                ay,
                az,
                0.0,
                0.0,
            )
        ]

    tr, gcs = fly(plan, duration_s=16.0)
    cmd = np.asarray(tr.accel_cmd_enu)
    np.testing.assert_allclose(cmd[:2], 0.0, atol=1e-12)  # before it came: zero
    for k in range(2, len(cmd)):
        np.testing.assert_allclose(
            cmd[k], _flown(tr, k, groups, prof), atol=1e-6, err_msg=f"step {k}"
        )
    vel = np.asarray(tr.vel_before_mps)
    if kind == "velocity":  # heading onto the demanded velocity
        cos = vel @ side / np.linalg.norm(vel, axis=1)
        assert cos[2] < 0.2 and cos[-1] > 0.99
    else:
        dist = np.linalg.norm(np.asarray(tr.ucav_pos_m) - enu(p_sp), axis=1)
        assert dist[-1] < 0.5 * dist[2]
    said = [t for t in texts(gcs) if "yaw and yaw rate are not flown" in t]
    assert len(said) == 1


def test_mavsdk_script_bad_input_is_one_line(capsys):
    """scripts/examples/offboard_pursuit_mavsdk.py: a bad count or wait, or no vehicle within
    --wait, is one line on stderr (exit 2 or 1), no traceback."""
    pytest.importorskip("mavsdk", reason="MAVSDK cannot be imported here")
    spec = importlib.util.spec_from_file_location(
        "offboard_pursuit_mavsdk", ROOT / "scripts" / "examples" / "offboard_pursuit_mavsdk.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    assert mod.main(["--episodes", "0"]) == 2
    assert mod.main(["--wait", "nan"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["offboard_pursuit_mavsdk: --episodes must be >= 1 and --wait > 0"] * 2
    port = _free_port()
    assert mod.main(["--mavlink", f"udpin://127.0.0.1:{port}", "--wait", "0.5"]) == 1
    err = [
        line
        for line in capsys.readouterr().err.splitlines()
        if line.startswith("offboard_pursuit_mavsdk")
    ]
    assert err == [
        f"offboard_pursuit_mavsdk: ValueError: no vehicle on udpin://127.0.0.1:{port} within 0.5 s"
    ], err


def test_outer_loop_gains_are_the_documented_ones():
    """docs/ground-tools.md: a velocity error of 10 m/s asks 10 m/s^2 along it (K_v = 1 1/s);
    a point 1 km ahead asks 200 m/s toward it (K_p = 0.2 1/s); an acceleration alone is
    flown as sent, and added to the loop's as feed-forward."""
    pos, vel = np.array([0.0, 0.0, -4000.0]), np.array([250.0, 0.0, 0.0])
    a = outer_loop(Setpoint(vel=np.array([250.0, 10.0, 0.0])), pos, vel, 100.0, 400.0)
    np.testing.assert_allclose(a, [0.0, 10.0, 0.0], atol=1e-12)
    a = outer_loop(Setpoint(pos=pos + [0.0, 1000.0, 0.0]), pos, vel, 100.0, 400.0)
    np.testing.assert_allclose(a, [-250.0, 200.0, 0.0], atol=1e-9)
    ff = np.array([1.0, -2.0, 3.0])
    np.testing.assert_array_equal(outer_loop(Setpoint(acc=ff), pos, vel, 100.0, 400.0), ff)
    a = outer_loop(Setpoint(vel=np.array([250.0, 10.0, 0.0]), acc=ff), pos, vel, 100.0, 400.0)
    np.testing.assert_allclose(a, ff + [0.0, 10.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("dist_m, speed_mps", [(10.0, 100.0), (100_000.0, 400.0)])
def test_position_setpoint_speed_is_held_in_the_envelope(dist_m, speed_mps):
    """A point 10 m off is flown at v_min (a fixed wing cannot stop on it), one 100 km off
    at v_max: each as a velocity setpoint of that speed toward it."""
    pos, vel = np.array([100.0, -50.0, -4000.0]), np.array([0.0, 250.0, 0.0])
    north = np.array([1.0, 0.0, 0.0])
    a = outer_loop(Setpoint(pos=pos + dist_m * north), pos, vel, 100.0, 400.0)
    want = outer_loop(Setpoint(vel=speed_mps * north), pos, vel, 100.0, 400.0)
    np.testing.assert_allclose(a, want, atol=1e-9)
