"""Target models behave as documented in ``targets.py``."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.config import MapConfig, TargetConfig
from fdm_explorer.geometry import z_from_h
from fdm_explorer.targets import Target

MAP = MapConfig()
TAU = 0.4


def fly(model: str, pos, vel, steps: int, ucav_pos=(0.0, 0.0, 4000.0), seed: int = 0, **cfg):
    """Fly one target ``steps`` cycles; returns positions and velocities (steps + 1, 3)."""
    tgt = Target(TargetConfig(model=model, **cfg), 1, TAU, MAP)
    rng = np.random.default_rng(seed)
    tgt.reset(np.array([pos], dtype=float), np.array([vel], dtype=float), rng)
    u = np.array([ucav_pos], dtype=float)
    ps, vs = [tgt.pos_m[0].copy()], [tgt.vel_mps[0].copy()]
    for k in range(steps):
        tgt.step(np.array([k * TAU]), u, rng)
        ps.append(tgt.pos_m[0].copy())
        vs.append(tgt.vel_mps[0].copy())
    return np.array(ps), np.array(vs)


def test_straight_keeps_its_velocity():
    """``straight``: constant velocity, position advancing by v tau each cycle."""
    v = np.array([120.0, -160.0, 150.0])  # 250 m/s, the model's speed below
    ps, vs = fly("straight", [-3000.0, 2000.0, 3000.0], v, 50, speed_mps=250.0)
    np.testing.assert_allclose(vs, np.tile(v, (51, 1)), atol=1e-9)
    np.testing.assert_allclose(ps[-1, :2] - ps[0, :2], v[:2] * 50 * TAU, atol=1e-6)


def test_weave_level_constant_speed_turns_both_ways():
    """``weave``: stays level at its speed and turns left and right within one period."""
    period = 40.0
    steps = int(period / TAU)
    ps, vs = fly("weave", [-5000.0, 0.0, 4000.0], [200.0, 0.0, 0.0], steps,
                 weave_period_s=period, speed_mps=200.0)
    assert (np.abs(ps[:, :2]) < MAP.half_width_m).all()  # clear of the walls
    np.testing.assert_allclose(vs[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(vs, axis=1), 200.0, rtol=1e-12)
    turn = np.cross(vs[:-1], vs[1:])[:, 2]  # > 0 left, < 0 right
    assert (turn > 1e-3).any() and (turn < -1e-3).any()
    heading = np.unwrap(np.arctan2(vs[:, 1], vs[:, 0]))
    assert np.ptp(heading) > np.radians(10)  # a real weave, not numerical noise
    # level: the Earth-centred z stays put (h only rises by the curvature drop of the plane)
    z = z_from_h(ps[:, 0], ps[:, 1], ps[:, 2], MAP.earth_radius_m)
    np.testing.assert_allclose(z, z[0], rtol=0, atol=1e-6)


def test_weave_phase_is_random_per_episode():
    """Two seeds give two weave phases (the lateral command differs at t = 0)."""
    a = fly("weave", [0.0, 0.0, 4000.0], [300.0, 0.0, 0.0], 1, seed=1)[1][1]
    b = fly("weave", [0.0, 0.0, 4000.0], [300.0, 0.0, 0.0], 1, seed=2)[1][1]
    assert not np.allclose(a, b)


@pytest.mark.parametrize("heading_deg", [0.0, 45.0, 135.0, -100.0])
def test_evasive_runs_away_at_its_own_speed(heading_deg):
    """``evasive`` increases its distance from a UCAV that does nothing, at evasive speed;
    a ``straight`` target starting the same way does not get as far."""
    ucav = (0.0, 0.0, 4000.0)
    start = [1500.0, 0.0, 4000.0]  # 1.5 km east of the UCAV
    h = np.radians(180.0 - heading_deg)  # heading_deg off the direct line towards the UCAV
    v0 = 200.0 * np.array([np.cos(h), np.sin(h), 0.0])
    ps, vs = fly("evasive", start, v0, 50, ucav_pos=ucav, evasive_speed_mps=200.0)
    np.testing.assert_allclose(np.linalg.norm(vs[1:], axis=1), 200.0, rtol=1e-12)
    dist = np.linalg.norm(ps - np.array(ucav), axis=1)
    assert dist[-1] > dist[0] + 1000.0
    assert (np.diff(dist[25:]) > 0).all()  # once turned away (<= 10 s), it keeps opening
    opening_mps = (dist[-1] - dist[-11]) / (10 * TAU)
    assert opening_mps > 0.95 * 200.0  # running straight away at its own speed
    straight, _ = fly("straight", start, v0, 50, ucav_pos=ucav, speed_mps=200.0)
    assert dist[-1] > np.linalg.norm(straight[-1] - np.array(ucav))


def test_evasive_is_slower_than_paper_ucav(scenario, profile):
    """The shipped evader is slower than the UCAV (or it could not be caught)."""
    tgt = Target(scenario.target.__class__(model="evasive"), 1, TAU, MAP)
    assert tgt.speed_mps == scenario.target.evasive_speed_mps < profile.v_max_mps


def on_a_face(ps: np.ndarray) -> np.ndarray:
    """(steps,) bool: the position is on a map face."""
    return ((np.abs(ps[:, :2]) >= MAP.half_width_m - 1e-9).any(axis=1)
            | (ps[:, 2] <= MAP.h_min_m + 1e-6) | (ps[:, 2] >= MAP.h_max_m - 1e-6))


def test_random_flies_at_its_speed_and_is_seeded():
    """``random``: the paper's target holds its configured speed (300 m/s) while it
    turns at random; a different path per seed, the same path for the same seed."""
    ps1, vs1 = fly("random", [0.0, 0.0, 4000.0], [300.0, 0.0, 0.0], 100, seed=3)
    ps2, _ = fly("random", [0.0, 0.0, 4000.0], [300.0, 0.0, 0.0], 100, seed=3)
    ps3, _ = fly("random", [0.0, 0.0, 4000.0], [300.0, 0.0, 0.0], 100, seed=4)
    free = ~on_a_face(ps1)
    assert free.mean() > 0.5
    np.testing.assert_allclose(np.linalg.norm(vs1[free], axis=1), 300.0, rtol=1e-12)
    np.testing.assert_array_equal(ps1, ps2)
    assert not np.allclose(ps1, ps3)
    accel = np.diff(vs1, axis=0) / TAU
    assert np.std(accel[:, 0]) > 1.0  # it does manoeuvre
    # it turns both ways and climbs and dives: random lateral and normal commands
    turn = np.cross(vs1[:-1], vs1[1:])[:, 2]
    assert (turn > 1.0).any() and (turn < -1.0).any()
    assert (np.diff(vs1[:, 2]) > 1.0).any() and (np.diff(vs1[:, 2]) < -1.0).any()


def test_random_speed_over_long_flights_with_faces():
    """Over 400 s and many targets the speed is the configured one on every step that does
    not meet a face (the paper's target does not drift between 0 and its speed)."""
    tgt = Target(TargetConfig(model="random", speed_mps=250.0), 64, TAU, MAP)
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(-7000, 7000, (64, 2)), rng.uniform(1000, 7500, 64)])
    heading = rng.uniform(-np.pi, np.pi, 64)
    vel = 250.0 * np.column_stack([np.cos(heading), np.sin(heading), np.zeros(64)])
    tgt.reset(pos, vel, rng)
    speeds, faces = [], []
    for k in range(1000):
        tgt.step(np.full(64, k * TAU), np.zeros((64, 3)), rng)
        speeds.append(np.linalg.norm(tgt.vel_mps, axis=1))
        faces.append(on_a_face(tgt.pos_m))
    speeds, faces = np.array(speeds), np.array(faces)
    np.testing.assert_allclose(speeds[~faces], 250.0, rtol=1e-9)
    assert speeds.mean() > 0.97 * 250.0
    assert faces.mean() < 0.2  # it slides along faces and leaves them, it is not stuck


def test_random_actions_are_random_turns():
    """The random model draws lateral and normal fractions uniformly from [-1, 1); no
    tangential command (its speed is held)."""
    tgt = Target(TargetConfig(model="random"), 500, TAU, MAP)
    rng = np.random.default_rng(0)
    a = tgt.action(np.zeros(500), np.zeros((500, 3)), rng).copy()
    turn = a[:, [0, 2]]
    assert turn.min() >= -1.0 and turn.max() < 1.0
    assert turn.min() < -0.95 and turn.max() > 0.95
    assert abs(turn.mean()) < 0.05
    np.testing.assert_array_equal(a[:, 1], 0.0)


@pytest.mark.parametrize("model", ["straight", "weave"])
def test_targets_slide_along_a_wall_not_into_it(model):
    """A target flown into the east wall at 45 deg stays on the map, loses only the
    outward part of its velocity and slides north along the wall."""
    ps, vs = fly(model, [7400.0, 0.0, 4000.0], [212.1, 212.1, 0.0], 6, speed_mps=300.0,
                 weave_amplitude=0.0)
    assert ps[-1, 0] == MAP.half_width_m
    assert vs[-1, 0] == pytest.approx(0.0, abs=1e-9)
    assert ps[-1, 1] > ps[1, 1] + 4 * 0.9 * 300.0 * TAU  # moving along the wall
    assert np.linalg.norm(vs[-1]) == pytest.approx(300.0, rel=1e-9)  # speed restored


@pytest.mark.parametrize("model", ["random", "straight", "weave", "evasive"])
def test_targets_stay_in_map(model):
    """Every model obeys the clip rule: it never leaves the map."""
    ps, _ = fly(model, [7000.0, 7000.0, 7800.0], [212.0, 212.0, 0.0], 60,
                ucav_pos=(0.0, 0.0, 4000.0))
    assert (np.abs(ps[:, :2]) <= MAP.half_width_m).all()
    assert ((ps[:, 2] >= MAP.h_min_m) & (ps[:, 2] <= MAP.h_max_m)).all()
