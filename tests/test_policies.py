"""Guidance baselines: the action contract, and pursuit beating the random reference."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.command import AccelerationCommand
from fdm_explorer.evaluate import resolve, run_episodes
from fdm_explorer.metrics import summarize
from fdm_explorer.policies import BASELINES, make_baseline
from fdm_explorer.task import OBS_SIZE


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
    obs[9] = 1.0    # east at v_max
    obs[1] = 0.2    # target 3 km north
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
        eps, _ = run_episodes(make_baseline(name, sc, prof, seed=1), sc, prof, "kinematic",
                              50, seed=11)
        rates[name] = summarize(eps)
    assert rates["pursuit"]["capture_rate"] > 0.5
    assert rates["pursuit"]["capture_rate"] > rates["random"]["capture_rate"]
    assert rates["pursuit"]["mean_distance_m"] < rates["random"]["mean_distance_m"]
    assert rates["pursuit"]["tracking_success_rate"] > rates["random"]["tracking_success_rate"]
    assert rates["pursuit"]["bha_mean"] < min(0.5, rates["random"]["bha_mean"])  # toward it
