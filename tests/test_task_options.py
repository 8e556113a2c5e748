"""The scenario's ``[task]`` options (:class:`~fdm_explorer.config.TaskConfig`): the paper's
defaults change nothing, the terminal penalty, the ``turn`` boundary shaping and the
19-value ``aircraft`` observation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fdm_explorer.config import G_MPS2, MapConfig, TaskConfig, load_scenario
from fdm_explorer.envs.explorer import ExplorerEnv
from fdm_explorer.envs.vector import ExplorerVectorEnv
from fdm_explorer.sim.task import OBS_SIZE, OBS_SIZE_AIRCRAFT, TrackingTask

MAP = MapConfig()
HW = MAP.half_width_m
MID_H = 0.5 * (MAP.h_min_m + MAP.h_max_m)  # 4250 m
V_MAX, N_F = 300.0, 8.0  # the paper's UCAV
#: turn radius at v_max and full overload: where the "turn" ramp starts [m]
L_TURN = V_MAX**2 / (G_MPS2 * math.sqrt(N_F**2 - 1.0))
PENALTY = 7.0


def scenario(**task):
    return load_scenario("explorer").replace(task=task) if task else load_scenario("explorer")


# ------------------------------------------------------------------ paper defaults


def test_default_task_is_the_papers():
    assert TaskConfig().is_paper
    assert load_scenario("explorer").task.is_paper
    assert not TaskConfig(terminal_penalty=1.0).is_paper
    assert not TaskConfig(boundary_shaping="turn").is_paper
    assert not TaskConfig(observation="aircraft").is_paper
    f16 = load_scenario("explorer-f16").task
    assert (f16.observation, f16.boundary_shaping) == ("aircraft", "turn")
    assert f16.terminal_penalty > 0


BAD_TASK = [
    ({"observation": "full"}, "task.observation = 'full' is not one of 'paper', 'aircraft'"),
    ({"boundary_shaping": "radius"}, "task.boundary_shaping = 'radius' is not one of 'cycle'"),
    ({"terminal_penalty": -1.0}, "task.terminal_penalty = -1.0 is out of range [0, 1e+06]"),
    ({"terminal_penalty": True}, "task.terminal_penalty = True must be a number"),
    ({"terminal_penalty": math.nan}, "task.terminal_penalty = nan must be finite"),
    ({"penalty": 1.0}, "task: unknown key 'penalty'"),
]


@pytest.mark.parametrize("task, words", BAD_TASK)
def test_bad_task_option_is_one_line(task, words):
    with pytest.raises(ValueError) as exc:
        scenario(**task)
    assert "\n" not in str(exc.value) and words in str(exc.value)


def _fly(env: ExplorerEnv, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out_obs, out_rew = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        out_obs.append(obs)
        out_rew.append(r)
        if term or trunc:
            obs, _ = env.reset()
            out_obs.append(obs)
    return np.array(out_obs), np.array(out_rew)


@pytest.mark.parametrize("boundary", ["clip", "terminate"])
def test_default_task_section_is_bit_identical_to_none(tmp_path, make_env, boundary):
    """A scenario file without ``[task]`` and one with the paper's values written out fly
    bit-identical observations (12 values) and rewards under random actions."""
    body = f'name = "x"\n[map]\nboundary = "{boundary}"\n[episode]\nduration_s = 40.0\n'
    plain = tmp_path / "plain.toml"
    plain.write_text(body)
    full = tmp_path / "full.toml"
    full.write_text(
        body + '[task]\nobservation = "paper"\nterminal_penalty = 0.0\nboundary_shaping = "cycle"\n'
    )
    assert load_scenario(plain).task == load_scenario(full).task == TaskConfig()
    a = _fly(make_env(scenario=plain), 300, seed=3)
    b = _fly(make_env(scenario=full), 300, seed=3)
    assert a[0].shape[1] == OBS_SIZE
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[1].min() < 0  # the faces were reached: the boundary term took part


# ------------------------------------------------------------------ terminal penalty

# 400 m inside the east face, flying at it: out of the map at the 4th step (0.4 s cycles)
EDGE = ([HW - 400.0, 0.0, MID_H], [300.0, 0.0, 0.0])
TARGET = ([0.0, 0.0, MID_H], [300.0, 0.0, 0.0])


def _episode(env, ucav, target=TARGET, action=(0.0, 0.0, 0.0), steps=1000):
    env.reset(seed=0, options={"ucav_state": ucav, "target_state": target})
    rewards = []
    for _ in range(steps):
        _, r, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
        rewards.append(r)
        if term or trunc:
            return np.array(rewards), term, info["episode_metrics"]
    raise AssertionError("episode did not end")


def test_terminal_penalty_on_the_step_that_leaves_the_map(make_env):
    """Kinematic, ``terminate`` rule: the leaving step gets exactly -P more, the others
    nothing; the episode's return and mean reward include it."""
    base = scenario().replace(map={"boundary": "terminate"}, target={"model": "straight"})
    r0, term0, m0 = _episode(make_env(scenario=base), EDGE)
    r1, term1, m1 = _episode(
        make_env(scenario=base.replace(task={"terminal_penalty": PENALTY})), EDGE
    )
    assert term0 and term1 and m1["termination"] == "out_of_bounds"
    assert len(r0) == len(r1) == m1["steps"] >= 2
    assert np.array_equal(r1[:-1], r0[:-1])
    assert r1[-1] == pytest.approx(r0[-1] - PENALTY, abs=1e-12)
    assert m1["episode_return"] == pytest.approx(m0["episode_return"] - PENALTY, abs=1e-9)
    assert m1["episode_return"] == pytest.approx(r1.sum(), abs=1e-9)
    assert m1["mean_reward"] == pytest.approx(m0["mean_reward"] - PENALTY / len(r1), abs=1e-9)


def test_terminal_penalty_on_a_crash_and_a_divergence():
    """The penalty is for every ending the back end reports, not only leaving the map: a
    row that crashes and one that diverges (as JSBSim reports them) lose exactly P on
    that step; a row still flying loses nothing, and the episodes end with those words."""
    from fdm_explorer.config import load_aircraft
    from fdm_explorer.dynamics import Status
    from fdm_explorer.sim.engine import TrackingSim

    ends = {0: Status.CRASHED, 1: Status.DIVERGED}  # row 2 flies on
    rewards, words = [], []
    for penalty in (0.0, PENALTY):
        sc = scenario(terminal_penalty=penalty).replace(target={"model": "straight"})
        sim = TrackingSim(sc, load_aircraft("paper-ucav"), "kinematic", 3)
        fly = sim.ucav.step

        def step_then_end(a_cmd, fly=fly, sim=sim):
            fly(a_cmd)
            for row, status in ends.items():
                sim.ucav.status[row] = status

        sim.ucav.step = step_then_end
        sim.reset(np.random.default_rng(3))
        res = sim.step(np.zeros((3, 3)))
        rewards.append(res.reward)
        words.append({i: m["termination"] for i, m in res.episode_metrics.items()})
    assert words[1] == words[0] == {0: "crashed", 1: "diverged"}
    np.testing.assert_allclose(rewards[1], rewards[0] - [PENALTY, PENALTY, 0.0], atol=1e-12)


def test_no_terminal_penalty_on_time_limit_or_clip(make_env):
    """Truncation by the time limit, and an episode held on a face by the ``clip`` rule,
    are not penalised: every reward is the same as without the penalty."""
    short = {"duration_s": 4.0}
    for boundary, ucav in (("terminate", ([0.0, 0.0, MID_H], [300.0, 0.0, 0.0])), ("clip", EDGE)):
        base = scenario().replace(
            map={"boundary": boundary}, episode=short, target={"model": "straight"}
        )
        r0, term0, _ = _episode(make_env(scenario=base), ucav)
        pen = base.replace(task={"terminal_penalty": PENALTY})
        r1, term1, m1 = _episode(make_env(scenario=pen), ucav)
        assert not term0 and not term1 and m1["termination"] == "time_limit"
        assert np.array_equal(r0, r1)


def test_terminal_penalty_in_the_vector_env():
    """Two rows, one leaving the map: only its leaving step is penalised, in the reward the
    vector env returns (SAME_STEP autoreset) and in its episode metrics."""
    base = scenario().replace(map={"boundary": "terminate"}, target={"model": "straight"})
    ucav = (np.array([EDGE[0], [0.0, 0.0, MID_H]]), np.array([EDGE[1], EDGE[1]]))
    tgt = (np.array([TARGET[0]] * 2), np.array([TARGET[1]] * 2))
    runs = []
    for sc in (base, base.replace(task={"terminal_penalty": PENALTY})):
        venv = ExplorerVectorEnv(num_envs=2, scenario=sc)
        venv.reset(seed=0, options={"ucav_state": ucav, "target_state": tgt})
        rewards, metrics = [], None
        for _ in range(6):
            _, r, term, _, info = venv.step(np.zeros((2, 3), dtype=np.float32))
            rewards.append(r.copy())
            if term[0]:
                metrics = info["episode_metrics"][0]
                assert not term[1]
        venv.close()
        runs.append((np.array(rewards), metrics))
    (r0, m0), (r1, m1) = runs
    leave = int(m1["steps"]) - 1
    diff = r1 - r0
    expect = np.zeros_like(diff)
    expect[leave, 0] = -PENALTY
    np.testing.assert_allclose(diff, expect, atol=1e-12)
    assert m1["episode_return"] == pytest.approx(m0["episode_return"] - PENALTY, abs=1e-9)


@pytest.mark.jsbsim
def test_terminal_penalty_jsbsim_leaving_the_map(make_env):
    """The F-16 on JSBSim flown out of the map: its leaving step gets -P more."""
    base = scenario().replace(
        episode={"duration_s": 8.0}, target={"model": "straight"}, map={"boundary": "terminate"}
    )
    ucav = ([HW - 300.0, 0.0, MID_H], [250.0, 0.0, 0.0])
    runs = [
        _episode(make_env(scenario=sc, dynamics="jsbsim"), ucav, steps=20)
        for sc in (base, base.replace(task={"terminal_penalty": PENALTY}))
    ]
    (r0, _, _), (r1, term1, m1) = runs
    assert term1 and m1["termination"] == "out_of_bounds"
    assert len(r0) == len(r1)
    np.testing.assert_allclose(r1[:-1], r0[:-1], atol=1e-9)
    assert r1[-1] == pytest.approx(r0[-1] - PENALTY, abs=1e-6)


# ------------------------------------------------------------------ turn shaping


def turn_task(n: int = 1, shaping: str = "turn") -> TrackingTask:
    return TrackingTask(
        MAP,
        v_max_mps=V_MAX,
        target_speed_mps=300.0,
        capture_distance_m=3000.0,
        tau_s=0.4,
        n=n,
        options=TaskConfig(boundary_shaping=shaping),
        n_f=N_F,
        n_g=8.0,
    )


#: per face (x+, x-, y+, y-, floor, ceiling): the outward normal and a direction along it
FACES = {
    "x+": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "x-": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "y+": ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
    "y-": ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
    "floor": ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
    "ceiling": ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
}


def at_face(face: str, s: float) -> np.ndarray:
    """A point ``s`` inside ``face``, far from the five others."""
    normal = np.array(FACES[face][0])
    centre = np.array([0.0, 0.0, MID_H])
    reach = HW if face[0] in "xy" else 0.5 * (MAP.h_max_m - MAP.h_min_m)
    return centre + normal * (reach - s)


def cost(
    face: str, s: float, direction: str, speed: float = V_MAX, shaping: str = "turn"
) -> tuple[float, float]:
    """The boundary cost (>= 0) at ``s`` from ``face`` flying ``toward``/``away``/``along``
    it: (from :meth:`TrackingTask.boundary_term`, from the reward kernel)."""
    normal, along = (np.array(v) for v in FACES[face])
    vel = {"toward": normal, "away": -normal, "along": along}[direction] * speed
    pos = at_face(face, s)[None, :]
    t = turn_task(shaping=shaping)
    # the target on the UCAV: the distance term is exactly 1, the rest is the boundary cost
    _, _, _, reward = t.observe(pos, vel[None, :], pos.copy(), vel[None, :])
    return float(-t.boundary_term(pos, vel[None, :])[0]), float(1.0 - reward[0])


@pytest.mark.parametrize("face", FACES)
def test_turn_shaping_each_face(face):
    """Each face responds: no cost far from it in any direction; flying along it the cost
    starts at the turn radius L; flying at it costs more than flying away at the same
    distance; flying away beyond L costs nothing; kernel and boundary_term agree."""

    def c(s, d):
        a, b = cost(face, s, d)
        assert a == pytest.approx(b, abs=1e-12)
        return a

    for d in ("toward", "away", "along"):
        assert c(2.01 * L_TURN, d) == 0.0
        assert c(0.0, d) == pytest.approx(1.0)  # on the face: full cost
    assert c(1.01 * L_TURN, "along") == 0.0
    assert 0.0 < c(0.99 * L_TURN, "along") < 0.05
    assert c(0.5 * L_TURN, "along") == pytest.approx(0.5, abs=0.01)
    for s in (0.3 * L_TURN, 0.8 * L_TURN, 1.2 * L_TURN, 1.9 * L_TURN):
        assert c(s, "toward") > c(s, "away"), s
    assert c(1.5 * L_TURN, "toward") > 0.0
    assert c(1.01 * L_TURN, "away") == 0.0
    assert c(0.5 * L_TURN, "away") == c(0.5 * L_TURN, "along")  # neither needs to turn


def test_turn_shaping_slower_needs_less_room():
    """Flying at a face slower (a tighter turn) costs less at the same distance, and flying
    at a face at 45 degrees costs between flying along and flying straight at it."""
    s = 1.5 * L_TURN
    assert cost("x+", s, "toward", speed=200.0)[0] < cost("x+", s, "toward")[0]
    s = 1.1 * L_TURN  # 45 degrees: the cost starts at L (2 - 1 / sqrt(2)) ~ 1.29 L
    t = turn_task()
    pos = at_face("x+", s)[None, :]
    diag = np.array([[V_MAX / math.sqrt(2), V_MAX / math.sqrt(2), 0.0]])
    mid = -t.boundary_term(pos, diag)[0]
    assert cost("x+", s, "along")[0] < mid < cost("x+", s, "toward")[0]


def test_turn_shaping_ramp_is_the_level_turn_radius_at_a_small_load_factor():
    """At n_f = 2 the ramp is the radius of a level turn at full overload, v^2 / (g
    tan(phi)) with the bank angle phi = acos(1 / n_f) (2.4 km at 200 m/s, under the 3.75
    km to the floor and the ceiling), not v^2 / (g n_f) (2.0 km): at n_f = 8 the two differ
    by 0.8 %, here by 15 %. Flying along the
    face the cost is ``1 - s / R``; flying straight at it, with R to turn away first,
    ``1 - (s - R) / R``."""
    n_f, v = 2.0, 200.0
    radius = v**2 / (G_MPS2 * math.tan(math.acos(1.0 / n_f)))
    t = TrackingTask(
        MAP,
        v_max_mps=v,
        target_speed_mps=v,
        capture_distance_m=3000.0,
        tau_s=0.4,
        n=1,
        options=TaskConfig(boundary_shaping="turn"),
        n_f=n_f,
        n_g=8.0,
    )
    along, toward = np.array([[0.0, v, 0.0]]), np.array([[v, 0.0, 0.0]])
    for frac in (0.2, 0.5, 0.9):
        pos = at_face("x+", frac * radius)[None, :]
        assert -t.boundary_term(pos, along)[0] == pytest.approx(1.0 - frac, abs=1e-9)
        pos = at_face("x+", (1.0 + frac) * radius)[None, :]
        assert -t.boundary_term(pos, toward)[0] == pytest.approx(1.0 - frac, abs=1e-9)
    assert -t.boundary_term(at_face("x+", 1.001 * radius)[None, :], along)[0] == 0.0


def test_turn_shaping_far_from_every_face_is_zero():
    """The map's centre is over 2 L from every face: no cost in any direction."""
    rng = np.random.default_rng(1)
    vel = rng.normal(size=(64, 3))
    vel *= V_MAX / np.linalg.norm(vel, axis=1, keepdims=True)
    pos = np.tile([0.0, 0.0, MID_H], (64, 1))
    assert (turn_task(64).boundary_term(pos, vel) == 0.0).all()


xy = st.floats(-HW - 500, HW + 500, allow_nan=False)
hh = st.floats(MAP.h_min_m - 500, MAP.h_max_m + 500, allow_nan=False)
vc = st.floats(-450.0, 450.0, allow_nan=False)


@given(st.tuples(xy, xy, hh), st.tuples(vc, vc, vc))
def test_turn_kernel_agrees_with_boundary_term(pos, vel):
    """The reward kernel's ``turn`` cost equals ``boundary_term(pos, vel)``; the ``cycle``
    cost is the paper's ramp over one cycle of travel, whatever the velocity."""
    p, v = np.array([pos]), np.array([vel])
    for shaping in ("turn", "cycle"):
        t = turn_task(shaping=shaping)
        _, _, _, reward = t.observe(p, v, p.copy(), v)
        assert 1.0 - reward[0] == pytest.approx(-t.boundary_term(p, v)[0], abs=1e-9)
    ramp = V_MAX * 0.4
    paper = np.clip(1.0 - turn_task(shaping="cycle").face_distances(p)[0] / ramp, 0, 1).sum()
    t = turn_task(shaping="cycle")
    assert -t.boundary_term(p)[0] == pytest.approx(paper, abs=1e-12)
    assert -t.boundary_term(p, v)[0] == pytest.approx(paper, abs=1e-12)


def test_turn_shaping_through_the_env(make_env):
    """The env's reward uses the scenario's shaping: flying along a face 0.5 L inside it
    costs ~0.5 with ``turn``, nothing with ``cycle`` (its ramp is 120 m)."""
    ucav = (at_face("y+", 0.5 * L_TURN), [300.0, 0.0, 0.0])
    tgt = (ucav[0] + [500.0, 0.0, 0.0], [300.0, 0.0, 0.0])
    rew = {}
    for shaping in ("cycle", "turn"):
        sc = scenario(boundary_shaping=shaping).replace(target={"model": "straight"})
        env = make_env(scenario=sc)
        env.reset(seed=0, options={"ucav_state": ucav, "target_state": tgt})
        rew[shaping] = env.step(np.zeros(3, dtype=np.float32))[1]
    assert rew["cycle"] - rew["turn"] == pytest.approx(0.5, abs=0.01)


# ------------------------------------------------------------------ aircraft observation


@pytest.fixture(scope="module")
def odd_ucav(tmp_path_factory) -> str:
    """A point mass with other limits than the shipped profiles' 8 g (n_f 5, n_g 3)."""
    path = tmp_path_factory.mktemp("aircraft") / "odd-ucav.toml"
    path.write_text(
        'name = "odd-ucav"\nn_f = 5.0\nn_g = 3.0\nv_max_mps = 300.0\n'
        "v_min_mps = 100.0\ninitial_speed_mps = 250.0\n"
    )
    return str(path)


def aircraft_env(make_env, **kw):
    sc = scenario(observation="aircraft").replace(target={"model": "straight"})
    return make_env(scenario=sc, **kw)


def _speed_term(speed: float, profile) -> float:
    return 2.0 * (speed - profile.v_min_mps) / (profile.v_max_mps - profile.v_min_mps) - 1.0


@pytest.mark.parametrize(
    "dynamics, climb_deg, odd",
    [
        ("kinematic", 0.0, False),
        ("jsbsim", 0.0, False),
        ("kinematic", 30.0, False),
        ("kinematic", -20.0, False),
        ("kinematic", 30.0, True),
    ],
)
def test_aircraft_observation_at_the_start(make_env, dynamics, climb_deg, odd, odd_ucav):
    """Straight flight at the start (no acceleration yet): the specific force is 1 g up,
    i.e. g cos(gamma) normal and g sin(gamma) tangential on a climb angle gamma (the
    thrust minus drag that holds the speed), none lateral; and no action yet."""
    env = aircraft_env(make_env, dynamics=dynamics, aircraft=odd_ucav if odd else None)
    assert env.observation_space.shape == (OBS_SIZE_AIRCRAFT,)
    speed, gam = 250.0, math.radians(climb_deg)
    vel = [0.0, speed * math.cos(gam), speed * math.sin(gam)]
    obs, _ = env.reset(
        seed=0, options={"ucav_state": ([0.0, 0.0, MID_H], vel), "target_state": TARGET}
    )
    p = env.profile
    want = [0.0, math.cos(gam) / p.n_f, math.sin(gam) / p.n_g, _speed_term(speed, p), 0.0, 0.0, 0.0]
    np.testing.assert_allclose(obs[12:], want, atol=1e-6)


@pytest.mark.parametrize("n", [2.0, 4.0])
@pytest.mark.parametrize("right", [True, False])
@pytest.mark.parametrize("odd", [False, True], ids=["paper-ucav", "odd-ucav"])
def test_aircraft_observation_level_turn(make_env, n, right, odd, odd_ucav):
    """A kinematic steady level turn at load factor ``n``: the specific force is the
    centripetal g sqrt(n^2 - 1) toward the turn's centre (right positive) plus 1 g up,
    so (12, 13) = (+-sqrt(n^2 - 1), 1) / n_f; no tangential force."""
    env = aircraft_env(make_env, aircraft=odd_ucav if odd else None)
    n_f = env.profile.n_f
    lat = math.sqrt(n**2 - 1.0) / math.sqrt(n_f**2 - 1.0)  # fraction of the lateral bound
    action = np.array([lat if right else -lat, 0.0, 0.0], dtype=np.float32)
    env.reset(
        seed=0,
        options={"ucav_state": ([0.0, 0.0, MID_H], [300.0, 0.0, 0.0]), "target_state": TARGET},
    )
    for _ in range(5):
        v0 = env.state()["ucav_vel_mps"]
        obs, *_ = env.step(action)
        v1 = env.state()["ucav_vel_mps"]
        turn_z = np.cross(v0, v1)[2]
        assert (turn_z < 0) == right  # clockwise seen from above: a right turn
        assert abs(v1[2]) < 1e-9  # level
        sign = 1.0 if right else -1.0
        assert obs[12] == pytest.approx(sign * math.sqrt(n**2 - 1.0) / n_f, rel=0.02)
        assert obs[13] == pytest.approx(1.0 / n_f, rel=0.02)
        # tangential under 5 % of the load (a cycle of constant ENU acceleration flies a
        # chord: the speed clamp takes back a little)
        assert abs(obs[14]) * env.profile.n_g < 0.05 * n
        np.testing.assert_array_equal(obs[16:], action)


def test_aircraft_observation_climb_and_acceleration(make_env):
    """Pulling up from level flight adds to the normal force; accelerating along the
    velocity gives a positive tangential force (with 1 g along it when climbing
    vertically it would be more)."""
    env = aircraft_env(make_env)
    start = {"ucav_state": ([0.0, 0.0, MID_H], [250.0, 0.0, 0.0]), "target_state": TARGET}
    env.reset(seed=0, options=start)
    obs, *_ = env.step(np.array([0.0, 0.0, 0.5], dtype=np.float32))
    assert obs[13] > 1.5 / env.profile.n_f and abs(obs[12]) < 1e-6
    env.reset(seed=0, options=start)
    obs, *_ = env.step(np.array([0.0, 0.5, 0.0], dtype=np.float32))
    assert obs[14] > 0.2 and abs(obs[12]) < 1e-6
    env.reset(seed=0, options=start)
    obs, *_ = env.step(np.array([0.0, -0.5, 0.0], dtype=np.float32))
    assert obs[14] < -0.2


def test_aircraft_observation_bounded_and_echoes_the_action(make_env):
    """Random actions (with the faces' clip rule reached): the 7 values stay in [-1, 1],
    the last 3 are the clipped action, and a reset puts them back to 0."""
    env = aircraft_env(make_env)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    seen = []
    for _ in range(400):
        action = rng.uniform(-1.3, 1.3, 3).astype(np.float32)
        obs, _, term, trunc, _ = env.step(action)
        assert obs.shape == (OBS_SIZE_AIRCRAFT,)
        assert np.isfinite(obs).all() and (np.abs(obs[12:]) <= 1.0).all()
        np.testing.assert_array_equal(obs[16:], np.clip(action, -1, 1))
        seen.append(obs[12:16])
        if term or trunc:
            obs, _ = env.reset()
            assert (obs[16:] == 0).all()
    seen = np.array(seen)
    assert seen.std(axis=0).min() > 0.05  # the values move
    obs, _ = env.reset()
    assert (obs[16:] == 0).all()


def test_aircraft_observation_vector_env_partial_reset():
    """Vector env: a partial reset zeroes the last action of the reset rows only."""
    sc = scenario(observation="aircraft")
    venv = ExplorerVectorEnv(num_envs=3, scenario=sc)
    venv.reset(seed=0)
    actions = np.array([[0.5, -0.25, 0.75], [-1.0, 1.0, 0.0], [0.1, 0.2, 0.3]], np.float32)
    obs, *_ = venv.step(actions)
    np.testing.assert_array_equal(obs[:, 16:], actions)
    mask = np.array([False, True, False])
    obs, _ = venv.reset(options={"reset_mask": mask})
    assert (obs[1, 16:] == 0).all()
    np.testing.assert_array_equal(obs[~mask, 16:], actions[~mask])
    venv.close()


@pytest.mark.jsbsim
@pytest.mark.parametrize("lateral", [0.4, -0.4])
def test_aircraft_observation_jsbsim_level_turn(make_env, lateral):
    """The F-16 on JSBSim held in a level turn (right for a positive lateral action): after
    4 s its lateral value has the point mass's sign and, the autopilot having rolled and
    pulled, about its size (lateral * sqrt(n_f^2 - 1) / n_f), with a normal value above
    1 g's."""
    sc = load_scenario("explorer-f16").replace(
        episode={"duration_s": 8.0}, target={"model": "straight"}
    )
    env = make_env(scenario=sc, dynamics="jsbsim")
    env.reset(
        seed=0,
        options={"ucav_state": ([0.0, 0.0, MID_H], [250.0, 0.0, 0.0]), "target_state": TARGET},
    )
    action = np.array([lateral, 0.0, 0.0], dtype=np.float32)
    v0 = env.state()["ucav_vel_mps"]
    for _ in range(10):
        obs, *_ = env.step(action)
    v1 = env.state()["ucav_vel_mps"]
    n_f = env.profile.n_f
    assert (np.cross(v0, v1)[2] < 0) == (lateral > 0)  # clockwise from above: right
    assert obs[12] == pytest.approx(lateral * math.sqrt(n_f**2 - 1.0) / n_f, abs=0.05)
    assert obs[13] > 1.0 / n_f
    np.testing.assert_array_equal(obs[16:], action)
