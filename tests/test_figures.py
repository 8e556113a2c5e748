"""Figures of a training run directory: every figure from a tiny run is a valid, non-empty
PNG; the run's configuration, episodes and model are read as ``train`` writes them, and
anything missing or broken is one line before anything is drawn."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np
import pytest
import tomli_w
from stable_baselines3 import SAC

import fdm_explorer  # noqa: F401  (registers the env)
from fdm_explorer.cli import main
from fdm_explorer.config import load_scenario
from fdm_explorer.evaluation.runner import Trajectory, evaluate, resolve, run_episodes
from fdm_explorer.policies.baselines import make_baseline
from fdm_explorer.reports import figures
from fdm_explorer.reports.figures import (
    FIGURES,
    plot_run,
    read_episodes,
    run_model_path,
    run_scenario,
)
from fdm_explorer.reports.plots import capture_instant, map_view_figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SHORT = 'name = "short"\n[episode]\nduration_s = 8.0\n'  # 20 steps at level 3
TRAIN_SEED = 2**32  # training episodes fly seeds >= 2**32


def make_run(root: Path, n_episodes: int, *, best: bool = True) -> Path:
    """A run directory in the format ``fdm-explorer train`` writes (config.toml with SAC's
    ``tau`` beside the scenario keys, episodes.jsonl from real short episodes, the model
    files and a checkpoint), of a tiny untrained SAC agent."""
    run = root / "run"
    run.mkdir(parents=True)
    scenario = root / "short.toml"
    scenario.write_text(SHORT)
    cfg = {
        "dynamics": "kinematic",
        "level": 3,
        "scenario": str(scenario),
        "seed": 0,
        "steps": 1800,
        "n_envs": 4,
        "learning_rate": 1e-3,
        "buffer_size": 1000,
        "learning_starts": 0,
        "batch_size": 16,
        "tau": 0.005,
        "gamma": 0.99,
        "train_freq": 1,
        "gradient_steps": 2,
        "ent_coef": "auto",
        "net_arch": [8, 8],
        "activation": "relu",
        "eval_every": 900,
        "eval_episodes": 4,
    }
    (run / "config.toml").write_text(
        "# fdm-explorer training configuration, resolved\n"
        + tomli_w.dumps(cfg)
        + "# unset (the scenario's value / derived): target, boundary, aircraft, cycle_s\n"
    )
    (run / "run.json").write_text(
        json.dumps({"command": ["fdm-explorer", "train"], "versions": {}, "created": "2025-01-01"})
    )
    sc, prof = resolve(scenario=str(scenario))
    eps, _ = run_episodes(
        make_baseline("random", sc, prof, seed=1), sc, prof, "kinematic", n_episodes, TRAIN_SEED
    )
    with (run / "episodes.jsonl").open("w") as f:
        for k, m in enumerate(eps):
            f.write(json.dumps({"episode": k, "timesteps": 20 * (k + 1), **m}) + "\n")
    env = gym.make("fdm_explorer/Explorer-v0", scenario=str(scenario))
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8, 8]}, device="cpu", seed=0)
    summary = evaluate(
        "sac@900",
        episodes=4,
        seed=2**31,
        scenario=str(scenario),
        policy=make_baseline("pursuit", sc, prof),
    )
    (run / "evaluations.json").write_text(
        json.dumps(
            {
                "seed": 2**31,
                "episodes": 4,
                "history": [{"timesteps": 900, "wall_s": 1.0, **summary}],
            }
        )
    )
    if best:
        model.save(run / "best_model.zip")
        (run / "best_model.json").write_text(
            json.dumps({"timesteps": 900, "tracking_success_rate": 0.0})
        )
        model.save(run / "final_model.zip")
    ckpt = run / "checkpoints" / "step-000000001800"
    ckpt.mkdir(parents=True)
    model.save(ckpt / "model.zip")
    (ckpt / "state.json").write_text(json.dumps({"timesteps": 1800, "episodes": n_episodes}))
    (run / "checkpoints" / "latest").write_text(ckpt.name + "\n")
    env.close()
    return run


@pytest.fixture(scope="module")
def drawn(tmp_path_factory) -> tuple[Path, list[Path]]:
    """A 90-episode run and the figures ``plot_run`` drew of it."""
    run = make_run(tmp_path_factory.mktemp("figs"), 90)
    return run, plot_run(run, episodes=2, seed=5)


def check_png(path: Path) -> None:
    """A valid PNG with a picture in it: signature, readable, not tiny, not one colour."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    assert len(data) > 10_000, (path, len(data))
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 300, img.shape
    rgb = (img[..., :3].reshape(-1, 3) * 255).astype(np.uint32)
    assert rgb.std(axis=0).max() > 10, path  # not a blank canvas
    assert len(np.unique(rgb @ np.array([1, 256, 65536], np.uint32))) > 20, path  # colours


def test_plot_run_writes_the_figures_into_run_figures(drawn):
    run, paths = drawn
    assert paths == [run / "figures" / name for name in FIGURES]
    assert FIGURES == ("mar.png", "bha.png", "trajectories.png", "map.png")


@pytest.mark.parametrize("name", FIGURES)
def test_every_figure_is_a_valid_png(drawn, name):
    check_png(drawn[0] / "figures" / name)


def test_a_tiny_run_still_gives_every_figure(tmp_path, capsys):
    """7 training episodes (less than one 40-episode block) and only a checkpoint's model:
    ``fdm-explorer plot`` draws all four, into ``--out-dir``."""
    run = make_run(tmp_path, 7, best=False)
    out = tmp_path / "pictures"
    assert main(["plot", str(run), "--out-dir", str(out), "--episodes", "1"]) == 0
    printed = capsys.readouterr().out
    for name in FIGURES:
        assert str(out / name) in printed
        check_png(out / name)
    assert not (run / "figures").exists()


def test_blocks_are_40_training_episodes_the_last_partial():
    eps = [{"episode": k, "mean_reward": float(k), "bha_mean": 0.5} for k in range(90)]
    assert figures._blocks(eps, "mean_reward") == ([40, 80, 90], [19.5, 59.5, 84.5])
    assert figures._blocks(eps[:7], "mean_reward") == ([7], [3.0])


# ------------------------------------------------------------------ reading the run


def test_model_is_best_then_final_then_latest_checkpoint(tmp_path):
    run = tmp_path / "run"
    steps = run / "checkpoints"
    for step in ("step-000000000900", "step-000000001800", "step-000000002700"):
        (steps / step).mkdir(parents=True)
        (steps / step / "model.zip").write_bytes(b"PK")
    assert run_model_path(run) == steps / "step-000000002700" / "model.zip"  # most steps
    (steps / "latest").write_text("step-000000001800\n")
    assert run_model_path(run) == steps / "step-000000001800" / "model.zip"
    (run / "final_model.zip").write_bytes(b"PK")
    assert run_model_path(run) == run / "final_model.zip"
    (run / "best_model.zip").write_bytes(b"PK")
    assert run_model_path(run) == run / "best_model.zip"


def test_run_scenario_reads_the_cycle_not_sacs_tau(drawn, tmp_path):
    """The fake run's config has SAC's ``tau = 0.005``: the cycle stays the level's."""
    dynamics, sc, prof = run_scenario(drawn[0])
    assert (dynamics, sc.name, sc.episode.level, sc.episode.cycle_s) == (
        "kinematic",
        "short",
        3,
        0.4,
    )
    assert (sc.target.model, sc.map.boundary, prof.name) == ("random", "clip", "paper-ucav")
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(
        'level = 1\ntarget = "weave"\ncycle_s = 0.5\nboundary = "terminate"\nsomething_else = 3\n'
    )
    _, sc, _ = run_scenario(run)
    assert (sc.name, sc.episode.level, sc.episode.cycle_s, sc.target.model, sc.map.boundary) == (
        "explorer",
        1,
        0.5,
        "weave",
        "terminate",
    )
    (run / "config.toml").write_text("")  # every key left out: the defaults
    dynamics, sc, _ = run_scenario(run)
    assert (dynamics, sc.name, sc.episode.level) == ("kinematic", "explorer", 3)


@pytest.mark.parametrize(
    "text, words",
    [
        ("level = 9\n", ["config.toml", "level", "9"]),
        ('dynamics = "x-plane"\n', ["config.toml", "x-plane"]),
        ("level = [\n", ["config.toml", "cannot be read"]),
    ],
)
def test_bad_config_is_one_line_naming_it(tmp_path, text, words):
    (tmp_path / "config.toml").write_text(text)
    with pytest.raises(ValueError) as err:
        run_scenario(tmp_path)
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), err.value


def line(k: int, **extra) -> str:
    return (
        json.dumps({"episode": k, "timesteps": k, "mean_reward": -0.5, "bha_mean": 0.4, **extra})
        + "\n"
    )


def test_episodes_being_written_leave_the_partial_last_line_out(tmp_path):
    (tmp_path / "episodes.jsonl").write_text(line(0) + line(1) + line(2)[:20])
    assert [e["episode"] for e in read_episodes(tmp_path)] == [0, 1]


@pytest.mark.parametrize(
    "text, words",
    [
        ("", ["no training episodes yet"]),
        (line(0) + "{oops\n" + line(2), ["line 2", "not JSON"]),
        (line(0) + json.dumps({"episode": 1}) + "\n", ["line 2", "mean_reward, bha_mean"]),
        (line(0, bha_mean=float("nan")), ["line 1", "bha_mean"]),
        ("[1, 2]\n", ["line 1", "mean_reward"]),
    ],
)
def test_bad_episodes_are_one_line_naming_the_line(tmp_path, text, words):
    (tmp_path / "episodes.jsonl").write_text(text)
    with pytest.raises(ValueError) as err:
        read_episodes(tmp_path)
    msg = str(err.value)
    assert "\n" not in msg and "episodes.jsonl" in msg and all(w in msg for w in words), msg


# ------------------------------------------------------------------ command line errors


def _broken_copy(
    src: Path, dst: Path, *, drop: tuple[str, ...] = (), damage: str | None = None
) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("figures"))
    for name in drop:
        target = dst / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()
    if damage:
        (dst / damage).write_bytes((dst / damage).read_bytes()[:500])
    return dst


@pytest.mark.parametrize(
    "case, words",
    [
        ("missing run", ["run directory", "does not exist"]),
        ("no episodes", ["episodes.jsonl", "does not exist"]),
        ("no config", ["config.toml", "not a training run directory"]),
        ("no model", ["no model in run directory"]),
        ("damaged best model", ["best_model.zip", "truncated"]),
    ],
)
def test_plot_errors_are_one_line_and_draw_nothing(drawn, tmp_path, case, words, capsys):
    src = drawn[0]
    run = {
        "missing run": lambda: tmp_path / "nowhere",
        "no episodes": lambda: _broken_copy(src, tmp_path / "r", drop=("episodes.jsonl",)),
        "no config": lambda: _broken_copy(src, tmp_path / "r", drop=("config.toml",)),
        "no model": lambda: _broken_copy(
            src, tmp_path / "r", drop=("best_model.zip", "final_model.zip", "checkpoints")
        ),
        "damaged best model": lambda: _broken_copy(src, tmp_path / "r", damage="best_model.zip"),
    }[case]()
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fdm-explorer: error: ")
    assert all(w in err[0] for w in words), err[0]
    assert not (run / "figures").exists()


def test_plot_episodes_option_is_checked(drawn, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plot", str(drawn[0]), "--episodes", "13"])
    assert exc.value.code == 2
    assert "--episodes" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"episodes must be an integer in \[1, 12\]"):
        plot_run(drawn[0], episodes=0)


def test_plot_out_dir_that_is_a_file(drawn, tmp_path, capsys):
    (tmp_path / "taken").write_text("x")
    assert main(["plot", str(drawn[0]), "--out-dir", str(tmp_path / "taken")]) == 2
    assert "is a file" in capsys.readouterr().err


# ------------------------------------------------------------------ the map view


def synthetic(distances_m: list[float]) -> Trajectory:
    """Target flying east at 5 km altitude; the UCAV ``d`` north of it at each step."""
    tr = Trajectory()
    for k, d in enumerate(distances_m):
        target = np.array([-5000.0 + 1000.0 * k, 0.0, 5000.0])
        tr.time_s.append(0.4 * (k + 1))
        tr.target_pos_m.append(target)
        tr.ucav_pos_m.append(target + [0.0, d, 0.0])
        tr.distance_m.append(d)
    return tr


def test_capture_instant_is_the_first_capture_else_the_closest_approach():
    assert capture_instant(synthetic([9e3, 5e3, 2.9e3, 1e3, 4e3]), 3000.0) == 2
    assert capture_instant(synthetic([9e3, 5e3, 3.5e3, 4e3, 6e3]), 3000.0) == 2
    assert capture_instant(synthetic([9e3, 3e3, 1e3]), 3000.0) == 1  # d_th counts as capture


def test_map_view_draws_the_capture_sphere_around_the_target(monkeypatch):
    """One surface: the sphere of radius d_th [km] around the target at the instant."""
    from mpl_toolkits.mplot3d import Axes3D

    surfaces = []
    draw = Axes3D.plot_surface
    monkeypatch.setattr(
        Axes3D,
        "plot_surface",
        lambda self, x, y, z, **kw: (surfaces.append((x, y, z)), draw(self, x, y, z, **kw))[1],
    )
    tr = synthetic([9e3, 6e3, 2.5e3, 1e3])
    sc = load_scenario("explorer")
    for instant, k in ((None, 2), (3, 3)):
        surfaces.clear()
        fig = map_view_figure(tr, sc.map, 3000.0, instant=instant)
        plt.close(fig)
        ((x, y, z),) = surfaces
        r = np.sqrt(
            (x - tr.target_pos_m[k][0] / 1e3) ** 2
            + (y - tr.target_pos_m[k][1] / 1e3) ** 2
            + (z - tr.target_pos_m[k][2] / 1e3) ** 2
        )
        np.testing.assert_allclose(r, 3.0)
    with pytest.raises(ValueError, match="instant 4 is outside the episode's 4 steps"):
        map_view_figure(tr, sc.map, 3000.0, instant=4)
