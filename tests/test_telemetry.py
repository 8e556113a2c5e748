"""Samples between agent steps: positions, geodetic, derived and JSBSim attitude."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdm_explorer.config import G_MPS2, load_scenario
from fdm_explorer.core.geometry import map_to_geodetic
from fdm_explorer.evaluation.runner import resolve
from fdm_explorer.ground.telemetry import EpisodeSampler, derived_attitude, wrap_2pi
from fdm_explorer.policies.baselines import make_baseline
from fdm_explorer.sim.engine import TrackingSim


@pytest.mark.parametrize(
    "vel, acc, want",
    [
        ((0.0, 250.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # north, level
        ((250.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2)),  # east
        ((0.0, -250.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.pi)),  # south
        # heading north, pulling right (east) at 1 g: 45 deg right wing down
        ((0.0, 250.0, 0.0), (G_MPS2, 0.0, 0.0), (math.pi / 4, 0.0, 0.0)),
        # heading east, turning left (north) at sqrt(3) g: 60 deg left wing down
        ((250.0, 0.0, 0.0), (0.0, math.sqrt(3) * G_MPS2, 0.0), (-math.pi / 3, 0.0, math.pi / 2)),
        # climbing at 30 deg, no turn
        ((0.0, 250.0 * math.cos(math.pi / 6), 125.0), (0.0, 0.0, 0.0), (0.0, math.pi / 6, 0.0)),
        # a push-over through -1 g of specific force: inverted
        ((0.0, 250.0, 0.0), (0.0, 0.0, -2.0 * G_MPS2), (math.pi, 0.0, 0.0)),
    ],
)
def test_derived_attitude(vel, acc, want):
    roll, pitch, yaw = derived_attitude(np.array(vel), np.array(acc))
    assert abs(math.remainder(roll - want[0], 2 * math.pi)) < 1e-9
    assert pitch == pytest.approx(want[1], abs=1e-9)
    assert yaw == pytest.approx(want[2], abs=1e-9)


def test_wrap_2pi():
    assert wrap_2pi(-1e-18) == 0.0 or wrap_2pi(-1e-18) < 2 * math.pi
    assert wrap_2pi(-math.pi / 2) == pytest.approx(1.5 * math.pi)
    assert wrap_2pi(5 * math.pi) == pytest.approx(math.pi)


def _fly(dynamics: str, scenario, steps: int):
    sc, prof = resolve(dynamics, scenario=scenario)
    sim = TrackingSim(sc, prof, dynamics, 1)
    obs = sim.reset(np.random.default_rng(3))
    pol = make_baseline("pursuit", sc, prof, seed=0)
    sampler = EpisodeSampler(sc.origin)
    sampler.start(sim, 0)
    for _ in range(steps):
        before = (sim.ucav.pos_m[0].copy(), sim.ucav.vel_mps[0].copy())
        obs = sim.step(pol.act(obs)).obs
        sampler.advance(sim)
    return sc, sim, sampler, before


def test_kinematic_samples_follow_the_constant_acceleration():
    """Inside a cycle the kinematic model moves at constant acceleration (SPEC §4): the
    sample at any time is ``p0 + v0 t + a t^2 / 2`` (to 10 cm: the model integrates over
    the sphere, whose height bends a straight line by ~x^2 / 2R), exactly at the cycle's
    ends, and its latitude/longitude are those of :func:`map_to_geodetic` to well under
    MAVLink's 1e-7 deg."""
    sc, sim, sampler, (p0, v0) = _fly("kinematic", load_scenario("explorer"), 30)
    a = sim.ucav.acc_mps2[0]
    tau = sim.tau_s
    t_end = sampler.time_s
    for frac in (0.0, 0.125, 0.5, 0.875, 1.0):
        t = t_end - tau + frac * tau
        s = sampler.at(t)
        dt = frac * tau
        want = p0 + v0 * dt + 0.5 * a * dt * dt
        if frac in (0.0, 1.0):  # the ends: the simulator's own states
            want = p0 if frac == 0.0 else sim.ucav.pos_m[0]
        assert np.allclose(s.pos_m, want, rtol=0.0, atol=1e-6 if frac in (0, 1) else 0.1)
        if frac in (0.0, 1.0):  # the velocities of both ends (the speed limit may cut v1)
            vel = v0 if frac == 0.0 else sim.ucav.vel_mps[0]
            assert np.allclose(s.vel_ned_mps, (vel[1], vel[0], -vel[2]), atol=1e-9)
        q = s.pos_m
        lat, lon, alt = map_to_geodetic(
            np.array([q[0]]), np.array([q[1]]), np.array([q[2]]), sc.origin
        )
        assert abs(s.lat_deg - lat[0]) < 1e-8 and abs(s.lon_deg - lon[0]) < 1e-8  # ~1 mm
        assert s.alt_m == pytest.approx(alt[0]) and s.height_m == q[2]
        assert s.distance_m == pytest.approx(
            np.linalg.norm(np.array(s.target_pos_m) - np.array(s.pos_m))
        )
    assert sampler.at(t_end + 5.0).time_s == t_end + 5.0  # clamped to the cycle's end
    assert sampler.at(t_end + 5.0).pos_m == pytest.approx(tuple(sim.ucav.pos_m[0]))


def test_jsbsim_samples_use_the_aircraft_attitude():
    pytest.importorskip("jsbsim")
    sc = load_scenario("explorer-f16").replace(episode={"duration_s": 4.0})
    _, sim, sampler, _ = _fly("jsbsim", sc, 6)
    fs = sim.ucav.flight_state(0)
    s = sampler.at(sampler.time_s)
    assert (s.roll_rad, s.pitch_rad) == pytest.approx((fs["roll_rad"], fs["pitch_rad"]))
    assert s.yaw_rad == pytest.approx(wrap_2pi(fs["yaw_rad"]))
    assert s.airspeed_mps == pytest.approx(fs["airspeed_mps"])
    assert 0.0 <= s.throttle <= 1.0
    # the body's pitch is not the flight path: JSBSim flies with an angle of attack
    gamma = math.asin(-s.vel_ned_mps[2] / math.hypot(*s.vel_ned_mps))
    assert abs(s.pitch_rad - gamma) > 1e-3


# ------------------------------------------------------------------ the pace flown


def test_pace_meter_measures_simulated_over_wall_clock_time():
    """10 s simulated per wall second, then 5: each measure spans PACE_WINDOW_S of wall
    clock; the slowest window and the whole run's pace are kept, and the summary calls a
    pace below the requested one by its name."""
    from fdm_explorer.ground.live import PACE_WINDOW_S, PaceMeter

    now = [100.0]
    meter = PaceMeter(lambda: now[0])
    meter.restart(0.0)
    sim, measures = 0.0, []
    for rate in [10.0] * 60 + [5.0] * 60:  # 0.05 s of wall clock each
        now[0] += 0.05
        sim += rate * 0.05
        if (m := meter.mark(sim)) is not None:
            measures.append(m)
    assert measures[0] == pytest.approx(10.0)  # the first once a window has passed
    assert len(measures) == pytest.approx(6.0 / 0.5 - PACE_WINDOW_S / 0.5, abs=1.5)
    assert measures[-1] == pytest.approx(5.0) and meter.slowest == pytest.approx(5.0)
    assert meter.overall() == pytest.approx(7.5)
    line = meter.summary(20.0)
    assert line.startswith("pace: 7.5x real time, below the 20x requested") and "5.0x" in line
    assert PaceMeter(lambda: now[0]).summary(20.0) is None
    meter.restart(sim)  # a new pace requested: measured afresh
    assert meter.pace is None and meter.overall() is None


def test_pacer_reports_a_pace_it_cannot_keep():
    """A run whose every 0.05 s of simulated time costs 5 ms of work cannot fly at 20x:
    the pacer hands each measure (about 10x) and the requested 20 to ``on_pace``; at 5x it
    keeps the pace, and the measure says so."""
    for speed, want in ((20.0, 10.0), (5.0, 5.0)):
        seen = _paced(speed)
        assert seen and all(asked == speed for _, asked in seen)
        assert [p for p, _ in seen] == pytest.approx([want] * len(seen), rel=0.02)


def _paced(speed: float) -> list[tuple[float, float]]:
    """What ``on_pace`` got from a pacer at ``speed`` on a fake wall clock, each 0.05 s
    of simulated time costing 5 ms of work."""
    from fdm_explorer.ground.live import Pacer

    now = [0.0]

    def wait(timeout_s: float) -> None:
        now[0] += timeout_s  # the poller's wait passes the fake wall clock

    pacer = Pacer(speed, wait, clock=lambda: now[0])
    seen: list[tuple[float, float]] = []
    pacer.on_pace = lambda pace, asked: seen.append((pace, asked))
    pacer.restart(0.0)
    for k in range(1, 2000):
        now[0] += 0.005  # the work of one sample
        pacer.wait_until(k * 0.05)
    return seen
