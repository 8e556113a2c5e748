"""Guidance baselines: the action contract, and pursuit beating the random reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fdm_explorer.config import G_MPS2
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.evaluation.runner import resolve, run_episodes
from fdm_explorer.policies.baselines import BASELINES, make_baseline
from fdm_explorer.sim.metrics import summarize
from fdm_explorer.sim.task import OBS_SIZE, TrackingTask


@pytest.fixture(scope="module")
def setup():
    return resolve("kinematic", level=3, target="straight")


def random_obs(n: int, seed: int = 0) -> np.ndarray:
    """Observations spread over (and at the edges of) the observation box."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, size=(n, OBS_SIZE)).astype(np.float32)
    obs[:, 3:6] *= 2.0
    obs[:, 6:9] = rng.uniform(0, 1, size=(n, 3))
    obs[0] = 0.0  # UCAV at rest on the target in a map corner
    obs[1, :6] = 0.0  # on the target
    obs[2, 9:] = 0.0  # at rest
    return obs


@pytest.mark.parametrize("name", BASELINES)
def test_action_contract(name, setup):
    """Single (12,) -> (3,), batch (n, 12) -> (n, 3); finite, within [-1, 1]."""
    sc, prof = setup
    pol = make_baseline(name, sc, prof, seed=0)
    assert pol.name == name
    obs = random_obs(64)
    a = pol.act(obs)
    assert a.shape == (64, 3) and np.isfinite(a).all()
    assert (np.abs(a) <= 1.0).all()
    one = pol.act(obs[5])
    assert one.shape == (3,) and np.isfinite(one).all() and (np.abs(one) <= 1.0).all()
    pred, state = pol.predict(obs)
    assert pred.shape == (64, 3) and pred.dtype == np.float32 and state is None


@pytest.mark.parametrize("name", [n for n in BASELINES if n not in ("random", "uniform")])
def test_deterministic_and_row_independent(name, setup):
    """Guidance laws are deterministic and act on each row alone."""
    sc, prof = setup
    pol = make_baseline(name, sc, prof)
    obs = random_obs(16, seed=3)
    batch = pol.act(obs)
    np.testing.assert_allclose(batch, pol.act(obs), atol=0)
    for i in (0, 4, 15):
        np.testing.assert_allclose(pol.act(obs[i]), batch[i], atol=1e-12)


@pytest.mark.parametrize("name", ["random", "uniform"])
def test_random_policies_seeded(name, setup):
    sc, prof = setup
    obs = random_obs(8)
    a = make_baseline(name, sc, prof, seed=5).act(obs)
    np.testing.assert_array_equal(a, make_baseline(name, sc, prof, seed=5).act(obs))
    assert not np.array_equal(a, make_baseline(name, sc, prof, seed=6).act(obs))


@pytest.mark.parametrize("pitch_deg", [0.0, 40.0, -70.0])
def test_random_reference_is_a_random_direction_at_full_box_magnitude(pitch_deg, setup):
    """The authors' benchmark agent: every command lies on the surface of the overload
    box (one component at +-1), and its physical direction in the constraint frame is
    isotropic (uniform on the sphere: mean 0, a third of the squared length on each
    axis), whatever the box's proportions at this flight-path angle."""
    sc, prof = setup
    n = 20000
    obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
    obs[:, 6:9] = 0.5
    g = np.radians(pitch_deg)
    obs[:, 9:12] = [np.cos(g), 0.0, np.sin(g)]  # east at v_max, climbing/diving
    a = make_baseline("random", sc, prof, seed=0).act(obs)
    np.testing.assert_allclose(np.abs(a).max(axis=1), 1.0)
    bounds = AccelerationCommand(prof.n_f, prof.n_g).bounds(obs[:, 9:12] * prof.v_max_mps)
    assert not np.allclose(bounds[0], bounds[0, 0])  # a box, not a cube
    phys = a * bounds
    u = phys / np.linalg.norm(phys, axis=1, keepdims=True)
    np.testing.assert_allclose(u.mean(axis=0), 0.0, atol=0.03)
    np.testing.assert_allclose((u**2).mean(axis=0), 1 / 3, atol=0.02)
    # the uniform-fraction policy is smaller on average: not the paper's reference
    b = make_baseline("uniform", sc, prof, seed=0).act(obs)
    assert np.linalg.norm(b, axis=1).mean() < 0.8 * np.linalg.norm(a, axis=1).mean()


def test_pursuit_turns_toward_target(setup):
    """Flying east with the target to the north (left): pursuit turns left (lateral < 0)
    at full thrust; with the target to the south it turns right."""
    sc, prof = setup
    pol = make_baseline("pursuit", sc, prof)
    obs = np.zeros(OBS_SIZE, dtype=np.float32)
    obs[6:9] = 0.5  # map centre
    obs[9] = 1.0  # east at v_max
    obs[1] = 0.2  # target 3 km north
    left = pol.act(obs)
    obs[1] = -0.2
    right = pol.act(obs)
    assert left[0] < 0 < right[0] and left[1] == right[1] == 1.0


def test_unknown_policy_lists_available(setup):
    sc, prof = setup
    with pytest.raises(ValueError) as exc:
        make_baseline("greedy", sc, prof)
    assert "'greedy'" in str(exc.value) and all(b in str(exc.value) for b in BASELINES)


@pytest.mark.slow
def test_pursuit_captures_straight_target(setup):
    """Pure pursuit captures a straight-flying target in most of 50 level-3 episodes,
    and clearly more often than the random reference on the same initial states."""
    sc, prof = setup
    rates = {}
    for name in ("pursuit", "random"):
        eps, _ = run_episodes(
            make_baseline(name, sc, prof, seed=1), sc, prof, "kinematic", 50, seed=11
        )
        rates[name] = summarize(eps)
    assert rates["pursuit"]["capture_rate"] > 0.5
    assert rates["pursuit"]["capture_rate"] > rates["random"]["capture_rate"]
    assert rates["pursuit"]["mean_distance_m"] < rates["random"]["mean_distance_m"]
    assert rates["pursuit"]["tracking_success_rate"] > rates["random"]["tracking_success_rate"]
    assert rates["pursuit"]["bha_mean"] < min(0.5, rates["random"]["bha_mean"])  # toward it


# ------------------------------------------------------------------ decoding the observation


def observation(sc, profile, u_pos, u_vel, t_pos, t_vel) -> np.ndarray:
    """The (12,) observation the task builds from these states."""
    task = TrackingTask(
        sc.map,
        v_max_mps=profile.v_max_mps,
        target_speed_mps=sc.target.speed_mps,
        capture_distance_m=sc.episode.capture_distance_m,
        tau_s=sc.episode.cycle_s,
        n=1,
    )
    return task.observe(*(np.array([x], dtype=float) for x in (u_pos, u_vel, t_pos, t_vel)))[0][
        0
    ].copy()


coord = st.floats(-0.98, 0.98)


@given(
    h_min=st.floats(0.0, 4000.0),
    band=st.floats(2000.0, 9000.0),
    half_width=st.floats(2000.0, 12000.0),
    own=st.tuples(coord, coord, st.floats(0.01, 0.99)),
    tgt=st.tuples(coord, coord, st.floats(0.01, 0.99)),
    u_vel=st.tuples(coord, coord, coord),
    t_vel=st.tuples(coord, coord, coord),
)
@settings(max_examples=60)
def test_decode_returns_the_true_state(
    scenario, profile, h_min, band, half_width, own, tgt, u_vel, t_vel
):
    """An observation built by the task from known states decodes, for any map (h_min
    included), to the UCAV's position, the relative position and both velocities."""
    sc = scenario.replace(
        map={
            "h_min_m": h_min,
            "h_max_m": h_min + band,
            "half_width_m": half_width,
            "boundary": "terminate",
        }
    )
    m = sc.map

    def place(f):  # fractions of the map -> map-frame point
        return [f[0] * m.half_width_m, f[1] * m.half_width_m, m.h_min_m + f[2] * m.height_m]

    u_pos, t_pos = np.array([place(own)]), np.array([place(tgt)])
    u_v = np.array([u_vel]) * 0.57 * profile.v_max_mps  # |v| < v_max, inside the obs box
    t_v = np.array([t_vel]) * 0.57 * sc.target.speed_mps
    task = TrackingTask(
        m,
        v_max_mps=profile.v_max_mps,
        target_speed_mps=sc.target.speed_mps,
        capture_distance_m=sc.episode.capture_distance_m,
        tau_s=sc.episode.cycle_s,
        n=1,
    )
    obs = task.observe(u_pos, u_v, t_pos, t_v)[0].copy()
    for name in BASELINES:
        rel, pos, vel, tvel = make_baseline(name, sc, profile).decode(obs)
        # float32 observation: ~1e-7 of the map's extent
        np.testing.assert_allclose(pos, u_pos, rtol=0, atol=0.01, err_msg=name)
        np.testing.assert_allclose(rel, t_pos - u_pos, rtol=0, atol=0.01, err_msg=name)
        np.testing.assert_allclose(vel, u_v, rtol=0, atol=1e-3, err_msg=name)
        np.testing.assert_allclose(tvel, t_v, rtol=0, atol=1e-3, err_msg=name)


@pytest.mark.parametrize("h_min", [500.0, 3000.0])
@pytest.mark.parametrize("name", ["pursuit", "pn", "pursuit-speed"])
def test_keep_inside_aims_below_the_ceiling(scenario, profile, name, h_min):
    """Under ``terminate``, flying level 400 m below the ceiling toward a slower target
    above it (2 km ahead, 50 m under the ceiling), the guided baselines aim at the target
    held a turn margin inside the map, i.e. below the UCAV: they turn down, whatever the
    band's floor (the own height decoded from the observation must be the true one)."""
    sc = scenario.replace(
        map={"h_min_m": h_min, "boundary": "terminate"}, target={"model": "straight"}
    )
    m = sc.map
    u_pos, u_vel = [0.0, 0.0, m.h_max_m - 400.0], [300.0, 0.0, 0.0]
    obs = observation(sc, profile, u_pos, u_vel, [2000.0, 0.0, m.h_max_m - 50.0], [150.0, 0.0, 0.0])
    pol = make_baseline(name, sc, profile)
    accel = AccelerationCommand(profile.n_f, profile.n_g).to_enu(
        pol.act(obs)[None], np.array([u_vel])
    )
    assert accel[0, 2] < -G_MPS2, accel  # more than 1 g of downward acceleration
    # under clip the target itself is the aim: up
    clip = scenario.replace(map={"h_min_m": h_min}, target={"model": "straight"})
    accel = AccelerationCommand(profile.n_f, profile.n_g).to_enu(
        make_baseline(name, clip, profile).act(obs)[None], np.array([u_vel])
    )
    assert accel[0, 2] > 0.0, accel


@pytest.mark.parametrize("name", ["pursuit", "pn", "pursuit-speed"])
def test_escape_turns_away_at_full_rate(scenario, profile, name):
    """Under ``terminate``, 400 m below the ceiling and climbing, even as slowly as 0.5 deg
    (no turn radius needed, but two cycles of travel and the buffer are not there), the
    guided baselines turn away from the face at full rate: a saturated push, no lateral."""
    sc = scenario.replace(map={"boundary": "terminate"}, target={"model": "straight"})
    g = np.radians(0.5)
    u_vel = [300.0 * np.cos(g), 0.0, 300.0 * np.sin(g)]
    obs = observation(
        sc,
        profile,
        [-7000.0, 0.0, sc.map.h_max_m - 400.0],
        u_vel,
        [7000.0, 0.0, sc.map.h_max_m - 400.0],
        [300.0, 0.0, 0.0],
    )
    a = make_baseline(name, sc, profile).act(obs)
    assert a[2] == pytest.approx(-1.0) and abs(a[0]) < 1e-9, a


# ------------------------------------------------------------------ behaviour of the laws


@pytest.mark.parametrize(
    "u_speed, t_speed, gap_m, sign",
    [
        (300.0, 150.0, 1000.0, -1),  # faster than a slower target close ahead: slow down
        (300.0, 150.0, 900.0, -1),  # at the hold distance, still too fast
        (100.0, 200.0, 1000.0, 1),  # slower than the target: speed up
        (200.0, 150.0, 10000.0, 1),  # far behind a slower target: speed up to close in
    ],
)
def test_pursuit_speed_regulates_speed(scenario, profile, u_speed, t_speed, gap_m, sign):
    """Behind a target flying the same way, pursuit-speed decelerates when it is faster than
    it should be and accelerates when slower (tangential action sign), whatever the map rule."""
    for boundary in ("clip", "terminate"):
        sc = scenario.replace(
            map={"boundary": boundary}, target={"model": "straight", "speed_mps": t_speed}
        )
        obs = observation(
            sc,
            profile,
            [-5000.0, 0.0, 4000.0],
            [u_speed, 0.0, 0.0],
            [-5000.0 + gap_m, 0.0, 4000.0],
            [t_speed, 0.0, 0.0],
        )
        a = make_baseline("pursuit-speed", sc, profile).act(obs)
        assert np.sign(a[1]) == sign, (boundary, a)
        assert abs(a[0]) < 1e-6 and abs(a[2]) < 1e-6  # straight ahead: no turn


def test_pursuit_speed_settles_behind_a_slower_target(scenario, profile, make_env):
    """Closed loop (kinematic): starting 2 km behind a straight 200 m/s target at 300 m/s,
    pursuit-speed slows to the target's speed and closes in on it without flying past it
    (the target stays clear of the map's faces for the 50 s)."""
    sc = scenario.replace(
        target={"model": "straight", "speed_mps": 200.0}, episode={"duration_s": 50.0}
    )
    env = make_env(scenario=sc)
    pol = make_baseline("pursuit-speed", env.scenario, env.profile)
    obs, info = env.reset(
        seed=0,
        options={
            "ucav_state": ([-7000.0, 0.0, 4000.0], [300.0, 0.0, 0.0]),
            "target_state": ([-5000.0, 0.0, 4000.0], [200.0, 0.0, 0.0]),
        },
    )
    ahead = []
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(pol.act(obs))
        done = term or trunc
        s = env.state()
        ahead.append(s["target_pos_m"][0] - s["ucav_pos_m"][0])
    assert trunc and not term
    assert min(ahead) > 0.0  # never passed the target
    assert 0.0 < info["distance_m"] < 0.6 * 2000.0  # closed in ...
    assert np.linalg.norm(s["ucav_vel_mps"]) == pytest.approx(200.0, abs=10.0)  # ... and slowed


def test_pursuit_turn_is_dead_beat(scenario, profile):
    """A small heading error is taken out in one cycle: after the kinematic step of the
    pursuit command the velocity points at the target (within the CA step's geometry)."""
    from fdm_explorer.dynamics.kinematic import KinematicDynamics

    sc = scenario.replace(target={"model": "straight"})
    for bearing_deg in (-5.0, 2.0, 4.0):  # within one cycle's lateral bound (~5.9 deg)
        b = np.radians(bearing_deg)
        los = 20000.0 * np.array([np.cos(b), np.sin(b), 0.0])  # far: the LOS barely moves
        u_pos = np.array([-7000.0, 0.0, 4000.0])
        obs = observation(sc, profile, u_pos, [300.0, 0.0, 0.0], u_pos + los * 0.5, [0.0, 0.0, 0.0])
        a = make_baseline("pursuit", sc, profile).act(obs)
        dyn = KinematicDynamics(1, sc.episode.cycle_s, v_max_mps=300.0, map_cfg=sc.map)
        dyn.reset(u_pos[None], np.array([[300.0, 0.0, 0.0]]))
        dyn.step(AccelerationCommand(profile.n_f, profile.n_g).to_enu(a[None], dyn.vel_mps))
        heading = np.degrees(np.arctan2(dyn.vel_mps[0, 1], dyn.vel_mps[0, 0]))
        assert heading == pytest.approx(bearing_deg, abs=0.5), a


@pytest.mark.parametrize("name", ["pursuit", "pn"])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_guidance_turns_toward_a_crossing_target(scenario, profile, name, side):
    """A target ahead crossing from one side to the other: pursuit turns toward it, PN
    leads it (both to the side the line of sight rotates to)."""
    sc = scenario.replace(target={"model": "straight"})
    # UCAV flies east; target 5 km ahead, on the centre line, moving north (side 1) or south
    obs = observation(
        sc,
        profile,
        [-3000.0, 0.0, 4000.0],
        [300.0, 0.0, 0.0],
        [2000.0, 100.0 * side, 4000.0],
        [0.0, 250.0 * side, 0.0],
    )
    a = make_baseline(name, sc, profile).act(obs)
    # east flight: +lateral is to the right (south); turning north is lateral < 0
    assert np.sign(a[0]) == -side, a


def test_pursuit_speed_leads_a_crossing_target(scenario, profile):
    """A target 5 km ahead, 300 m to the right, crossing to the left at 250 m/s: pure
    pursuit turns right (where it is), lead pursuit left (where it will be)."""
    sc = scenario.replace(target={"model": "straight"})
    obs = observation(
        sc,
        profile,
        [-3000.0, 0.0, 4000.0],
        [300.0, 0.0, 0.0],
        [2000.0, -300.0, 4000.0],
        [0.0, 250.0, 0.0],
    )
    assert make_baseline("pursuit", sc, profile).act(obs)[0] > 0.0  # right (south)
    assert make_baseline("pursuit-speed", sc, profile).act(obs)[0] < 0.0  # left (north)


def test_pn_flies_straight_on_a_collision_course(scenario, profile):
    """Constant bearing (a collision course): the line of sight does not rotate, PN asks
    for no turn."""
    sc = scenario.replace(target={"model": "straight"})
    # target 4 km north-east crossing west at the speed that keeps the bearing constant
    u_pos = np.array([-2000.0, -2000.0, 4000.0])
    u_vel = np.array([300.0, 0.0, 0.0])
    t_pos = u_pos + [2000.0, 2000.0, 0.0]
    t_vel = np.array([150.0, -150.0, 0.0])  # v_rel = (-150, -150) along -LOS
    obs = observation(sc, profile, u_pos, u_vel, t_pos, t_vel)
    a = make_baseline("pn", sc, profile).act(obs)
    np.testing.assert_allclose(a[[0, 2]], 0.0, atol=1e-6)


# ------------------------------------------------------------------ pursuit-bound


@pytest.fixture(scope="module")
def twin():
    return resolve("kinematic", level=3, scenario="explorer-f16")


@pytest.mark.slow
def test_pursuit_bound_stays_in_the_map_on_the_twin(twin):
    """On 500 held-out episodes of the F-16 task on its kinematic twin, ``pursuit-bound``
    leaves the map in at most 2 % (``pursuit-speed``, blind to the map, in far more: ~9 % on
    the twin, 9-16 % on JSBSim over 100 episodes each of seeds 0 and 1)."""
    sc, prof = twin
    oob = {}
    for name in ("pursuit-bound", "pursuit-speed"):
        eps, _ = run_episodes(make_baseline(name, sc, prof, seed=0), sc, prof, "kinematic", 500, 0)
        oob[name] = summarize(eps)["terminations"].get("out_of_bounds", 0) / 500
    assert oob["pursuit-bound"] <= 0.02, oob
    assert oob["pursuit-speed"] > 0.05, oob


def test_pursuit_bound_turns_away_before_a_face_that_pursuit_speed_flies_into(twin):
    """2.2 km from the east face, flying east at 330 m/s behind a target 1.5 km ahead
    also flying east: ``pursuit-speed`` holds its heading; ``pursuit-bound`` turns at
    (nearly) its full rate and slows to the target's speed."""
    sc, prof = twin
    u_pos, u_vel = [5300.0, 0.0, 4000.0], [330.0, 0.0, 0.0]
    obs = observation(sc, prof, u_pos, u_vel, [6800.0, 0.0, 4000.0], [300.0, 0.0, 0.0])
    speed = make_baseline("pursuit-speed", sc, prof).act(obs)
    bound = make_baseline("pursuit-bound", sc, prof).act(obs)
    assert abs(speed[0]) < 0.05, speed
    assert abs(bound[0]) > 0.9, bound
    assert bound[1] < 0.0  # slowing: a smaller turn radius


def test_pursuit_bound_levels_off_above_the_floor(twin):
    """Diving at 30 deg 1.5 km above the floor after a target below it, it pulls up
    (nearly) at its full rate."""
    sc, prof = twin
    g = np.radians(30.0)
    u_pos = [0.0, 0.0, sc.map.h_min_m + 1500.0]
    u_vel = [300.0 * np.cos(g), 0.0, -300.0 * np.sin(g)]
    obs = observation(
        sc, prof, u_pos, u_vel, [2000.0, 0.0, sc.map.h_min_m + 300.0], [300.0, 0.0, 0.0]
    )
    a = make_baseline("pursuit-bound", sc, prof).act(obs)
    assert a[2] > 0.9, a


def test_pursuit_bound_is_pursuit_speed_under_clip(setup):
    """Under the paper's ``clip`` rule a face costs nothing: the two laws are one."""
    sc, prof = setup
    obs = random_obs(256, seed=3)
    np.testing.assert_array_equal(
        make_baseline("pursuit-bound", sc, prof).act(obs),
        make_baseline("pursuit-speed", sc, prof).act(obs),
    )


def test_pursuit_bound_holds_at_most_cruise_speed_and_the_targets_near_a_face(twin):
    """Chasing a target 6 km ahead, ``pursuit-speed`` speeds up; ``pursuit-bound`` holds
    its cruise speed in the middle of the map (no more), and slows to the target's speed
    flying at a face (its turns' radius grows with the square of its speed)."""
    sc, prof = twin
    bound = make_baseline("pursuit-bound", sc, prof)
    cruise = bound.cruise_speed_mps
    mid = observation(
        sc,
        prof,
        [-3000.0, 0.0, 4000.0],
        [cruise, 0.0, 0.0],
        [3000.0, 0.0, 4000.0],
        [300.0, 0.0, 0.0],
    )
    assert make_baseline("pursuit-speed", sc, prof).act(mid)[1] > 0.5
    assert abs(bound.act(mid)[1]) < 1e-6  # cruise speed held, not exceeded
    face = observation(
        sc,
        prof,
        [5300.0, 0.0, 4000.0],
        [330.0, 0.0, 0.0],
        [11_000.0, 0.0, 4000.0],
        [250.0, 0.0, 0.0],
    )
    assert make_baseline("pursuit-speed", sc, prof).act(face)[1] > 0.5
    assert bound.act(face)[1] < -0.5  # slowing toward the target's 250 m/s


def test_pursuit_bound_blends_in_its_escape_turn_two_cycles_of_travel_early(twin):
    """Flying east at a face behind a target straight ahead (pursuit asks for no turn),
    the escape turn starts to blend in where the better turn's clearance falls below
    ``blend_start_m`` plus two cycles of travel, not at ``blend_start_m`` alone."""
    from fdm_explorer.sim.targets import escape_clearances

    sc, prof = twin
    pol = make_baseline("pursuit-bound", sc, prof)
    v = 330.0
    xs = np.arange(2000.0, 6500.0, 5.0)
    pos = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 4000.0)], axis=1)
    vel = np.tile([v, 0.0, 0.0], (len(xs), 1))
    clear = np.empty((len(xs), 2))
    escape_clearances(pos, vel, pol.n_plan, sc.map.half_width_m, pol.lag_s, clear)
    best = clear.max(axis=1)
    lateral = np.array(
        [
            pol.act(observation(sc, prof, p, [v, 0.0, 0.0], p + [1000.0, 0.0, 0.0], [v, 0.0, 0.0]))[
                0
            ]
            for p in pos
        ]
    )
    assert abs(lateral[0]) < 1e-9 and abs(lateral[-1]) > 0.9  # free far off; turning near
    onset = best[np.argmax(np.abs(lateral) > 1e-6)]  # the clearance where it starts turning
    travel = 2.0 * v * sc.episode.cycle_s
    assert abs(onset - (pol.blend_start_m + travel)) < 20.0, (onset, travel)


def test_pursuit_bound_pulls_out_of_a_dive_it_could_not_end_above_the_floor(twin):
    """Diving (climbing) at 30 deg, 900 m above the floor (below the ceiling), with the
    target behind at its altitude (pursuit turns flat): the pull-out at its planning load
    factor would end within ``vertical_margin_m``, so it pulls up (pushes over) at full
    rate; 1.5 km off, where the pull-out ends clear, it holds its flight path."""
    sc, prof = twin
    pol = make_baseline("pursuit-bound", sc, prof)
    g = np.radians(30.0)
    for h, sign in ((sc.map.h_min_m, -1.0), (sc.map.h_max_m, 1.0)):
        normal = {}
        for off in (900.0, 1500.0):
            alt = h - sign * off
            vel = [300.0 * np.cos(g), 0.0, sign * 300.0 * np.sin(g)]
            obs = observation(
                sc, prof, [0.0, 0.0, alt], vel, [-2000.0, 300.0, alt], [300.0, 0.0, 0.0]
            )
            normal[off] = pol.act(obs)[2]
        assert -sign * normal[900.0] > 0.9, (h, normal)
        assert abs(normal[1500.0]) < 0.5, (h, normal)


def test_pursuit_bound_plans_its_escape_turn_at_the_sustained_load_factor(twin):
    """Fully into its escape turn (level, 1.5 km from the east face flying at it), it turns
    at ``n_f - sustain_margin_g`` (what the airframe sustains), not at its peak ``n_f``."""
    sc, prof = twin
    pol = make_baseline("pursuit-bound", sc, prof)
    vel = np.array([[330.0, 0.0, 0.0]])
    a = pol.act(
        observation(
            sc, prof, [6000.0, 0.0, 4000.0], vel[0], [7000.0, 0.0, 4000.0], [300.0, 0.0, 0.0]
        )
    )
    accel = AccelerationCommand(prof.n_f, prof.n_g).to_enu(a[None, :], vel)[0]
    n_turn = float(np.hypot(accel[1], accel[2] + G_MPS2) / G_MPS2)  # level: the load factor
    np.testing.assert_allclose(n_turn, prof.n_f - pol.sustain_margin_g, atol=0.02)
