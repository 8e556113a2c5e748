"""Observation and reward of the tracking task (SPEC section 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fdm_explorer.config import MapConfig
from fdm_explorer.sim.task import OBS_SIZE, REWARD_MAX, REWARD_MIN, TrackingTask

MAP = MapConfig()
W, H = MAP.width_m, MAP.height_m
TAU = 0.4
V_MAX = 300.0


def task(n: int = 1) -> TrackingTask:
    return TrackingTask(
        MAP, v_max_mps=V_MAX, target_speed_mps=300.0, capture_distance_m=3000.0, tau_s=TAU, n=n
    )


def observe(u_pos, u_vel, t_pos, t_vel):
    obs, rel, dist, reward = task().observe(
        *(np.array([x], dtype=float) for x in (u_pos, u_vel, t_pos, t_vel))
    )
    return obs[0].copy(), rel[0].copy(), float(dist[0]), float(reward[0])


CENTRE = [0.0, 0.0, 4250.0]  # middle of the altitude band: far from every face
EAST = [300.0, 0.0, 0.0]

# in the map and up to 1 km outside it
xy = st.floats(-MAP.half_width_m - 1000, MAP.half_width_m + 1000, allow_nan=False)
hh = st.floats(MAP.h_min_m - 1000, MAP.h_max_m + 1000, allow_nan=False)
vc = st.floats(-450.0, 450.0, allow_nan=False)
pos = st.tuples(xy, xy, hh)
vel = st.tuples(vc, vc, vc)


@given(pos, vel, pos, vel)
def test_reward_and_obs_bounded(u_pos, u_vel, t_pos, t_vel):
    """Reward in [REWARD_MIN, REWARD_MAX] and obs finite inside the box, for positions in
    and slightly outside the map and any velocities."""
    t = task()
    obs, _, dist, reward = t.observe(*(np.array([x]) for x in (u_pos, u_vel, t_pos, t_vel)))
    assert REWARD_MIN <= reward[0] <= REWARD_MAX
    assert obs.shape == (1, OBS_SIZE) and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    assert (obs[0] >= t.obs_low).all() and (obs[0] <= t.obs_high).all()
    assert dist[0] == pytest.approx(math.dist(u_pos, t_pos))


@given(st.floats(0.0, 3000.0))
def test_reward_inside_threshold(d):
    """Inside d_th (and away from the faces) the reward is 1 - d / d_th."""
    _, _, dist, r = observe(CENTRE, EAST, [d, 0.0, CENTRE[2]], EAST)
    assert dist == pytest.approx(d)
    assert r == pytest.approx(1.0 - d / 3000.0)


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.4, 0.4))
def test_reward_outside_threshold(fx, fy, fh):
    """Outside d_th the reward is minus the normalised distance |(dx/W, dy/W, dh/H)|."""
    rel = np.array([fx * 6000.0, fy * 6000.0, fh * 3000.0])
    norm = np.linalg.norm(rel)
    if norm <= 3000.0:  # push it outside the threshold, same direction
        rel = rel / norm * 3500.0 if norm > 1.0 else np.array([3500.0, 0.0, 0.0])
    _, _, _, r = observe(CENTRE, EAST, np.array(CENTRE) + rel, EAST)
    assert r == pytest.approx(-np.linalg.norm(rel / [W, W, H]))
    assert r < 0


def test_reward_at_exactly_the_threshold():
    """At d = d_th the reward is 0 from either side (inside rule: 1 - 1; the outside rule
    would give -|(3 km / 15 km, 0, 0)| = -0.2): the threshold itself counts as inside."""
    _, _, dist, r = observe(CENTRE, EAST, [3000.0, 0.0, CENTRE[2]], EAST)
    assert dist == 3000.0 and r == 0.0
    assert observe(CENTRE, EAST, [3000.001, 0.0, CENTRE[2]], EAST)[3] < -0.19


def test_reward_grows_as_ucav_closes():
    rs = [observe(CENTRE, EAST, [d, 0.0, CENTRE[2]], EAST)[3] for d in (5000, 3001, 2000, 10, 0)]
    assert rs == sorted(rs) and rs[-1] == 1.0


def test_observation_components():
    """Each component is the documented scaled quantity."""
    u_pos, u_vel = [1500.0, -3000.0, 2000.0], [100.0, -200.0, 30.0]
    t_pos, t_vel = [4500.0, 0.0, 5000.0], [-300.0, 0.0, 0.0]
    obs, rel, _, _ = observe(u_pos, u_vel, t_pos, t_vel)
    expected = [
        3000 / W,
        3000 / W,
        3000 / H,
        -400 / V_MAX,
        200 / V_MAX,
        -30 / V_MAX,
        1500 / W + 0.5,
        -3000 / W + 0.5,
        (2000 - 500) / H,
        100 / V_MAX,
        -200 / V_MAX,
        30 / V_MAX,
    ]
    np.testing.assert_allclose(obs, expected, rtol=1e-6)
    np.testing.assert_allclose(rel, [3000.0, 3000.0, 3000.0])


def test_same_point_no_nan():
    """UCAV and target at the same point: d = 0, reward 1, finite observation."""
    obs, rel, d, r = observe(CENTRE, EAST, CENTRE, EAST)
    assert d == 0.0 and r == 1.0
    assert np.isfinite(obs).all()
    np.testing.assert_array_equal(obs[:6], 0.0)


FACE_POINTS = {  # a point on each face, mid-way along the others
    "x+": [MAP.half_width_m, 0.0, 4250.0],
    "x-": [-MAP.half_width_m, 0.0, 4250.0],
    "y+": [0.0, MAP.half_width_m, 4250.0],
    "y-": [0.0, -MAP.half_width_m, 4250.0],
    "floor": [0.0, 0.0, MAP.h_min_m],
    "ceiling": [0.0, 0.0, MAP.h_max_m],
}
INWARD = {
    "x+": [-1, 0, 0],
    "x-": [1, 0, 0],
    "y+": [0, -1, 0],
    "y-": [0, 1, 0],
    "floor": [0, 0, 1],
    "ceiling": [0, 0, -1],
}


def reward_at(u_pos) -> float:
    """Reward of a UCAV at ``u_pos`` with the target on it (distance reward exactly 1), so
    the reward minus 1 is the boundary term the kernel applied."""
    return observe(u_pos, EAST, u_pos, EAST)[3]


@pytest.mark.parametrize("face", FACE_POINTS)
def test_boundary_term_ramps_over_one_cycle_before_each_face(face):
    """In the reward itself (the kernel), each of the six faces costs 0 a cycle of travel
    from it, -1 on it and beyond it, linear between."""
    ramp = V_MAX * TAU
    on = np.array(FACE_POINTS[face])
    inward = np.array(INWARD[face], dtype=float)
    for depth, cost in (
        (2 * ramp, 0.0),
        (ramp, 0.0),
        (ramp / 2, -0.5),
        (ramp / 4, -0.75),
        (0.0, -1.0),
        (-100.0, -1.0),
    ):
        p = on + depth * inward
        assert reward_at(p) - 1.0 == pytest.approx(cost, abs=1e-12), (face, depth)
        assert task().boundary_term(p[None, :])[0] == pytest.approx(cost, abs=1e-12)


@pytest.mark.parametrize(
    "faces",
    [
        ("x+", "y+"),
        ("x-", "y-"),
        ("x+", "ceiling"),
        ("y-", "floor"),
        ("x+", "y-", "ceiling"),
        ("x-", "y+", "floor"),
    ],
)
def test_boundary_term_sums_over_faces_in_a_corner(faces):
    """A corner costs every face it touches (authors' code), not only the nearest one:
    -1 per face on it, and the ramps add up near it."""
    p = np.array([0.0, 0.0, 4250.0])
    for f in faces:
        axis = int(np.flatnonzero(INWARD[f])[0])
        p[axis] = FACE_POINTS[f][axis]
    assert reward_at(p) - 1.0 == pytest.approx(-len(faces))
    ramp = V_MAX * TAU
    near = p + sum(0.5 * ramp * np.array(INWARD[f], dtype=float) for f in faces)
    assert reward_at(near) - 1.0 == pytest.approx(-0.5 * len(faces))
    t = task()
    assert t.boundary_term(np.array([p, near])) == pytest.approx([-len(faces), -0.5 * len(faces)])
    assert reward_at(p) >= REWARD_MIN


def test_on_face_flag():
    """``on_face`` marks a UCAV on or beyond a face, not one a metre inside."""
    t = task(3)
    pos = np.array(
        [
            FACE_POINTS["ceiling"],
            [0.0, 0.0, MAP.h_max_m - 1.0],
            [MAP.half_width_m + 5.0, 0.0, 4250.0],
        ]
    )
    vel = np.tile(EAST, (3, 1))
    t.observe(pos, vel, pos, vel)
    assert t.on_face.tolist() == [True, False, True]


def test_reward_includes_boundary_term():
    """At a face the reward is the distance reward minus 1 (the kernel uses the same rule)."""
    hw = MAP.half_width_m
    u = [hw, 0.0, 4250.0]
    _, _, _, r = observe(u, EAST, [hw - 1500.0, 0.0, 4250.0], EAST)
    assert r == pytest.approx((1 - 1500 / 3000) - 1.0)
    t = task()
    ramp_pos = np.array([[hw - 30.0, 0.0, 4250.0]])
    _, _, _, r2 = t.observe(ramp_pos, np.array([EAST]), ramp_pos, np.array([EAST]))
    assert r2[0] == pytest.approx(1.0 + t.boundary_term(ramp_pos)[0])


def test_obs_box_matches_target_speed():
    """Relative velocity bound is 1 + target speed / v_max; the rest is [-1, 1] / [0, 1]."""
    t = TrackingTask(
        MAP, v_max_mps=300.0, target_speed_mps=150.0, capture_distance_m=3000.0, tau_s=TAU, n=1
    )
    np.testing.assert_allclose(t.obs_high[3:6], 1.5)
    np.testing.assert_allclose(t.obs_low[6:9], 0.0)
    assert (t.obs_high[[0, 1, 2, 6, 7, 8, 9, 10, 11]] == 1.0).all()


def test_reward_range_constants():
    """The worst reward: the largest distance penalty in a corner of three faces."""
    assert REWARD_MAX == 1.0 and REWARD_MIN == pytest.approx(-math.sqrt(3) - 3.0)
    corner = [MAP.half_width_m, MAP.half_width_m, MAP.h_max_m]
    far = [-MAP.half_width_m, -MAP.half_width_m, MAP.h_min_m]
    assert observe(corner, EAST, far, EAST)[3] == pytest.approx(REWARD_MIN)
