"""The JSBSim fast reset (cached cell trims + Newton steps) against JSBSim's full trim.

The tolerance (docs/jsbsim.md, "Cheap resets"): from the same start, the fast reset puts
the aircraft at the same position and speed as drawn, trimmed (every residual acceleration
within JSBSim's own trim tolerance), and the episode that follows under the same commands
stays within ``POS_TOL_M`` / ``VEL_TOL_MPS`` / ``NZ_TOL_G`` of the full trim's over
``STEPS`` agent steps (40 s), with the same statuses. Why that much: both starts are
trimmed only to a tolerance; the full trim leaves residual accelerations up to ~2e-4 ft/s^2
(and its lateral axes where its search stops), the fast path 1e-4 or less, so the two
differ by ~1e-4 m/s^2 of unbalanced acceleration, ~0.1 m over 40 s (0.5 a t^2), which
harsh random commands (bang-bang throttle) amplify a few times; measured worst over these
starts 0.12 m, 0.005 m/s, 0.0025 g.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("jsbsim")

from fdm_explorer.config import OriginConfig, load_aircraft  # noqa: E402
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics  # noqa: E402

TAU_S = 0.4
STEPS = 100  # agent steps (40 s)
POS_TOL_M = 0.5
VEL_TOL_MPS = 0.05
NZ_TOL_G = 0.02
#: JSBSim's trim tolerances (FGTrimAxis): translational [ft/s^2], rotational [rad/s^2].
ACCELERATIONS = {
    "accelerations/udot-ft_sec2": 1e-3,
    "accelerations/vdot-ft_sec2": 1e-3,
    "accelerations/wdot-ft_sec2": 1e-3,
    "accelerations/pdot-rad_sec2": 1e-4,
    "accelerations/qdot-rad_sec2": 1e-4,
    "accelerations/rdot-rad_sec2": 1e-4,
}


@pytest.fixture(scope="module")
def profile():
    return load_aircraft("f16")


@pytest.fixture(scope="module")
def pair(profile):
    return (
        JsbsimDynamics(1, TAU_S, profile, OriginConfig()),
        JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True),
    )


def starts(n: int, seed: int = 5):
    """Random starts over the F-16 band: level and climbing/diving, 250 m/s and others,
    and for each a random command sequence (gentle or harsh)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        h = rng.uniform(2000, 6500)
        hd = rng.uniform(-np.pi, np.pi)
        g = rng.choice([0.0, rng.uniform(-0.2, 0.2)])
        v = rng.choice([250.0, rng.uniform(150, 380)])
        pos = np.array([[rng.uniform(-8000, 8000), rng.uniform(-8000, 8000), h]])
        vel = v * np.array([[math.cos(g) * math.cos(hd), math.cos(g) * math.sin(hd), math.sin(g)]])
        cmds = rng.uniform(-30, 30, size=(STEPS, 1, 3)) * rng.choice([0.1, 1.0])
        yield pos, vel, cmds


def test_fast_reset_flies_the_full_trims_episode(pair):
    full, fast = pair
    before = fast._trim_cache.fast
    n_trimmed = 0
    for pos, vel, cmds in starts(8):
        full.reset(pos, vel)
        fast.reset(pos, vel)
        assert fast.trimmed[0] == full.trimmed[0]
        # the start as drawn: the same position, the drawn speed
        np.testing.assert_array_equal(fast.pos_m, full.pos_m)
        assert np.linalg.norm(fast.vel_mps[0]) == pytest.approx(np.linalg.norm(vel), rel=1e-9)
        if full.trimmed[0]:
            n_trimmed += 1
            for prop, tol in ACCELERATIONS.items():
                assert abs(fast.property_value(0, prop)) <= tol, prop
        for k in range(STEPS):
            full.step(cmds[k])
            fast.step(cmds[k])
            assert fast.status[0] == full.status[0]
            assert np.abs(fast.pos_m - full.pos_m).max() <= POS_TOL_M, k
            assert np.abs(fast.vel_mps - full.vel_mps).max() <= VEL_TOL_MPS, k
            assert abs(fast.nz[0] - full.nz[0]) <= NZ_TOL_G, k
            if full.status[0]:
                break
    assert n_trimmed >= 6
    assert fast._trim_cache.fast - before == n_trimmed  # the fast path flew them


def test_fast_reset_does_not_depend_on_what_was_flown_or_cached_before(profile):
    pos = np.array([[1200.0, -300.0, 4321.0]])
    vel = np.array([[200.0, 150.0, 0.0]])
    fresh = JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True)
    used = JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True)
    # another cell, then another start of the same cell (filling it) flown for a while
    for p, v in (
        (np.array([[0.0, 0.0, 2600.0]]), np.array([[0.0, 300.0, 0.0]])),
        (np.array([[-5000.0, 800.0, 4310.0]]), np.array([[-150.0, -200.0, 0.0]])),
    ):
        used.reset(p, v)
        for _ in range(20):
            used.step(np.array([[20.0, -10.0, 5.0]]))
    used.reset(pos, vel)
    fresh.reset(pos, vel)
    for _ in range(10):
        np.testing.assert_array_equal(used.pos_m, fresh.pos_m)
        np.testing.assert_array_equal(used.vel_mps, fresh.vel_mps)
        used.step(np.array([[5.0, 5.0, 0.0]]))
        fresh.step(np.array([[5.0, 5.0, 0.0]]))


def test_start_without_a_cell_trim_takes_the_full_trim(profile):
    """A start whose cell node is below ground contact: the full trim, bit for bit."""
    pos, vel = np.array([[0.0, 0.0, 40.0]]), np.array([[250.0, 0.0, 0.0]])
    full = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    fast = JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True)
    full.reset(pos, vel)
    fast.reset(pos, vel)
    assert (fast._trim_cache.fast, fast._trim_cache.full) == (0, 1)
    for _ in range(5):
        np.testing.assert_array_equal(fast.pos_m, full.pos_m)
        np.testing.assert_array_equal(fast.vel_mps, full.vel_mps)
        full.step(np.zeros((1, 3)))
        fast.step(np.zeros((1, 3)))


def test_vector_env_fast_reset_same_episodes():
    from fdm_explorer.envs.vector import ExplorerVectorEnv

    envs = [
        ExplorerVectorEnv(num_envs=2, dynamics="jsbsim", scenario="explorer-f16", fast_reset=fast)
        for fast in (False, True)
    ]
    assert not envs[0].sim.ucav.fast_reset and envs[1].sim.ucav.fast_reset
    obs = [env.reset(seed=3)[0] for env in envs]
    np.testing.assert_allclose(obs[1], obs[0], rtol=0, atol=1e-4)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(40, 2, 3)).astype(np.float32)
    for a in actions:
        out = [env.step(a) for env in envs]
        np.testing.assert_array_equal(out[1][2], out[0][2])  # terminated
        np.testing.assert_allclose(out[1][0], out[0][0], rtol=0, atol=1e-2)
    assert envs[1].sim.ucav._trim_cache.fast >= 2
    for env in envs:
        env.close()
