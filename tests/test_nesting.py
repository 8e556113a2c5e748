"""Episodes nest (SPEC §7, issue 25 item 2): episode i of seed s is the same whatever else
is flown beside it (episode count, chunk, workers), in the evaluation and in the vector
envs (Gymnasium's seeding: sub-environment j of reset(seed=s) is ExplorerEnv's
reset(seed=s + j)); and the per-episode CSV that shows it (item 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_cli

from fdm_explorer.config import load_scenario
from fdm_explorer.envs.explorer import ExplorerEnv
from fdm_explorer.envs.parallel import ParallelVectorEnv
from fdm_explorer.envs.vector import ExplorerVectorEnv
from fdm_explorer.evaluation import per_episode
from fdm_explorer.evaluation.runner import PolicySource, resolve, run_episodes

SCENARIOS = Path(__file__).resolve().parents[1] / "fdm_explorer" / "scenarios"


def short_f16(tmp_path: Path, duration_s: float = 8.0) -> str:
    """explorer-f16 with short episodes, as a user's scenario file."""
    text = (SCENARIOS / "explorer-f16.toml").read_text()
    text = text.replace('name = "explorer-f16"', 'name = "short-f16"')
    path = tmp_path / "short-f16.toml"
    path.write_text(text + f"\n[episode]\nduration_s = {duration_s}\n")
    return str(path)


def per_episode_rows(tmp_path: Path, name: str, args: list[str]) -> list[str]:
    out = tmp_path / f"{name}.csv"
    rc, _, err = run_cli(["evaluate", *args, "--per-episode", str(out), "--json"])
    assert rc == 0, err
    return out.read_text().splitlines()


@pytest.mark.parametrize("target", ["random", "mixture"])
def test_the_first_episodes_of_a_longer_run_are_the_shorter_run_kinematic(tmp_path, target):
    """evaluate --episodes 10 is the first 10 rows of --episodes 25 --workers 2, row for
    row, with a random target and a random policy (every stream drawn per episode)."""
    common = ["--policy", "random", "--level", "3", "--target", target, "--seed", "11"]
    short = per_episode_rows(tmp_path, "a", [*common, "--episodes", "10"])
    long = per_episode_rows(tmp_path, "b", [*common, "--episodes", "25", "--workers", "2"])
    assert len(short) == 11 and len(long) == 26
    assert short == long[:11]
    assert len(set(long[1:])) == 25  # (the episodes differ from one another)


@pytest.mark.slow
def test_the_first_episodes_of_a_longer_run_are_the_shorter_run_jsbsim(tmp_path):
    """The same on JSBSim, where 25 episodes are 4 chunks flown by 2 worker processes."""
    common = [
        "--policy",
        "random",
        "--dynamics",
        "jsbsim",
        "--scenario",
        short_f16(tmp_path),
        "--seed",
        "5",
    ]
    short = per_episode_rows(tmp_path, "a", [*common, "--episodes", "10", "--workers", "1"])
    long = per_episode_rows(tmp_path, "b", [*common, "--episodes", "25", "--workers", "2"])
    assert short == long[:11]


def test_an_episode_does_not_depend_on_its_chunk():
    """run_episodes with chunks of 3 and of 1024 flies the same episodes (metrics equal),
    and episode i of a run of 7 is episode i of a run of 20."""
    sc, prof = resolve("kinematic", level=1, target="random")
    src = PolicySource(baseline="uniform", seed=4)
    big, _ = run_episodes(src, sc, prof, "kinematic", 20, 4)
    small, _ = run_episodes(src, sc, prof, "kinematic", 20, 4, chunk=3)
    few, _ = run_episodes(src, sc, prof, "kinematic", 7, 4)
    assert big == small
    assert few == big[:7]
    other, _ = run_episodes(PolicySource(baseline="uniform", seed=5), sc, prof, "kinematic", 7, 5)
    assert other != few  # another seed, other episodes


def test_vector_sub_environment_j_flies_the_single_env_seeded_s_plus_j():
    """Gymnasium's rule: sub-environment j of ExplorerVectorEnv.reset(seed=s) flies what
    ExplorerEnv.reset(seed=s + j) flies, into its next episodes (its own generator)."""
    sc = load_scenario("explorer").replace(episode={"duration_s": 2.0})
    n, s = 3, 40
    vec = ExplorerVectorEnv(num_envs=n, scenario=sc, level=3)
    singles = [ExplorerEnv(scenario=sc, level=3) for _ in range(n)]
    obs, _ = vec.reset(seed=s)
    for j, env in enumerate(singles):
        o, _ = env.reset(seed=s + j)
        np.testing.assert_array_equal(obs[j], o)
    rng = np.random.default_rng(0)
    for _ in range(12):  # 5 steps an episode: two autoresets each
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        obs, reward, term, trunc, _ = vec.step(a)
        for j, env in enumerate(singles):
            o, r, te, tr, _ = env.step(a[j])
            if te or tr:
                o, _ = env.reset()  # the vector env's same-step autoreset
            np.testing.assert_array_equal(obs[j], o)
            assert reward[j] == r
    vec.close()


def test_workers_do_not_change_a_vector_envs_episodes():
    """A ParallelVectorEnv of 2 workers flies the in-process ExplorerVectorEnv's episodes."""
    sc = load_scenario("explorer").replace(episode={"duration_s": 2.0})
    par = ParallelVectorEnv(4, workers=2, scenario=sc)
    one = ExplorerVectorEnv(num_envs=4, scenario=sc)
    try:
        np.testing.assert_array_equal(par.reset(seed=9)[0], one.reset(seed=9)[0])
        a = np.full((4, 3), 0.5, dtype=np.float32)
        for _ in range(8):
            np.testing.assert_array_equal(par.step(a)[0], one.step(a)[0])
        assert par.get_rng_state() == one.get_rng_state()
    finally:
        par.close()
        one.close()


def test_per_episode_csv_columns_average_to_the_summary(tmp_path):
    """The CSV's columns are the summary's figures: means (captured rows for the hold ratio
    and the time to capture), the largest |nz|, and the worst episode's index."""
    out = tmp_path / "p.csv"
    rc, text, err = run_cli(
        [
            "evaluate",
            "--policy",
            "pursuit",
            "--level",
            "2",
            "--episodes",
            "60",
            "--seed",
            "3",
            "--per-episode",
            str(out),
            "--json",
        ]
    )
    assert rc == 0, err
    import json

    s = json.loads(text)
    assert "per_episode" not in s
    rows = per_episode.read(out)
    assert [r["episode"] for r in rows] == list(range(60))
    assert {r["policy"] for r in rows} == {"pursuit"} and {r["seed"] for r in rows} == {3}

    def mean(key, where=lambda r: True):
        return float(np.mean([r[key] for r in rows if where(r)]))

    assert s["capture_rate"] == pytest.approx(mean("captured"), abs=1e-12)
    assert s["tracking_success_rate"] == pytest.approx(mean("tracking_success"), abs=1e-12)
    assert s["mar"] == pytest.approx(mean("mean_reward"), rel=1e-12)
    assert s["episode_return"] == pytest.approx(mean("episode_return"), rel=1e-12)
    assert s["mean_distance_m"] == pytest.approx(mean("mean_distance_m"), rel=1e-12)
    assert s["hold_ratio"] == pytest.approx(mean("hold_ratio", lambda r: r["captured"]))
    assert s["time_to_capture_s"] == pytest.approx(
        mean("time_to_capture_s", lambda r: r["captured"])
    )
    assert s["nz_max_abs"] == max(r["nz_max_abs"] for r in rows)
    worst = max(rows, key=lambda r: r["nz_max_abs"])
    assert s["nz_max_abs_episode"] == worst["episode"]
    terms = {}
    for r in rows:
        terms[r["termination"]] = terms.get(r["termination"], 0) + 1
    assert s["terminations"] == terms


def test_baselines_write_every_policy_on_the_same_episodes(tmp_path):
    out = tmp_path / "b.csv"
    rc, _, err = run_cli(
        [
            "baselines",
            "--level",
            "1",
            "--episodes",
            "5",
            "--seed",
            "2",
            "--per-episode",
            str(out),
            "--json",
        ]
    )
    assert rc == 0, err
    rows = per_episode.read(out)
    from fdm_explorer.policies.baselines import BASELINES

    assert [r["policy"] for r in rows] == [p for p in BASELINES for _ in range(5)]
    assert [r["episode"] for r in rows] == list(range(5)) * len(BASELINES)


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--per-episode", "{tmp}/no/such/folder/p.csv"], "create it first"),
        (["--per-episode", "{tmp}/p.txt"], "name a .csv file"),
        (["--per-episode", "{tmp}"], "is a directory"),
        (["--per-episode", "{tmp}/x.csv", "--acmi", "{tmp}/x.csv"], "name the same file"),
        (
            ["--per-episode", "{tmp}/link.csv", "--scenario", "{tmp}/s.toml"],
            "is the file of --scenario",
        ),
        (
            ["--per-episode", "{tmp}/hard.csv", "--scenario", "{tmp}/s.toml"],
            "is the file of --scenario",
        ),
    ],
)
def test_a_bad_per_episode_path_is_refused_before_anything_flies(tmp_path, extra, words):
    """Refused in one line (exit 2), nothing written, nothing flown; an output that is a
    symbolic or hard link to an input is that input."""
    import os

    args = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    scenario = tmp_path / "s.toml"
    scenario.write_text((SCENARIOS / "explorer.toml").read_text())
    (tmp_path / "link.csv").symlink_to(scenario)
    os.link(scenario, tmp_path / "hard.csv")
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, out, err = run_cli(["evaluate", "--policy", "pursuit", "--episodes", "3", *args])
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_the_native_vector_env_flies_what_gymnasiums_sync_vector_env_flies():
    """gym.make_vec's native batch and Gymnasium's own SyncVectorEnv of single envs, seeded
    alike, give the same observations and rewards (Gymnasium's seeding rule, exactly)."""
    import gymnasium as gym

    import fdm_explorer  # noqa: F401 (registers the id)

    kw = {"level": 1, "target": "random"}
    native = gym.make_vec("fdm_explorer/Explorer-v0", num_envs=3, **kw)
    sync = gym.make_vec("fdm_explorer/Explorer-v0", num_envs=3, vectorization_mode="sync", **kw)
    try:
        np.testing.assert_array_equal(native.reset(seed=123)[0], sync.reset(seed=123)[0])
        a = np.tile(np.array([0.3, 1.0, -0.2], dtype=np.float32), (3, 1))
        for _ in range(20):
            got, want = native.step(a), sync.step(a)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
    finally:
        native.close()
        sync.close()
