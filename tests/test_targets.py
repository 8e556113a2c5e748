"""Target models behave as documented in ``targets.py``."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.config import G_MPS2, MapConfig, TargetConfig
from fdm_explorer.core.geometry import z_from_h
from fdm_explorer.sim.targets import Target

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
        tgt.step(np.array([k * TAU]), u)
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
    ps, vs = fly(
        "weave",
        [-5000.0, 0.0, 4000.0],
        [200.0, 0.0, 0.0],
        steps,
        weave_period_s=period,
        speed_mps=200.0,
    )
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
    return (
        (np.abs(ps[:, :2]) >= MAP.half_width_m - 1e-9).any(axis=1)
        | (ps[:, 2] <= MAP.h_min_m + 1e-6)
        | (ps[:, 2] >= MAP.h_max_m - 1e-6)
    )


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
        tgt.step(np.full(64, k * TAU), np.zeros((64, 3)))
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
    tgt.reset(
        np.zeros((500, 3)) + [0.0, 0.0, 4000.0],
        np.tile([300.0, 0.0, 0.0], (500, 1)),
        np.random.default_rng(0),
    )
    a = tgt.action(np.zeros(500), np.zeros((500, 3))).copy()
    turn = a[:, [0, 2]]
    assert turn.min() >= -1.0 and turn.max() < 1.0
    assert turn.min() < -0.95 and turn.max() > 0.95
    assert abs(turn.mean()) < 0.05
    np.testing.assert_array_equal(a[:, 1], 0.0)


@pytest.mark.parametrize("model", ["straight", "weave"])
def test_targets_slide_along_a_wall_not_into_it(model):
    """A target flown into the east wall at 45 deg stays on the map, loses only the
    outward part of its velocity and slides north along the wall."""
    ps, vs = fly(
        model, [7400.0, 0.0, 4000.0], [212.1, 212.1, 0.0], 6, speed_mps=300.0, weave_amplitude=0.0
    )
    assert ps[-1, 0] == MAP.half_width_m
    assert vs[-1, 0] == pytest.approx(0.0, abs=1e-9)
    assert ps[-1, 1] > ps[1, 1] + 4 * 0.9 * 300.0 * TAU  # moving along the wall
    assert np.linalg.norm(vs[-1]) == pytest.approx(300.0, rel=1e-9)  # speed restored


@pytest.mark.parametrize("model", ["random", "straight", "weave", "evasive"])
def test_targets_stay_in_map(model):
    """Every model obeys the clip rule: it never leaves the map."""
    ps, _ = fly(
        model, [7000.0, 7000.0, 7800.0], [212.0, 212.0, 0.0], 60, ucav_pos=(0.0, 0.0, 4000.0)
    )
    assert (np.abs(ps[:, :2]) <= MAP.half_width_m).all()
    assert ((ps[:, 2] >= MAP.h_min_m) & (ps[:, 2] <= MAP.h_max_m)).all()


# ------------------------------------------------------------------ random-aircraft

F16_MAP = MapConfig(spawn_margin_m=1500.0, boundary="terminate")


def fly_many(model: str, episodes: int, seed: int, scenario: str = "explorer-f16"):
    """The target alone over the evaluation's starts of ``seed`` for one level-3 episode:
    per cycle the distance to the nearest face [m], the perpendicular specific force [g]
    and the speed [m/s], each (1000, episodes); and the scenario."""
    from fdm_explorer.evaluation.runner import fly_target_alone, resolve

    run = fly_target_alone(scenario, model, episodes, seed)
    sc, _ = resolve("kinematic", level=3, target=model, scenario=scenario)
    return run["near_m"], run["force_g"], run["speed_mps"], sc


def test_random_aircraft_never_touches_a_face_in_1000_episodes():
    """The F-16 task's target over 1000 level-3 episodes (the evaluation's starts of seed
    0): never on a face (clipped there), its perpendicular specific force within its n_f,
    its speed held exactly; while the paper's random target, on the same starts, slides
    along the faces of every episode above n_f."""
    near, force, speed, sc = fly_many("random-aircraft", 1000, 0)
    assert near.min() > 100.0, near.min()  # never within 100 m of a face
    assert np.mean(near <= 500.0) < 0.01
    assert force.max() <= sc.target.n_f * (1.0 + 1e-9), force.max()
    assert force.max() > sc.target.n_f - 0.1  # it does turn at its full rate
    np.testing.assert_allclose(speed, sc.target.speed_mps, rtol=1e-9)
    near_r, force_r, _, _ = fly_many("random", 200, 0)
    assert (near_r <= 1e-3).any(axis=0).all()  # every random episode meets a face
    assert np.percentile(force_r[near_r > 500.0], 99) > sc.target.n_f + 1.0


def test_random_aircraft_turns_away_from_a_face_within_its_margin():
    """Flown level at 300 m/s straight at the east face from 2.5 km, it turns away in time
    at its full level rate and keeps its margin; then heads back into the map."""
    cfg = TargetConfig(model="random-aircraft")
    tgt = Target(cfg, 1, TAU, F16_MAP)
    rng = np.random.default_rng(3)
    tgt.reset(np.array([[5000.0, 0.0, 4000.0]]), np.array([[300.0, 0.0, 0.0]]), rng)
    xs, vx, sides, turned = [], [], [], False
    for k in range(150):
        a = tgt.action(np.array([k * TAU]), np.zeros((1, 3))).copy()
        tgt.dyn.step(tgt.command.to_enu(a, tgt.dyn.vel_mps))
        xs.append(tgt.pos_m[0, 0])
        vx.append(tgt.vel_mps[0, 0])
        sides.append(int(tgt.side[0]))
        turned |= abs(a[0, 0]) == 1.0
    assert turned
    assert F16_MAP.half_width_m - max(xs) >= cfg.face_margin_m, max(xs)
    first = sides.index(0, sides.index(1) if 1 in sides else sides.index(-1))
    assert min(vx[:first]) < -200.0  # it headed back into the map (west) before release
    assert 0 in sides[first:]  # released once clear


def test_random_aircraft_levels_off_above_the_floor_and_below_the_ceiling():
    """Diving at 40 deg toward the floor (climbing toward the ceiling) from 2.5 km off it,
    it levels off and stays at least face_margin_m away."""
    cfg = TargetConfig(model="random-aircraft")
    g = np.radians(40.0)
    for h0, sign in ((F16_MAP.h_min_m + 2500.0, -1.0), (F16_MAP.h_max_m - 2500.0, 1.0)):
        ps, vs = fly(
            "random-aircraft",
            [0.0, 0.0, h0],
            [300.0 * np.cos(g), 0.0, sign * 300.0 * np.sin(g)],
            200,
            seed=4,
        )
        clear = np.minimum(ps[:, 2] - F16_MAP.h_min_m, F16_MAP.h_max_m - ps[:, 2])
        assert clear.min() >= cfg.face_margin_m, (h0, clear.min())


def test_random_aircraft_starts_with_room_to_turn():
    """A drawn start 1.5 km from a face heading out of the map heads at the map's centre
    instead; a start with room is returned exactly as drawn; the paper's target's starts
    are never changed."""
    tgt = Target(TargetConfig(model="random-aircraft"), 2, TAU, F16_MAP)
    pos = np.array([[6000.0, 1000.0, 4000.0], [0.0, 0.0, 4000.0]])
    vel = np.array([[300.0, 0.0, 0.0], [0.0, 300.0, 0.0]])
    p2, v2 = tgt.start_states(pos, vel)
    to_centre = -pos[0, :2] / np.linalg.norm(pos[0, :2])
    np.testing.assert_allclose(v2[0, :2] / 300.0, to_centre, atol=1e-12)
    np.testing.assert_array_equal(v2[1], vel[1])
    np.testing.assert_array_equal(p2, pos)
    paper = Target(TargetConfig(model="random"), 2, TAU, F16_MAP)
    np.testing.assert_array_equal(paper.start_states(pos, vel)[1], vel)


def _level_east(xs: np.ndarray, speed: float = 300.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Level starts at ``xs`` on the x axis flying east at ``speed``, and the better level
    escape turn's least clearance from the side faces [m] of each."""
    from fdm_explorer.sim.targets import escape_clearances

    pos = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 4000.0)], axis=1)
    vel = np.tile([speed, 0.0, 0.0], (len(xs), 1))
    clear = np.empty((len(xs), 2))
    escape_clearances(pos, vel, TargetConfig().n_f, F16_MAP.half_width_m, 0.0, clear)
    return pos, vel, clear.max(axis=1)


def test_random_aircraft_start_rule_releases_with_hysteresis():
    """A start is turned at the centre where its better turn clears the faces by less than
    the release clearance (face_margin_m, two cycles of travel and face_hysteresis_m), so
    that it never starts inside the band where a flown turn would not yet be let go."""
    cfg = TargetConfig(model="random-aircraft")
    xs = np.arange(3000.0, 7000.0, 2.0)
    pos, vel, best = _level_east(xs)
    _, v2 = Target(cfg, len(xs), TAU, F16_MAP).start_states(pos, vel)
    turned = v2[:, 0] < 0.0  # heading west, at the centre
    assert turned.any() and not turned.all()
    release = cfg.face_margin_m + 2.0 * 300.0 * TAU + cfg.face_hysteresis_m
    assert release - 10.0 < best[turned].max() < release <= best[~turned].min()
    np.testing.assert_array_equal(v2[~turned], vel[~turned])


def test_random_aircraft_start_near_the_floor_or_ceiling_starts_level():
    """Starts diving at the floor or climbing at the ceiling, 1 km off, start level (same
    speed and heading); the same dive high up is returned as drawn."""
    g = np.radians(30.0)
    lo, hi = F16_MAP.h_min_m, F16_MAP.h_max_m
    pos = np.array([[0.0, 0.0, lo + 1000.0], [0.0, 0.0, hi - 1000.0], [0.0, 0.0, 4000.0]])
    vel = np.array(
        [
            [0.0, 300.0 * np.cos(g), -300.0 * np.sin(g)],
            [300.0 * np.cos(g), 0.0, 300.0 * np.sin(g)],
            [0.0, 300.0 * np.cos(g), -300.0 * np.sin(g)],
        ]
    )
    _, v2 = Target(TargetConfig(model="random-aircraft"), 3, TAU, F16_MAP).start_states(pos, vel)
    np.testing.assert_allclose(v2[:2, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(v2, axis=1), 300.0, rtol=1e-12)
    np.testing.assert_allclose(v2[0, :2] / 300.0, [0.0, 1.0], atol=1e-12)  # heading kept
    np.testing.assert_allclose(v2[1, :2] / 300.0, [1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(v2[2], vel[2])


def test_random_aircraft_takes_its_escape_turn_two_cycles_of_travel_early():
    """In flight, the held escape turn switches on where the better turn's clearance falls
    below face_margin_m plus two cycles of travel (it may fly one more cycle before the
    turn bites), not one."""
    cfg = TargetConfig(model="random-aircraft")
    xs = np.arange(4000.0, 7000.0, 2.0)
    pos, vel, best = _level_east(xs)
    tgt = Target(cfg, len(xs), TAU, F16_MAP)
    tgt.reset(pos, vel, np.random.default_rng(0))
    tgt.action(np.zeros(len(xs)), np.zeros((len(xs), 3)))
    on = tgt.side != 0
    assert on.any() and not on.all()
    switch = cfg.face_margin_m + 2.0 * 300.0 * TAU
    assert switch - 10.0 < best[on].max() < switch <= best[~on].min()


def test_random_aircraft_lets_its_escape_turn_go_only_hysteresis_clear():
    """Its held escape turn done (heading west at the map's centre from near the east
    face), it is let go only where the better turn clears the faces by face_hysteresis_m
    more than where the turn switches on."""
    cfg = TargetConfig(model="random-aircraft")
    xs = np.arange(5500.0, 7000.0, 2.0)
    pos, vel, _ = _level_east(xs)
    vel = -vel  # at the centre
    best = F16_MAP.half_width_m - xs  # (heading at the centre: the turn is done)
    tgt = Target(cfg, len(xs), TAU, F16_MAP)
    tgt.reset(pos, vel, np.random.default_rng(0))
    tgt.side[:] = 1
    tgt.action(np.zeros(len(xs)), np.zeros((len(xs), 3)))
    held = tgt.side != 0
    release = cfg.face_margin_m + 2.0 * 300.0 * TAU + cfg.face_hysteresis_m
    assert release - 10.0 < best[held].max() < release <= best[~held].min()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_random_aircraft_leaves_the_floor_and_ceiling_guard_only_hysteresis_clear(sign):
    """Levelled off and climbing (descending) away from the floor (ceiling), it keeps
    climbing away until face_margin_m + face_hysteresis_m off it, then flies free."""
    cfg = TargetConfig(model="random-aircraft")
    off = cfg.face_margin_m + cfg.face_hysteresis_m + np.array([-15.0, 15.0])
    face = F16_MAP.h_min_m if sign > 0 else F16_MAP.h_max_m
    pos = np.stack([np.zeros(2), np.zeros(2), face + sign * off], axis=1)
    vel = np.tile([0.0, 300.0, 0.0], (2, 1))
    tgt = Target(cfg, 2, TAU, F16_MAP)
    tgt.reset(pos, vel, np.random.default_rng(0))
    tgt.climb[:] = int(sign)  # (as left by a levelling-off)
    a = tgt.action(np.zeros(2), np.zeros((2, 3))).copy()
    assert list(tgt.climb) == [int(sign), 0]
    assert sign * a[0, 2] > 0.0  # still climbing (descending) away


@pytest.mark.parametrize("side", [1, -1])
def test_random_aircraft_turns_back_after_overshooting_the_centre(side):
    """Holding its escape turn near the east face, a heading up to two cycles of full-rate
    turn past the centre's bearing is turned back onto it, not round a whole circle."""
    cfg = TargetConfig(model="random-aircraft")
    step = G_MPS2 * np.sqrt(cfg.n_f**2 - 1.0) * TAU / 300.0  # one cycle of full-rate turn
    past = np.array([0.3, 1.2, 1.8]) * step
    n = len(past)
    pos = np.tile([6500.0, 0.0, 4000.0], (n, 1))
    # the centre is due west; turning right (left) it passes west toward the north (south)
    vel = 300.0 * np.stack([-np.cos(past), side * np.sin(past), np.zeros(n)], axis=1)
    tgt = Target(cfg, n, TAU, F16_MAP)
    tgt.reset(pos, vel, np.random.default_rng(0))
    tgt.side[:] = side
    a = tgt.action(np.zeros(n), np.zeros((n, 3)))
    assert list(tgt.side) == [side] * n  # (still held)
    assert (side * a[:, 0] < 0.0).all(), a  # turning back the other way


def test_random_aircraft_flies_the_random_draws_within_n_f():
    """Far from every face it flies the paper's random draws: where their perpendicular
    specific force is within n_f g exactly, scaled onto n_f g (same direction) where the
    paper's box lets lateral and normal reach full at once."""
    n = 2000
    pos = np.tile([0.0, 0.0, 4250.0], (n, 1))
    vel = np.tile([0.0, 300.0, 0.0], (n, 1))
    out = {}
    for model in ("random", "random-aircraft"):
        tgt = Target(TargetConfig(model=model), n, TAU, F16_MAP)
        tgt.reset(pos, vel, np.random.default_rng(0))
        out[model] = tgt.action(np.zeros(n), np.zeros((n, 3))).copy()
    cfg = TargetConfig()
    lat = out["random"][:, 0] * G_MPS2 * np.sqrt(cfg.n_f**2 - 1.0)
    f_nor = out["random"][:, 2] * G_MPS2 * (cfg.n_f - 1.0) + G_MPS2
    inside = np.hypot(lat, f_nor) <= cfg.n_f * G_MPS2
    assert 0.2 < inside.mean() < 0.95
    np.testing.assert_allclose(out["random-aircraft"][inside], out["random"][inside], atol=1e-12)
    lat2 = out["random-aircraft"][:, 0] * G_MPS2 * np.sqrt(cfg.n_f**2 - 1.0)
    f_nor2 = out["random-aircraft"][:, 2] * G_MPS2 * (cfg.n_f - 1.0) + G_MPS2
    np.testing.assert_allclose(np.hypot(lat2, f_nor2)[~inside], cfg.n_f * G_MPS2, rtol=1e-9)
    np.testing.assert_allclose(
        np.arctan2(f_nor2, lat2)[~inside], np.arctan2(f_nor, lat)[~inside], atol=1e-9
    )


def test_random_aircraft_needs_a_map_it_can_turn_in():
    """A map too small for its turns (or a margin over half the altitude band) is a
    one-line error naming the setting."""
    from fdm_explorer.config import load_scenario

    sc = load_scenario("explorer-f16")
    with pytest.raises(ValueError, match="random-aircraft target needs map.half_width_m"):
        sc.replace(map={"half_width_m": 3000.0, "spawn_margin_m": 500.0})
    with pytest.raises(ValueError, match="face_margin_m = 4000 must be under half"):
        sc.replace(target={"face_margin_m": 4000.0})
    assert sc.target.model == "random-aircraft"
    assert load_scenario("explorer").target.model == "random"


# ------------------------------------------------------------------ mixture


def mixture_kinds(
    seed: int, episodes: int, resets: int = 1, n: int | None = None, **weights: float
) -> np.ndarray:
    """The models drawn (``Target.kind``) for ``resets`` masked resets of the first row of
    a mixture target of ``n`` rows (``episodes`` rows reset at once when n is None)."""
    cfg = TargetConfig(
        model="mixture", mixture=weights or {"random": 1.0, "weave": 1.0, "evasive": 1.0}
    )
    rows = episodes if n is None else n
    tgt = Target(cfg, rows, TAU, MAP)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(resets):
        pos = np.tile([0.0, 0.0, 4000.0], (rows, 1))
        vel = np.tile([300.0, 0.0, 0.0], (rows, 1))
        tgt.reset(pos, vel, rng)
        out.append(tgt.kind.copy())
        tgt.step(np.zeros(rows), np.zeros((rows, 3)))
    return np.concatenate(out)


def test_mixture_draw_is_seeded():
    """The same seed draws the same sequence of models, another seed another."""
    a = mixture_kinds(3, 50, resets=4)
    np.testing.assert_array_equal(a, mixture_kinds(3, 50, resets=4))
    assert not np.array_equal(a, mixture_kinds(4, 50, resets=4))
    assert set(np.unique(a)) == {0, 1, 2}


def test_mixture_shares_match_the_weights():
    """Over 6000 episodes each model's share is within 4.5 binomial sigmas of its weight's."""
    weights = {"random": 1.0, "weave": 3.0, "evasive": 2.0, "straight": 0.0}
    kinds = mixture_kinds(0, 6000, **weights)
    comps = TargetConfig(model="mixture", mixture=weights).components
    assert comps == ("random", "weave", "evasive")  # a zero weight is never drawn
    total = sum(weights.values())
    for j, model in enumerate(comps):
        p = weights[model] / total
        count = int(np.count_nonzero(kinds == j))
        sigma = np.sqrt(kinds.size * p * (1 - p))
        assert abs(count - kinds.size * p) < 4.5 * sigma, (model, count)


def test_mixture_rows_fly_their_model():
    """A drawn ``straight`` row keeps its velocity at ``speed_mps``, an ``evasive`` row
    runs from the UCAV at ``evasive_speed_mps``; the observation scale is the faster's."""
    cfg = TargetConfig(model="mixture", mixture={"straight": 1.0, "evasive": 1.0})
    n = 40
    tgt = Target(cfg, n, TAU, MAP)
    assert tgt.speed_mps == 300.0
    rng = np.random.default_rng(1)
    pos = np.tile([0.0, 0.0, 4000.0], (n, 1))
    tgt.reset(pos, np.tile([0.0, 300.0, 0.0], (n, 1)), rng)
    straight, evasive = tgt.kind == 0, tgt.kind == 1
    assert straight.any() and evasive.any()
    ucav = np.tile([0.0, -3000.0, 4000.0], (n, 1))  # behind: away is straight on
    for k in range(20):
        tgt.step(np.full(n, k * TAU), ucav)
    np.testing.assert_allclose(
        tgt.vel_mps[straight], [[0.0, 300.0, 0.0]] * straight.sum(), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.norm(tgt.vel_mps[evasive], axis=1), 200.0, rtol=1e-9)
    assert (tgt.pos_m[evasive, 1] > 1000.0).all()


@pytest.mark.parametrize(
    "mixture, message",
    [
        ({"random": -1.0}, r"target\.mixture\.random = -1\.0 must be a finite weight >= 0"),
        ({"random": "x"}, r"target\.mixture\.random = 'x' must be a finite weight"),
        ({"wobble": 1.0}, r"target\.mixture: unknown model 'wobble' \(allowed: random, "),
        ({"random-aircraft": 1.0}, r"unknown model 'random-aircraft'"),
        ({"random": 0.0, "weave": 0}, r"target\.mixture: every weight is 0"),
        ({}, r"target\.mixture is empty"),
    ],
)
def test_mixture_bad_weights_refused_in_one_line(mixture, message):
    from fdm_explorer.config import Scenario

    with pytest.raises(ValueError, match=message) as exc:
        Scenario().replace(target={"model": "mixture", "mixture": mixture})
    assert "\n" not in str(exc.value) and str(exc.value).startswith("scenario 'explorer':")
    if mixture and "every weight" not in message:  # each weight checked whatever the model
        with pytest.raises(ValueError, match=message):
            Scenario().replace(target={"mixture": mixture})


def test_mixture_target_trains_and_evaluates(tmp_path):
    """``train --target mixture`` and ``evaluate --target mixture`` run (a tiny budget)."""
    from fdm_explorer.cli import main

    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--target",
                "mixture",
                "--steps",
                "400",
                "--level",
                "1",
                "--n-envs",
                "4",
                "--eval-every",
                "400",
                "--eval-episodes",
                "4",
                "--checkpoint-every",
                "400",
                "--no-progress",
                "--hyperparams",
                "net_arch=[16,16]",
                "batch_size=32",
                "learning_starts=200",
                "buffer_size=20000",
                "--run-dir",
                str(out),
            ]
        )
        == 0
    )
    assert 'target = "mixture"' in (out / "config.toml").read_text()
    model = out / "best_model.zip"
    assert (
        main(
            [
                "evaluate",
                "--model",
                str(model),
                "--target",
                "mixture",
                "--episodes",
                "4",
                "--seed",
                "0",
            ]
        )
        == 0
    )


def test_mixture_in_the_environment_is_fixed_by_the_reset_seed():
    """``gym.make(..., target="mixture")``: ``reset(seed=s)`` draws the same model each time
    (the episode's own generator); 60 seeds draw each of the three."""
    import gymnasium as gym

    import fdm_explorer  # noqa: F401 (registers the environment)

    env = gym.make("fdm_explorer/Explorer-v0", target="mixture")
    sim = env.unwrapped.sim

    def kind(seed: int) -> int:
        env.reset(seed=seed)
        return int(sim.target.kind[0])

    kinds = [kind(s) for s in range(60)]
    assert [kind(s) for s in range(60)] == kinds
    assert set(kinds) == {0, 1, 2}
    env.close()
