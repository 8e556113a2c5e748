"""The paper's point-mass model: Phi_CA, the speed clamp, load factors and the clip rule."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fdm_explorer.config import G_MPS2, MapConfig
from fdm_explorer.core.command import AccelerationCommand, validate_action
from fdm_explorer.dynamics import make_dynamics
from fdm_explorer.dynamics.base import Status
from fdm_explorer.dynamics.kinematic import KinematicDynamics, ca_transition

MAP = MapConfig()
TAU = st.sampled_from([0.2, 0.4, 0.8, 1.0])
action = arrays(np.float64, 3, elements=st.floats(-1.0, 1.0, allow_nan=False))
unit = st.floats(-1.0, 1.0, allow_nan=False)


def dyn(
    tau: float = 0.4, *, v_max: float = 300.0, v_min: float = 0.0, clip: bool = True, n: int = 1
) -> KinematicDynamics:
    return KinematicDynamics(n, tau, v_max_mps=v_max, v_min_mps=v_min, map_cfg=MAP, clip=clip)


@st.composite
def start_velocity(draw, lo: float, hi: float) -> np.ndarray:
    d = np.array([draw(unit), draw(unit), draw(unit)])
    norm = np.linalg.norm(d)
    d = d / norm if norm > 1e-3 else np.array([1.0, 0.0, 0.0])
    return d * draw(st.floats(lo, hi))


@given(TAU, start_velocity(100.0, 300.0), st.lists(action, min_size=1, max_size=30))
def test_speed_stays_in_band(tau, v0, actions):
    """v_min <= |v| <= v_max after any sequence of overload-limited commands (away from the
    map faces, where ``clip`` removes the outward part of the velocity for a cycle)."""
    d = dyn(tau, v_min=100.0, clip=False)
    d.reset(np.array([[0.0, 0.0, 4000.0]]), v0[None, :])
    cmd = AccelerationCommand(8.0, 8.0)
    for a in actions:
        d.step(cmd.to_enu(validate_action(a, 1), d.vel_mps))
        s = np.linalg.norm(d.vel_mps[0])
        assert 100.0 * (1 - 1e-12) <= s <= 300.0 * (1 + 1e-12)


@st.composite
def near_a_face(draw) -> np.ndarray:
    """A start within 400 m of one of the map's six faces (or two of them, at an edge)."""
    hw = MAP.half_width_m
    p = np.array(
        [
            draw(st.floats(-hw, hw)),
            draw(st.floats(-hw, hw)),
            draw(st.floats(MAP.h_min_m, MAP.h_max_m)),
        ]
    )
    axis = draw(st.integers(0, 2))
    lo, hi = (-hw, hw) if axis < 2 else (MAP.h_min_m, MAP.h_max_m)
    inset = draw(st.floats(0.0, 400.0))
    p[axis] = hi - inset if draw(st.booleans()) else lo + inset
    return p


@given(TAU, near_a_face(), start_velocity(100.0, 300.0), st.lists(action, min_size=1, max_size=30))
def test_speed_stays_in_band_on_the_map_faces(tau, p0, v0, actions):
    """Under ``clip`` too, the velocity rebuilt from the clipped displacement keeps
    v_min <= |v| <= v_max: the bare rebuild (the mean of the old and new velocity moved
    the aircraft onto the face) left a face up to 6 % faster than v_max."""
    d = dyn(tau, v_min=100.0)
    d.reset(p0[None, :], v0[None, :])
    cmd = AccelerationCommand(8.0, 8.0)
    for a in actions:
        d.step(cmd.to_enu(validate_action(a, 1), d.vel_mps))
        s = np.linalg.norm(d.vel_mps[0])
        assert s <= 300.0 * (1 + 1e-12), s
        assert s == 0.0 or s >= 100.0 * (1 - 1e-12), s


def test_face_rebuild_rescaled_onto_v_max():
    """The case the bare rebuild got wrong, by hand: flying north at v_max, 293 m inside the
    north face, turning east at full load over tau = 1 s. The new velocity is about
    (76, 290) m/s; the mean of the old and new one carries the aircraft 295 m north, so it
    is clipped to the face, and its north part rebuilt as 293 m / 1 s: with the east part,
    303 m/s. Kept at v_max, along the same direction."""
    d = dyn(1.0)
    d.reset(np.array([[0.0, MAP.half_width_m - 293.0, 3000.0]]), np.array([[0.0, 300.0, 0.0]]))
    cmd = AccelerationCommand(8.0, 8.0)
    east = cmd.to_action(np.array([[1e3, 0.0, 0.0]]), d.vel_mps, keep_turn_direction=True)
    d.step(cmd.to_enu(east, d.vel_mps))
    assert d.pos_m[0, 1] == pytest.approx(MAP.half_width_m)
    v = d.vel_mps[0]
    assert np.linalg.norm(v) == pytest.approx(300.0, rel=1e-12)
    free = dyn(1.0, clip=False)  # the same step away from the map: the east part flown
    free.reset(np.array([[0.0, MAP.half_width_m - 293.0, 3000.0]]), np.array([[0.0, 300.0, 0.0]]))
    free.step(cmd.to_enu(east, free.vel_mps))
    east_part = free.vel_mps[0, 0]
    assert 60.0 < east_part < 90.0 and np.hypot(east_part, 293.0) > 300.0
    assert v[1] / v[0] == pytest.approx(293.0 / east_part, rel=1e-9)


@given(TAU, start_velocity(120.0, 400.0), st.lists(action, min_size=1, max_size=20))
def test_speed_floor_never_inflates_the_load_factor(tau, v0, actions):
    """With a speed floor the achieved load factors stay inside the overload bounds:
    |nz| <= n_f and |ny| <= sqrt(n_f^2 - 1) (the floor restores speed along the track)."""
    d = dyn(tau, v_min=120.0, v_max=400.0, clip=False)
    d.reset(np.array([[0.0, 0.0, 4000.0]]), v0[None, :])
    cmd = AccelerationCommand(8.0, 8.0)
    for a in actions:
        d.step(cmd.to_enu(validate_action(a, 1), d.vel_mps))
        assert abs(d.nz[0]) <= 8.0 + 1e-9
        assert abs(d.ny[0]) <= np.sqrt(63.0) + 1e-9
        assert np.linalg.norm(d.vel_mps[0]) >= 120.0 * (1 - 1e-12)


@given(start_velocity(0.0, 300.0), arrays(np.float64, 3, elements=st.floats(-1e4, 1e4)))
def test_speed_clamp_rescales_and_keeps_phi_ca(v0, a_cmd):
    """Any command: |v1| <= v_max, and the effective acceleration satisfies v1 = v0 + tau a."""
    d = dyn(0.4)
    d.reset(np.array([[0.0, 0.0, 4000.0]]), v0[None, :])
    d.step(a_cmd[None, :])
    v1 = d.vel_mps[0]
    assert np.linalg.norm(v1) <= 300.0 * (1 + 1e-12)
    np.testing.assert_allclose(v1, v0 + 0.4 * d.acc_mps2[0], atol=1e-9)
    v_free = v0 + 0.4 * a_cmd
    if np.linalg.norm(v_free) > 300.0:  # rescaled along the unclamped velocity
        np.testing.assert_allclose(v1, v_free * 300.0 / np.linalg.norm(v_free), atol=1e-9)


@given(
    TAU,
    st.floats(-5000.0, 5000.0),
    st.floats(-5000.0, 5000.0),
    st.floats(1000.0, 7000.0),
    start_velocity(0.0, 250.0),
    action,
    st.booleans(),
)
def test_phi_ca_exact_for_constant_acceleration(tau, x, y, h, v0, a, clip):
    """Without the speed clamp, [p_ec, v, a] after a step is Phi_CA(tau) @ [p_ec, v, a_cmd]."""
    d = dyn(tau, v_max=1e4, clip=clip)  # v_max far away: the clamp never binds
    d.reset(np.array([[x, y, h]]), v0[None, :])
    a_cmd = AccelerationCommand(8.0, 8.0).to_enu(a[None, :], v0[None, :])
    x0 = np.concatenate([d.p_ec[0], v0, a_cmd[0]])
    d.step(a_cmd)
    x1 = ca_transition(tau) @ x0
    np.testing.assert_allclose(d.p_ec[0], x1[:3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(d.vel_mps[0], x1[3:6], rtol=0, atol=1e-9)
    np.testing.assert_allclose(d.acc_mps2[0], x1[6:], rtol=0, atol=1e-9)
    # and the map-frame height is that of the Earth-centred point
    assert d.pos_m[0, 2] == pytest.approx(np.linalg.norm(d.p_ec[0]) - MAP.earth_radius_m, abs=1e-6)


def test_ca_transition_structure():
    phi = ca_transition(0.5)
    x = np.arange(9.0)
    p, v, a = x[:3], x[3:6], x[6:]
    np.testing.assert_allclose(phi @ x, np.concatenate([p + 0.5 * v + 0.125 * a, v + 0.5 * a, a]))


def test_straight_level_flight_follows_curvature():
    """Zero command for 20 s: constant velocity, nz = 1, ny = 0, and h rises as the tangent
    line leaves the sphere (the Earth-centred model)."""
    d = dyn(0.4)
    d.reset(np.array([[0.0, 0.0, 3000.0]]), np.array([[300.0, 0.0, 0.0]]))
    for _ in range(50):
        d.step(np.zeros((1, 3)))
    np.testing.assert_allclose(d.vel_mps[0], [300.0, 0, 0])
    assert d.pos_m[0, 0] == pytest.approx(6000.0)
    assert d.nz[0] == pytest.approx(1.0) and d.ny[0] == pytest.approx(0.0)
    rise = d.pos_m[0, 2] - 3000.0
    assert rise == pytest.approx(6000.0**2 / (2 * (MAP.earth_radius_m + 3000.0)), rel=1e-3)


def test_load_factors_of_a_turn_and_a_pull():
    """Pure lateral command of k g gives ny = k; a pull of k g (normal) gives nz = 1 + k."""
    d = dyn(0.4, v_max=1e4)
    d.reset(np.array([[0.0, 0.0, 3000.0]]), np.array([[300.0, 0.0, 0.0]]))
    d.step(np.array([[0.0, -3 * G_MPS2, 0.0]]))  # east flight: south is the right
    assert d.ny[0] == pytest.approx(3.0) and d.nz[0] == pytest.approx(1.0)
    d.reset(np.array([[0.0, 0.0, 3000.0]]), np.array([[300.0, 0.0, 0.0]]))
    d.step(np.array([[0.0, 0.0, 4 * G_MPS2]]))
    assert d.nz[0] == pytest.approx(5.0) and d.ny[0] == pytest.approx(0.0)


@given(action)
def test_zero_velocity_step_is_finite(a):
    """A UCAV at rest (zero velocity) takes any command without NaN."""
    d = dyn(0.4)
    d.reset(np.array([[0.0, 0.0, 3000.0]]), np.zeros((1, 3)))
    d.step(AccelerationCommand(8.0, 8.0).to_enu(a[None, :], d.vel_mps))
    for arr in (d.pos_m, d.vel_mps, d.acc_mps2, d.nz, d.ny, d.p_ec):
        assert np.isfinite(arr).all()
    d.reset(np.array([[0.0, 0.0, 3000.0]]), np.zeros((1, 3)))
    d.step(np.zeros((1, 3)))
    np.testing.assert_array_equal(d.vel_mps, 0.0)
    assert d.pos_m[0, 2] == pytest.approx(3000.0)


FACES = [  # (start position, velocity into the face at 45 deg, axis, face value)
    ([7400.0, 0.0, 3000.0], [212.0, 212.0, 0.0], 0, MAP.half_width_m),
    ([-7400.0, 0.0, 3000.0], [-212.0, 212.0, 0.0], 0, -MAP.half_width_m),
    ([0.0, 7400.0, 3000.0], [212.0, 212.0, 0.0], 1, MAP.half_width_m),
    ([0.0, -7400.0, 3000.0], [212.0, -212.0, 0.0], 1, -MAP.half_width_m),
    ([0.0, 0.0, 7900.0], [212.0, 0.0, 212.0], 2, MAP.h_max_m),
    ([0.0, 0.0, 600.0], [212.0, 0.0, -212.0], 2, MAP.h_min_m),
]


@pytest.mark.parametrize("pos, vel, axis, limit", FACES)
def test_clip_rule_slides_along_each_face(pos, vel, axis, limit):
    """Under ``clip`` an aircraft flown into a face stops on it with its outward velocity
    removed (authors' code: v = clipped displacement / tau): it slides along the face at
    the speed of its along-face velocity, and the map holds it."""
    d = dyn(0.4)
    d.reset(np.array([pos]), np.array([vel]))
    for _ in range(5):
        d.step(np.zeros((1, 3)))
        p = d.pos_m[0]
        assert abs(p[0]) <= MAP.half_width_m and abs(p[1]) <= MAP.half_width_m
        assert MAP.h_min_m <= p[2] <= MAP.h_max_m
    # (a straight Earth-centred path rises above the floor's sphere by ~x^2 / 2R)
    assert d.pos_m[0, axis] == pytest.approx(limit, abs=0.01)
    along = np.array(vel, dtype=float)
    along[axis] = 0.0
    # the altitude faces are spheres: "up" turns by ~x / R over the slide
    np.testing.assert_allclose(d.vel_mps[0], along, atol=1.0 if axis == 2 else 1e-9)
    assert d.status[0] == Status.OK
    assert np.isfinite(d.acc_mps2).all()


@pytest.mark.parametrize("pos, vel, axis, limit", FACES)
def test_clip_rule_turning_away_leaves_the_face_in_one_cycle(pos, vel, axis, limit):
    """On a face, a full command turning the aircraft away takes it off the face within
    one cycle, and it keeps moving away (it never sticks to the face)."""
    d = dyn(0.4)
    cmd = AccelerationCommand(8.0, 8.0)
    d.reset(np.array([pos]), np.array([vel]))
    for _ in range(3):
        d.step(np.zeros((1, 3)))
    assert d.pos_m[0, axis] == pytest.approx(limit)
    inward = np.zeros((1, 3))
    inward[0, axis] = -np.sign(limit - (MAP.h_min_m + MAP.h_max_m) / 2 if axis == 2 else limit)
    away = cmd.to_action(inward * 1e3, d.vel_mps, keep_turn_direction=True)
    gaps = []
    for _ in range(3):
        d.step(cmd.to_enu(away, d.vel_mps))
        gaps.append(abs(d.pos_m[0, axis] - limit))
    assert gaps[0] > 1.0, gaps  # off the face after one cycle
    assert gaps[0] < gaps[1] < gaps[2]  # and moving away


def test_clip_rule_corner_removes_both_outward_components():
    """Flown into a corner of the map, both outward components go: the aircraft stops in
    the corner (speed 0) instead of pressing on."""
    d = dyn(0.4)
    d.reset(np.array([[7400.0, 7400.0, 3000.0]]), np.array([[212.0, 212.0, 0.0]]))
    for _ in range(3):
        d.step(np.zeros((1, 3)))
    np.testing.assert_allclose(d.pos_m[0, :2], [MAP.half_width_m] * 2)
    np.testing.assert_allclose(d.vel_mps[0], 0.0, atol=1e-9)


def test_clip_rule_approach_velocity_is_the_clipped_displacement():
    """Meeting a face part-way through a cycle: the velocity across it is the distance
    actually flown to the face over tau; the load factors are the command's, not the
    face's reaction."""
    d = dyn(0.4)
    d.reset(np.array([[MAP.half_width_m - 50.0, 0.0, 3000.0]]), np.array([[300.0, 0.0, 0.0]]))
    d.step(np.zeros((1, 3)))
    assert d.pos_m[0, 0] == MAP.half_width_m
    assert d.vel_mps[0, 0] == pytest.approx(50.0 / 0.4)
    assert d.acc_mps2[0, 0] == pytest.approx((50.0 / 0.4 - 300.0) / 0.4)
    assert d.nz[0] == pytest.approx(1.0) and d.ny[0] == pytest.approx(0.0)


def test_no_clip_leaves_the_map():
    """Without clipping (rule ``terminate``) the position is not clamped."""
    d = dyn(0.4, clip=False)
    d.reset(np.array([[7400.0, 0.0, 3000.0]]), np.array([[300.0, 0.0, 0.0]]))
    d.step(np.zeros((1, 3)))
    assert d.pos_m[0, 0] == pytest.approx(7520.0)


def test_batch_rows_independent_and_mask_reset():
    """Rows of a batch evolve as separate aircraft; a masked reset touches only its rows."""
    pos = np.array([[0.0, 0.0, 3000.0], [1000.0, -2000.0, 5000.0], [-3000.0, 100.0, 1500.0]])
    vel = np.array([[300.0, 0.0, 0.0], [0.0, -200.0, 10.0], [-100.0, 100.0, -50.0]])
    acc = np.array([[0.0, 10.0, 0.0], [5.0, 0.0, -3.0], [-20.0, 0.0, 4.0]])
    batch = dyn(0.4, n=3)
    batch.reset(pos, vel)
    batch.step(acc)
    for i in range(3):
        one = dyn(0.4)
        one.reset(pos[i : i + 1], vel[i : i + 1])
        one.step(acc[i : i + 1])
        np.testing.assert_array_equal(batch.pos_m[i], one.pos_m[0])
        np.testing.assert_array_equal(batch.vel_mps[i], one.vel_mps[0])
    moved = batch.pos_m.copy()
    mask = np.array([False, True, False])
    batch.reset(pos, vel, mask)
    np.testing.assert_array_equal(batch.pos_m[1], pos[1])
    np.testing.assert_array_equal(batch.pos_m[[0, 2]], moved[[0, 2]])


def test_speed_in_band_brings_a_vector_to_the_nearer_end_along_its_direction():
    """Too slow: up to ``lo``; too fast: down to ``hi``; in the band, or zero: unchanged;
    the direction (and a zero component) kept."""
    from fdm_explorer.dynamics.kinematic import speed_in_band

    np.testing.assert_allclose(speed_in_band(30.0, 0.0, 40.0, 100.0, 300.0), (60.0, 0.0, 80.0))
    np.testing.assert_allclose(speed_in_band(0.0, 300.0, 400.0, 100.0, 300.0), (0.0, 180.0, 240.0))
    assert speed_in_band(120.0, -90.0, 0.0, 100.0, 300.0) == (120.0, -90.0, 0.0)
    assert speed_in_band(0.0, 0.0, 0.0, 100.0, 300.0) == (0.0, 0.0, 0.0)


def test_a_slide_along_a_face_slower_than_v_min_is_brought_up_to_v_min():
    """On the north face flying into it at 45 deg at v_max, the along-face part left
    (212 m/s) is under v_min = 250 m/s: it slides east at v_min, not at v_max."""
    d = dyn(0.4, v_min=250.0)
    d.reset(np.array([[0.0, MAP.half_width_m, 3000.0]]), np.array([[212.0, 212.0, 0.0]]))
    d.step(np.zeros((1, 3)))
    assert d.pos_m[0, 1] == pytest.approx(MAP.half_width_m)
    np.testing.assert_allclose(d.vel_mps[0], [250.0, 0.0, 0.0], atol=1e-9)


def test_make_dynamics(scenario, profile):
    d = make_dynamics("kinematic", 2, scenario, profile)
    assert isinstance(d, KinematicDynamics) and d.n == 2 and d.tau_s == 0.4 and d.clip
    with pytest.raises(ValueError, match="unknown dynamics 'x'.*kinematic, jsbsim"):
        make_dynamics("x", 1, scenario, profile)


@pytest.mark.parametrize(
    "kwargs, match", [({"n": 0}, "at least 1"), ({"tau_s": 0.0}, "> 0"), ({"tau_s": -1.0}, "> 0")]
)
def test_bad_arguments(kwargs, match):
    args = {"n": 1, "tau_s": 0.4} | kwargs
    with pytest.raises(ValueError, match=match):
        KinematicDynamics(args["n"], args["tau_s"], v_max_mps=300.0, map_cfg=MAP)
