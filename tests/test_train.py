"""``fdm-explorer train``: configuration, the run directory, checkpoints, resume after a kill.

Every run here is tiny (level 1, 4 episodes at a time, 2 x 16 networks): seconds.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from fdm_explorer.cli import main  # noqa: E402
from fdm_explorer.learning import checkpoint  # noqa: E402
from fdm_explorer.learning import train as training  # noqa: E402
from fdm_explorer.learning.vec_env import SB3VecEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

#: A tiny run: level 1 (400 steps per episode), 4 envs, 2 x 16 networks.
TINY = {
    "level": 1,
    "n_envs": 4,
    "net_arch": (16, 16),
    "batch_size": 32,
    "learning_starts": 200,
    "buffer_size": 20_000,
    "log_every": 200,
    "eval_every": 1000,
    "eval_episodes": 8,
    "checkpoint_every": 1000,
}
TINY_FLAGS = [
    "--level",
    "1",
    "--n-envs",
    "4",
    "--eval-every",
    "1000",
    "--eval-episodes",
    "8",
    "--checkpoint-every",
    "1000",
    "--no-progress",
    "--hyperparams",
    "net_arch=[16,16]",
    "batch_size=32",
    "learning_starts=200",
    "buffer_size=20000",
    "log_every=200",
]


def tiny(**changes: object) -> training.TrainConfig:
    return training.config_from(**{**TINY, **changes})


def scalars(run_dir: Path, tag: str) -> list[tuple[int, float]]:
    """TensorBoard's view of ``tag`` (purged points dropped, as the UI shows them)."""
    ea = EventAccumulator(str(run_dir / "tb" / "SAC_1"), size_guidance={"scalars": 0})
    ea.Reload()
    return [(e.step, e.value) for e in ea.Scalars(tag)]


def buffer_transitions(ckpt: Path, n_envs: int) -> int:
    with (ckpt / "replay_buffer.pkl").open("rb") as fh:
        buf = pickle.load(fh)
    return (buf.buffer_size if buf.full else buf.pos) * n_envs


# --------------------------------------------------------------------------- configuration


def test_defaults_are_the_projects_and_valid():
    cfg = training.TrainConfig()
    assert cfg.n_envs > 1 and cfg.gradient_steps / cfg.n_envs < 1  # UTD < 1, batched env
    assert cfg.validation_seed >= training.EVAL_SEED_OFFSET


def test_sb3_defaults_file_matches_stable_baselines3():
    """The shipped reference set is SB3's own SAC defaults (read from SAC's signature)."""
    sig = inspect.signature(SAC.__init__).parameters
    cfg = training.load_config("sb3-defaults")
    for name in (
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "ent_coef",
        "target_entropy",
    ):
        assert getattr(cfg, name) == sig[name].default, name
    assert cfg.net_arch == (256, 256) and cfg.n_envs == 1  # SB3's SAC MlpPolicy, one env
    assert training.config_from(**training.SB3_DEFAULTS) == cfg


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"gamma": 1.5}, "gamma"),
        ({"n_envs": 0}, "n_envs"),
        ({"steps": 2.5}, "steps"),
        ({"batch_size": True}, "batch_size"),
        ({"net_arch": (0, 16)}, "net_arch"),
        ({"net_arch": ()}, "net_arch"),
        ({"ent_coef": "often"}, "ent_coef"),
        ({"ent_coef": -1.0}, "ent_coef = -1.0 must be a number >= 0, 'auto' or 'auto_<initial"),
        (
            {"stop_tracking": 0.9, "eval_every": 0},
            "stop_tracking = 0.9 can never trigger with eval_every = 0",
        ),
        ({"ent_coef": "auto_x"}, "ent_coef"),
        ({"dynamics": "xplane"}, "dynamics"),
        ({"target": "ghost"}, "target"),
        ({"level": 7}, "level"),
        ({"batch_size": 512, "buffer_size": 100}, "batch_size"),
        ({"stop_tracking": 2.0}, "stop_tracking"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_settings_are_one_line_errors(changes, needle):
    with pytest.raises(ValueError, match=needle) as info:
        training.config_from(**changes)
    assert "\n" not in str(info.value)


def test_integer_settings_in_exponent_form():
    """``--steps 1e6`` and ``batch_size=2.56e2`` are the integers they write; ``1.5`` and
    ``1e-3`` are not integers."""
    from fdm_explorer.cli import int_text

    assert training.config_from(steps=1e6, batch_size=2.56e2).steps == 1_000_000
    assert training.config_from(batch_size=2.56e2).batch_size == 256
    assert int_text("1e3") == 1000 and int_text("2.5e5") == 250_000 and int_text("7") == 7
    for bad in ("1.5", "1e-3", "inf", "nan", "ten"):
        with pytest.raises(ValueError):
            int_text(bad)
    with pytest.raises(ValueError, match="batch_size = 1.5 must be an integer"):
        training.config_from(batch_size=1.5)


def test_config_file_round_trip_and_overrides(tmp_path):
    cfg = tiny(seed=7, target="weave", cycle_s=0.5, ent_coef="auto_0.5")
    training.write_config(cfg, tmp_path / "c.toml")
    assert training.load_config(tmp_path / "c.toml") == cfg
    # a partial file applies over the defaults
    (tmp_path / "p.toml").write_text("learning_rate = 3e-4\nnet_arch = [64, 64]\n")
    got = training.load_config(tmp_path / "p.toml")
    assert got.learning_rate == 3e-4 and got.net_arch == (64, 64)
    assert got.n_envs == training.TrainConfig().n_envs
    assert training.parse_override("net_arch=[8, 8]") == ("net_arch", [8, 8])
    assert training.parse_override("learning_rate:1e-3") == ("learning_rate", 1e-3)
    assert training.parse_override("ent_coef=auto") == ("ent_coef", "auto")


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("learning_rate = [", "not valid TOML"),
        ("[sac]\nlearning_rate = 1e-3\n", "unexpected table"),
        ("lr = 1e-3\n", "unknown training setting"),
        ("gamma = -1\n", "gamma"),
    ],
)
def test_bad_config_files_name_the_file(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=needle) as info:
        training.load_config(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_cli_precedence_flags_over_hyperparams_over_config(tmp_path):
    from fdm_explorer.cli import build_parser
    from fdm_explorer.cli.train import train_config

    (tmp_path / "c.toml").write_text("learning_rate = 2e-4\nn_envs = 8\nseed = 3\n")
    args = build_parser().parse_args(
        [
            "train",
            "--config",
            str(tmp_path / "c.toml"),
            "--hyperparams",
            "n_envs=6",
            "seed=4",
            "--seed",
            "5",
        ]
    )
    cfg = train_config(args)
    assert (cfg.learning_rate, cfg.n_envs, cfg.seed) == (2e-4, 6, 5)


# --------------------------------------------------------------------------- command-line options

#: Values tried on every training option: each is accepted or refused alike.
OPTION_SAMPLES = (
    "0",
    "1",
    "3",
    "-1",
    "7",
    "1e3",
    "2.5e5",
    "2.5",
    "0.5",
    "1e-3",
    "4096",
    "4097",
    "4294967295",
    "4294967296",
    "1000000000",
    "1000000001",
    "nan",
    "inf",
    "-0.1",
    "",
    "ten",
    "kinematic",
    "jsbsim",
    "weave",
    "terminate",
    "tracking",
    "mar",
    "explorer",
    "f16",
    "model.zip",
)


def _takes(action, text: str) -> tuple[str, str]:
    """What an argparse option makes of ``text``: its value, or the error."""
    import argparse

    try:
        value = action.type(text) if action.type else text
    except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
        return "refused", str(exc)
    if action.choices is not None and value not in action.choices:
        return "not a choice", repr(value)
    return "taken", repr(value)


def test_setting_options_are_the_command_lines():
    """``settings.add_arguments`` makes the ``fdm-explorer train`` options of the settings as
    the command line has them: names, dests, defaults, choices, metavars and help, accepting
    and refusing the same values; ``changes_from_args`` reads what ``TRAIN_FLAGS`` read."""
    import argparse

    from fdm_explorer import cli
    from fdm_explorer.cli import train as cli_train
    from fdm_explorer.learning import settings

    assert settings.FLAGS == cli_train.TRAIN_FLAGS
    parser = argparse.ArgumentParser()
    settings.add_arguments(parser)
    made = {a.dest: a for a in parser._actions if a.dest in settings.FLAGS}
    sub = next(a for a in cli.build_parser()._actions if a.choices and "train" in a.choices)
    train_p = sub.choices["train"]
    today = {a.dest: a for a in train_p._actions if a.dest in settings.FLAGS}
    assert set(made) == set(today) == set(settings.FLAGS)
    others = {a.dest for a in train_p._actions} - set(today)
    assert others == {"help", "config", "hyperparams", "run_dir", "resume", "progress", "json"}
    for dest, ours in made.items():
        theirs = today[dest]
        for attr in ("option_strings", "default", "metavar", "nargs", "help", "required"):
            assert getattr(ours, attr) == getattr(theirs, attr), (dest, attr)
        assert (None if ours.choices is None else list(ours.choices)) == (
            None if theirs.choices is None else list(theirs.choices)
        ), dest
        for text in OPTION_SAMPLES:
            assert _takes(ours, text) == _takes(theirs, text), (dest, text)
    argv = [
        "--tau",
        "0.5",
        "--n-envs",
        "8",
        "--select-on",
        "mar",
        "--seed",
        "1e3",
        "--stop-tracking",
        "0.9",
        "--init-model",
        "m.zip",
        "--level",
        "2",
    ]
    args = train_p.parse_args(argv)
    want = {
        cli_train.TRAIN_FLAGS[k]: v
        for k, v in vars(args).items()
        if k in cli_train.TRAIN_FLAGS and v is not None
    }
    assert (
        settings.changes_from_args(args)
        == want
        == settings.changes_from_args(parser.parse_args(argv))
    )
    assert want == {
        "cycle_s": 0.5,
        "n_envs": 8,
        "select_on": "mar",
        "seed": 1000,
        "stop_tracking": 0.9,
        "init_model": "m.zip",
        "level": 2,
    }
    assert settings.changes_from_args(parser.parse_args([])) == {}


def test_every_setting_declares_its_range_help_and_unit():
    """One schema: each field's metadata has its help, and a range or choices where it is a
    number or a name among choices; the checks follow it."""
    from fdm_explorer.learning import settings

    for f in dataclasses.fields(training.TrainConfig):
        meta = f.metadata
        assert meta["help"] and {"lo", "hi", "choices", "unit", "flag"} <= set(meta), f.name
        if f.type in ("int", "int | None", "float", "float | None"):
            assert meta["lo"] is not None and meta["hi"] is not None, f.name
            value = meta["hi"] * 2 + 1
            with pytest.raises(ValueError, match=f"training setting {f.name} = "):
                training.config_from(**{f.name: int(value) if "int" in f.type else value})
        if meta["choices"] and "str" in f.type:
            with pytest.raises(ValueError, match=f"{f.name} = 'nonesuch' is not one of "):
                training.config_from(**{f.name: "nonesuch"})
    assert training.TrainConfig.__dataclass_fields__["cycle_s"].metadata["unit"] == "s"
    assert settings.TrainConfig is training.TrainConfig


# --------------------------------------------------------------------------- SB3 adapter


def test_sb3_vec_env_marks_time_limits_and_terminal_observations():
    """A time limit is a truncation SB3 bootstraps (TimeLimit.truncated), with the last
    observation of the episode; the returned observation is the next episode's first."""
    env = SB3VecEnv.make(3, level=1)
    env.seed(5)
    obs = env.reset()
    max_steps = env.env.scenario.episode.max_steps
    for k in range(max_steps):
        obs, reward, done, infos = env.step(np.zeros((3, 3), dtype=np.float32))
        assert reward.dtype == np.float32 and obs.shape == (3, 12)
        if k < max_steps - 1:
            assert not done.any()
    assert done.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == max_steps
        assert info["episode"]["r"] == pytest.approx(info["episode_metrics"]["episode_return"])
        assert info["terminal_observation"].shape == (12,)
        assert not np.allclose(info["terminal_observation"], obs[i])  # new episode began
    env.close()


def test_sb3_vec_env_terminal_is_not_truncated():
    """An episode that ends by leaving the map (terminate rule) is terminal, not truncated."""
    env = SB3VecEnv.make(2, level=1, boundary="terminate")
    env.reset()
    pos = np.array([[7000.0, 0.0, 4000.0], [0.0, 0.0, 4000.0]])  # env 0 next to the east face
    vel = np.array([[300.0, 0.0, 0.0], [0.0, 300.0, 0.0]])
    env.env.reset(options={"ucav_state": (pos, vel)})
    for _ in range(3):
        _, _, done, infos = env.step(np.zeros((2, 3), dtype=np.float32))
        if done.any():
            break
    assert done.tolist() == [True, False]
    assert infos[0]["episode_metrics"]["termination"] == "out_of_bounds"
    assert infos[0]["TimeLimit.truncated"] is False
    assert infos[1] == {}


def test_sb3_vec_env_seed_repeats_episodes():
    a, b = SB3VecEnv.make(2, level=1), SB3VecEnv.make(2, level=1)
    a.seed(11)
    b.seed(11)
    np.testing.assert_array_equal(a.reset(), b.reset())
    b.seed(12)
    assert not np.array_equal(a.reset(), b.reset())


def test_sb3_vec_env_seed_applies_to_one_reset_only():
    """``seed(s)`` seeds the next reset only (as SB3's own vec envs do): the reset after it
    draws new episodes, not the seeded ones again."""
    env = SB3VecEnv.make(2, level=1)
    env.seed(11)
    first = env.reset()
    second = env.reset()
    assert not np.array_equal(first, second)
    env.seed(11)
    np.testing.assert_array_equal(env.reset(), first)
    env.close()


# --------------------------------------------------------------------------- a tiny run


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run") / "r"
    cfg = tiny(steps=2400)
    result = training.train(cfg, run_dir)
    return run_dir, cfg, result


def test_run_directory_holds_what_the_docs_say(tiny_run):
    run_dir, cfg, result = tiny_run
    for name in (
        "config.toml",
        "run.json",
        "episodes.jsonl",
        "evaluations.json",
        "best_model.zip",
        "best_model.json",
        "final_model.zip",
        "checkpoints/latest",
    ):
        assert (run_dir / name).is_file(), name
    assert training.load_config(run_dir / "config.toml") == cfg
    assert result["timesteps"] == 2400
    run = json.loads((run_dir / "run.json").read_text())
    assert "stable_baselines3" in run["versions"]
    # each of the 4 envs ends its 400-step episode at 4 x 400 = 1600 steps (the next at 3200)
    lines = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    assert len(lines) == result["episodes"] == 4
    assert [e["episode"] for e in lines] == list(range(len(lines)))
    assert all(e["steps"] == 400 and e["timesteps"] == 1600 for e in lines)
    hist = json.loads((run_dir / "evaluations.json").read_text())
    assert hist["seed"] == cfg.validation_seed and hist["episodes"] == 8
    assert [e["timesteps"] for e in hist["history"]] == [1000, 2000, 2400]
    assert all(e["episodes"] == 8 for e in hist["history"])
    best = json.loads((run_dir / "best_model.json").read_text())
    assert best["tracking_success_rate"] == max(e["tracking_success_rate"] for e in hist["history"])
    assert best["timesteps"] in [e["timesteps"] for e in hist["history"]]


def test_select_on_orders_the_evaluations_as_named():
    """Each ``select_on`` compares its own metric first (smaller is better only for the
    mean distance), then tracking success and MAR; ``tracking`` is the default."""
    from fdm_explorer.learning.callbacks import score

    a = {
        "tracking_success_rate": 0.9,
        "capture_rate": 0.95,
        "mar": 0.3,
        "hold_ratio": 0.8,
        "mean_distance_m": 2000.0,
        "terminations": {"time_limit": 45, "out_of_bounds": 5},
    }
    b = {
        "tracking_success_rate": 0.8,
        "capture_rate": 1.0,
        "mar": 0.4,
        "hold_ratio": 0.9,
        "mean_distance_m": 1500.0,
        "terminations": {"time_limit": 50},
    }
    better = {
        "tracking": a,
        "capture": b,
        "mar": b,
        "hold": b,
        "distance": b,
        "in_bounds_tracking": b,
    }
    assert set(better) == set(training.SELECT_ON)
    for sel, want in better.items():
        other = b if want is a else a
        assert score(want, sel) > score(other, sel), sel
    assert training.TrainConfig().select_on == "tracking"
    with pytest.raises(ValueError, match="select_on = 'best' is not one of tracking"):
        tiny(select_on="best")


@pytest.mark.slow
def test_best_model_follows_select_on(tmp_path):
    """A run with ``select_on = "mar"`` keeps the evaluation of highest MAR as its best
    model, and says so in best_model.json."""
    run_dir = tmp_path / "r"
    training.train(tiny(steps=3000, select_on="mar"), run_dir)
    hist = json.loads((run_dir / "evaluations.json").read_text())["history"]
    best = json.loads((run_dir / "best_model.json").read_text())
    assert best["select_on"] == "mar"
    top = max(hist, key=lambda e: (e["mar"], e["tracking_success_rate"], e["capture_rate"]))
    assert best["timesteps"] == top["timesteps"]
    assert 'select_on = "mar"' in (run_dir / "config.toml").read_text()


@pytest.mark.parametrize(
    ("alpha", "made", "kept"),
    [
        # the plain order (select_alpha 0): tracking first, though capture and MAR disagree
        (0.0, [(1.0, 0.8, 0.5), (0.5, 0.9, 0.1)], (2000, 0.5)),
        # the default: 3 of 200 against 0 of 200 is noise, so MAR decides
        (0.05, [(0.2, 0.015, -2.3), (0.1, 0.0, -0.03)], (2000, 0.1)),
        # ... but a measured gain in tracking wins over MAR
        (0.05, [(0.2, 0.05, -0.1), (0.9, 0.75, -0.5)], (2000, 0.9)),
    ],
)
def test_the_best_model_is_picked_by_the_recorded_rule(tmp_path, monkeypatch, alpha, made, kept):
    """Two rigged evaluations of 200 episodes each (capture, tracking, MAR): the run keeps
    the one its ``select_alpha`` rule picks, and records the rule in best_model.json."""
    from fdm_explorer.evaluation import runner

    real = runner.evaluate
    rows = iter(
        [
            {"capture_rate": c, "tracking_success_rate": t, "mar": m, "episodes": 200}
            for c, t, m in made
        ]
    )

    def rigged(*args, **kwargs):
        return {
            **real(*args, **kwargs),
            **next(rows, {"capture_rate": 0.0, "tracking_success_rate": 0.0, "mar": -9.0}),
        }

    monkeypatch.setattr(runner, "evaluate", rigged)
    run_dir = tmp_path / "r"
    cfg = tiny(steps=2000, eval_every=1000, checkpoint_every=0).replace(select_alpha=alpha)
    training.train(cfg, run_dir)
    hist = json.loads((run_dir / "evaluations.json").read_text())["history"]
    assert [e["tracking_success_rate"] for e in hist[:2]] == [t for _, t, _ in made]
    best = json.loads((run_dir / "best_model.json").read_text())
    assert (best["select_on"], best["select_alpha"]) == ("tracking", alpha)
    assert (best["timesteps"], best["capture_rate"]) == kept


#: The documented orders of select_on (docs/f16-task.md, "Model selection"), their keys
#: compared one after the other.
SELECT_ORDERS = {
    "tracking": ("tracking", "capture", "mar"),
    "capture": ("capture", "tracking", "mar"),
    "mar": ("mar", "tracking"),
    "hold": ("hold", "tracking", "mar"),
    "in_bounds_tracking": ("in_bounds", "tracking", "mar"),
    "distance": ("distance", "tracking", "mar"),
}


def _evaluation(better: tuple[str, ...] = (), worse: tuple[str, ...] = ()) -> dict:
    """An evaluation entry, better or worse than the middle one in the named measures."""
    e = {
        "tracking_success_rate": 0.5,
        "capture_rate": 0.5,
        "mar": 0.5,
        "hold_ratio": 0.5,
        "mean_distance_m": 2000.0,
        "terminations": {"time_limit": 48, "out_of_bounds": 2},
    }
    for names, d in ((better, 1), (worse, -1)):
        for name in names:
            if name == "distance":
                e["mean_distance_m"] -= 100.0 * d
            elif name == "in_bounds":
                e["terminations"] = {"time_limit": 48 + d, "out_of_bounds": 2 - d}
            else:
                key = {
                    "tracking": "tracking_success_rate",
                    "capture": "capture_rate",
                    "hold": "hold_ratio",
                }.get(name, name)
                e[key] += 0.1 * d
    return e


@pytest.mark.parametrize("sel", sorted(SELECT_ORDERS))
def test_select_on_breaks_ties_in_its_documented_order(sel):
    """Two evaluations equal in the first measures of a ``select_on``: the next one
    decides, whatever the one after it says."""
    from fdm_explorer.learning.callbacks import score

    order = SELECT_ORDERS[sel]
    assert set(SELECT_ORDERS) == set(training.SELECT_ON)
    for i in range(1, len(order)):
        rest = order[i + 1 :]
        a = _evaluation(better=(order[i],), worse=rest)
        b = _evaluation(better=rest, worse=(order[i],))
        assert score(a, sel) > score(b, sel), (sel, order[i])


def test_a_later_equal_evaluation_keeps_the_earlier_best_model(tmp_path, monkeypatch):
    """Evaluations at 1000 and 2000 steps that score the same, then a better one at 3000:
    the best model is the one of 1000 steps until 3000 (an equal one never replaces it)."""
    from types import SimpleNamespace

    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    from fdm_explorer.learning import callbacks

    made = {1000: 0.5, 2000: 0.5, 3000: 0.6}
    monkeypatch.setattr(
        callbacks.HeldOutEvaluation,
        "_run",
        lambda self, t: {
            "timesteps": t,
            "tracking_success_rate": made[t],
            "capture_rate": 0.5,
            "mar": 0.1,
            "bha_mean": 0.0,
            "mean_distance_m": 100.0,
            "hold_ratio": 0.1,
            "face_share": 0.0,
            "episode_return": 0.0,
            "terminations": {"time_limit": 8},
        },
    )
    chosen = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            chosen.append(self.parent.best["timesteps"])
            return True

    ev = callbacks.HeldOutEvaluation(
        tiny(), tmp_path, callbacks.TrainingClock(), callback_on_new_best=Record()
    )
    ev.init_callback(SimpleNamespace(logger=Logger(None, []), num_timesteps=0))
    for t in made:
        ev.evaluate(t)
    assert chosen == [1000, 3000]
    assert ev.best["timesteps"] == 3000


@pytest.mark.parametrize(
    "change",
    [
        {"steps": 9000},
        {"eval_every": 5000},
        {"eval_episodes": 2},
        {"checkpoint_every": 3000},
        {"log_every": 400},
        {"stop_tracking": 0.8},
        {"max_wall_s": 60.0},
        {"torch_threads": 2},
    ],
)
def test_resume_accepts_each_documented_schedule_change(change, tmp_path):
    """Each setting docs/training.md lists as changeable on resume is accepted alone;
    a setting that changes what is learnt (the seed) is refused."""
    cfg = tiny()
    state = {"config": cfg.to_dict()}
    ckpt = tmp_path / "checkpoints" / "step-1000"
    training.check_resume_config(cfg.replace(**change), state, ckpt, tmp_path)
    with pytest.raises(ValueError, match=r"in seed \(0 -> 1\)"):
        training.check_resume_config(cfg.replace(seed=1, **change), state, ckpt, tmp_path)


def test_saved_models_load_and_act(tiny_run):
    run_dir, _, _ = tiny_run
    for name in ("best_model.zip", "final_model.zip"):
        model = SAC.load(run_dir / name, device="cpu")
        assert model.observation_space.shape == (12,) and model.action_space.shape == (3,)
        act, _ = model.predict(np.zeros((5, 12), dtype=np.float32), deterministic=True)
        assert act.shape == (5, 3) and np.all(np.abs(act) <= 1)
        assert model.replay_buffer.size() == 0  # the zip carries no replay buffer
    final = SAC.load(run_dir / "final_model.zip", device="cpu")
    assert final.num_timesteps == 2400


def test_tensorboard_has_the_papers_quantities(tiny_run):
    run_dir, _, _ = tiny_run
    ea = EventAccumulator(str(run_dir / "tb" / "SAC_1"))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    for tag in (
        "rollout/ep_rew_mean",
        "paper/capture_rate",
        "paper/tracking_success_rate",
        "paper/mar",
        "paper/bha",
        "paper/mean_distance_m",
        "train/actor_loss",
        "train/critic_loss",
        "train/ent_coef",
        "time/fps",
        "eval/capture_rate",
        "eval/tracking_success_rate",
        "eval/mar",
    ):
        assert tag in tags, tag
    steps = [s for s, _ in scalars(run_dir, "time/fps")]
    assert steps == list(range(200, 2401, 200))


def test_training_and_validation_never_fly_an_evaluate_seed(tmp_path, monkeypatch):
    """Every episode start a run flies, watched as it is flown (each reset of a
    simulation records its UCAV starts): those of the training episodes, of a resume's
    first episodes and of the periodic validation are none of the first 64 starts that
    ``evaluate --seed S`` flies, for S = 0 (the CLI's default) and 1 (the run's seed)."""
    from fdm_explorer.evaluation.runner import initial_states, resolve
    from fdm_explorer.sim.engine import TrackingSim

    flown: list[np.ndarray] = []
    real = TrackingSim.reset

    def watched(self, rng=None, mask=None, **kwargs):
        obs = real(self, rng, mask, **kwargs)
        rows = slice(None) if mask is None else np.flatnonzero(mask)
        flown.append(self.ucav.pos_m[rows].copy())
        return obs

    monkeypatch.setattr(TrackingSim, "reset", watched)
    run_dir = tmp_path / "r"
    assert (
        main(["train", "--steps", "1000", *TINY_FLAGS, "--seed", "1", "--run-dir", str(run_dir)])
        == 0
    )
    before_resume = len(flown)
    assert main(["train", "--resume", str(run_dir), "--steps", "1200", "--no-progress"]) == 0
    assert len(flown) > before_resume  # the resume's episodes and its validation
    starts = np.concatenate(flown)
    assert len(starts) >= 4 + 2 * 8 + 4  # 4 training starts, 8 validation ones twice, ...
    sc, prof = resolve("kinematic", 1)
    for seed in (0, 1):
        # (x, y): the first draws of a seed, whatever the number of starts drawn at once
        evaluated = initial_states(sc, prof, 64, seed)["ucav_pos"][:, :2]
        same = np.all(np.isclose(starts[:, None, :2], evaluated[None, :, :]), axis=-1)
        assert not same.any(), f"a run flew episode {np.argwhere(same)[0, 1]} of seed {seed}"


@pytest.mark.slow
def test_training_is_bit_identical_for_a_seed(tiny_run, tmp_path):
    """The same configuration and seed train the same networks on the same episodes: the
    models, the replay buffer, the episode log, the evaluations and the TensorBoard points
    (less the wall-clock ones) are equal bit for bit."""
    import torch

    run_dir, cfg, result = tiny_run
    again = tmp_path / "again"
    other = training.train(cfg, again)
    for name in ("final_model.zip", "best_model.zip"):
        a = SAC.load(run_dir / name, device="cpu").policy.state_dict()
        b = SAC.load(again / name, device="cpu").policy.state_dict()
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name
    assert (run_dir / "episodes.jsonl").read_bytes() == (again / "episodes.jsonl").read_bytes()
    walls = ("wall_s", "train_wall_s", "train_cpu_s")
    assert [{k: v for k, v in e.items() if k not in walls} for e in result["evaluations"]] == [
        {k: v for k, v in e.items() if k not in walls} for e in other["evaluations"]
    ]
    assert result["gradient_steps"] == other["gradient_steps"] > 0
    bufs = []
    for d in (run_dir, again):
        with (training.latest_checkpoint(d)[0] / "replay_buffer.pkl").open("rb") as fh:
            bufs.append(pickle.load(fh))
    for key in ("observations", "actions", "rewards", "next_observations", "dones"):
        np.testing.assert_array_equal(getattr(bufs[0], key), getattr(bufs[1], key), key)
    for tag in ("paper/mar", "rollout/ep_rew_mean", "train/actor_loss", "eval/mar"):
        assert scalars(run_dir, tag) == scalars(again, tag), tag


def test_a_run_directory_is_never_overwritten(tiny_run):
    run_dir, cfg, _ = tiny_run
    with pytest.raises(ValueError, match="already holds a run"):
        training.train(cfg, run_dir)


def test_a_run_directory_in_use_is_refused_naming_its_holder(tmp_path, tiny_run):
    """A run directory is locked while a process trains in it: a second ``train`` into it,
    or a ``--resume`` of it, is a one-line error naming the holder; nothing is written."""
    run_dir = tmp_path / "busy"
    lock = training.lock_run_dir(run_dir)  # as a training process holds it
    try:
        with pytest.raises(
            ValueError,
            match=r"is in use by another training \(pid "
            rf"{os.getpid()} since ",
        ):
            training.train(tiny(steps=400), run_dir)
        assert [p.name for p in run_dir.iterdir()] == [training.LOCK_FILE]
        done, _, _ = tiny_run
        other = training.lock_run_dir(done)
        try:
            with pytest.raises(ValueError, match="--resume .* is in use by another training"):
                training.resume(done, steps=4000)
        finally:
            other.close()
    finally:
        lock.close()
    training.train(tiny(steps=400, eval_every=0), run_dir)  # free again: it trains


def test_stop_tracking_stops_at_the_first_evaluation(tmp_path):
    r = training.train(tiny(steps=4000, stop_tracking=0.0), tmp_path / "r")
    assert r["stopped_early"] and r["timesteps"] < 4000
    assert [e["timesteps"] for e in r["evaluations"]] == [1000]


# --------------------------------------------------------------------------- resume


@pytest.mark.slow
def test_resume_of_a_finished_run_extends_it(tmp_path, capsys):
    run_dir = tmp_path / "r"
    assert main(["train", "--steps", "1600", *TINY_FLAGS, "--run-dir", str(run_dir)]) == 0
    assert main(["train", "--resume", str(run_dir)]) == 2
    assert "run is complete" in capsys.readouterr().err
    capsys.readouterr()
    assert main(["train", "--resume", str(run_dir), "--steps", "2400"]) == 0
    # the wall clock printed is run.json's (the run's in all), beside this command's own
    result = json.loads((run_dir / "run.json").read_text())["result"]
    assert (
        f"the run's training {result['train_wall_s']:.1f} s + validation "
        f"{result['eval_wall_s']:.1f} s since it began"
    ) in capsys.readouterr().out
    final = SAC.load(run_dir / "final_model.zip", device="cpu")
    assert final.num_timesteps == 2400
    resumes = json.loads((run_dir / "run.json").read_text())["resumes"]  # the refused one: no
    assert [(r["from_step"], r["to_step"], r["command"]) for r in resumes] == [
        (1600, 2400, ["fdm-explorer", "train", "--resume", str(run_dir), "--steps", "2400"])
    ]
    assert resumes[0]["at"].startswith(time.strftime("%Y-", time.gmtime()))
    ckpt, state = training.latest_checkpoint(run_dir)
    assert state["timesteps"] == 2400 and buffer_transitions(ckpt, 4) == 2400
    steps = [s for s, _ in scalars(run_dir, "time/fps")]
    assert steps == list(range(200, 2401, 200))  # one curve: no gap, no restart


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--level", "2"], "only --steps"),
        (["--hyperparams", "gamma=0.9"], "only --steps"),
    ],
)
def test_resume_refuses_new_settings(tmp_path, capsys, argv, needle):
    assert main(["train", "--resume", str(tmp_path), *argv]) == 2
    assert needle in capsys.readouterr().err


def test_resume_of_a_run_without_checkpoint_is_one_line(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "no config.toml" in capsys.readouterr().err
    training.write_config(
        tiny(steps=400, eval_every=0, checkpoint_every=400), tmp_path / "config.toml"
    )  # stopped before its first checkpoint:
    assert main(["train", "--resume", str(tmp_path)]) == 0  # trained again from step 0
    assert "training it again from step 0" in capsys.readouterr().err


@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory) -> Path:
    """A finished run of 2000 steps (no evaluations): checkpoints at 1000 and 2000."""
    run_dir = tmp_path_factory.mktemp("ckpts") / "r"
    training.train(tiny(steps=2000, eval_every=0), run_dir)
    names = sorted(p.name for p in (run_dir / "checkpoints").glob("step-*"))
    assert names == ["step-000000001000", "step-000000002000"]
    return run_dir


def _damage(path: Path, how: str) -> None:
    if how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif how == "missing":
        path.unlink()
    else:  # one byte changed (the file's length kept)
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))


def test_checkpoints_record_their_files_checksums_and_configuration(two_checkpoints):
    from fdm_explorer.learning.checkpoint import FILES, file_sha256

    ckpt, state = training.latest_checkpoint(two_checkpoints)
    assert sorted(state["files"]) == sorted(FILES)
    assert all(state["files"][n] == file_sha256(ckpt / n) for n in FILES)
    assert training.config_from(**state["config"]) == tiny(steps=2000, eval_every=0)


@pytest.mark.parametrize(
    ("name", "how"),
    [
        ("model.zip", "truncated"),
        ("replay_buffer.pkl", "truncated"),
        ("rng.pkl", "truncated"),
        ("state.json", "truncated"),
        ("model.zip", "missing"),
        ("replay_buffer.pkl", "flipped"),
    ],
)
def test_a_damaged_newest_checkpoint_falls_back_with_one_line(
    two_checkpoints, tmp_path, capsys, name, how
):
    """Each file of the newest checkpoint damaged in turn: the resume goes on from the
    previous one and says so in one stderr line naming the file and the steps lost."""
    run_dir = tmp_path / "r"
    shutil.copytree(two_checkpoints, run_dir)
    _damage(run_dir / "checkpoints" / "step-000000002000" / name, how)
    assert training.latest_checkpoint(run_dir)[1]["timesteps"] == 1000
    assert main(["train", "--resume", str(run_dir), "--steps", "1004", "--no-progress"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1, err
    assert err[0].startswith("fdm-explorer: warning: ")
    assert f"step-000000002000: {name} " in err[0]
    assert "resuming from step 1,000 (1,000 steps lost)" in err[0]
    ckpt, state = training.latest_checkpoint(run_dir)
    assert ckpt.name == "step-000000001004" and state["timesteps"] == 1004
    assert (run_dir / "checkpoints" / "damaged-step-000000002000").is_dir()  # kept aside
    resumes = json.loads((run_dir / "run.json").read_text())["resumes"]
    assert [(r["from_step"], r["passed_over"][0]["checkpoint"]) for r in resumes] == [
        (1000, "step-000000002000")
    ]


def _as_before_checksums(run_dir: Path) -> None:
    """The checkpoints of ``run_dir`` as an older version wrote them (no checksums, no
    configuration in state.json)."""
    for path in (run_dir / "checkpoints").glob("step-*/state.json"):
        state = json.loads(path.read_text())
        del state["files"], state["config"]
        path.write_text(json.dumps(state))


@pytest.mark.slow
def test_checkpoints_without_checksums_still_load(two_checkpoints, tmp_path, capsys):
    run_dir = tmp_path / "r"
    shutil.copytree(two_checkpoints, run_dir)
    _as_before_checksums(run_dir)
    assert main(["train", "--resume", str(run_dir), "--steps", "2004", "--no-progress"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert training.latest_checkpoint(run_dir)[1]["timesteps"] == 2004
    # damaged, such an old checkpoint is found out on reading: the same fallback
    old = tmp_path / "old"
    shutil.copytree(two_checkpoints, old)
    _as_before_checksums(old)
    _damage(old / "checkpoints" / "step-000000002000" / "replay_buffer.pkl", "truncated")
    assert main(["train", "--resume", str(old), "--steps", "2004", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "step-000000002000: replay_buffer.pkl unreadable" in err
    assert "1,000 steps lost" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("edit", "names"),
    [
        ({"n_envs": 8}, ["n_envs (4 -> 8)"]),
        (
            {"net_arch": (32, 32), "gamma": 0.9},
            ["net_arch ([16, 16] -> [32, 32])", "gamma (0.99 -> 0.9)"],
        ),
    ],
)
def test_resume_refuses_a_changed_config_before_building_anything(
    two_checkpoints, tmp_path, capsys, monkeypatch, edit, names
):
    """config.toml edited after the run: the resume is refused (exit 2, one line naming
    each changed setting) before an env or a model is built."""
    run_dir = tmp_path / "r"
    shutil.copytree(two_checkpoints, run_dir)
    cfg = training.load_config(run_dir / "config.toml")
    training.write_config(cfg.replace(**edit), run_dir / "config.toml")

    def no_env(*args, **kwargs):
        raise AssertionError("an env was built")

    monkeypatch.setattr(training, "make_env", no_env)
    assert main(["train", "--resume", str(run_dir), "--steps", "3000", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.toml differs from the configuration" in err[0], err
    assert all(n in err[0] for n in names), err[0]
    assert "steps (" not in err[0]  # --steps may change


def test_resume_of_an_older_checkpoint_checks_what_its_model_records(
    two_checkpoints, tmp_path, capsys, monkeypatch
):
    """A checkpoint without a stored configuration (an older version's): n_envs, net_arch
    and the SAC numbers its model.zip records are compared with config.toml."""
    run_dir = tmp_path / "r"
    shutil.copytree(two_checkpoints, run_dir)
    _as_before_checksums(run_dir)
    cfg = training.load_config(run_dir / "config.toml")
    training.write_config(
        cfg.replace(n_envs=8, net_arch=(32, 32), gamma=0.9), run_dir / "config.toml"
    )
    monkeypatch.setattr(training, "make_env", None)  # (never reached)
    assert main(["train", "--resume", str(run_dir), "--steps", "3000", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.toml differs from the configuration" in err[0], err
    assert all(
        n in err[0]
        for n in ("n_envs (4 -> 8)", "net_arch ([16, 16] -> [32, 32])", "gamma (0.99 -> 0.9)")
    ), err[0]


def test_resume_accepts_a_changed_schedule(two_checkpoints):
    """Evaluations, checkpoints, logs and stops may be rescheduled for the rest of a run."""
    ckpt, state = training.latest_checkpoint(two_checkpoints)
    cfg = training.config_from(**state["config"])
    training.check_resume_config(
        cfg.replace(
            eval_every=5000, eval_episodes=2, steps=9000, checkpoint_every=3000, torch_threads=2
        ),
        state,
        ckpt,
        two_checkpoints,
    )
    with pytest.raises(ValueError, match=r"in seed \(0 -> 1\):"):
        training.check_resume_config(cfg.replace(seed=1), state, ckpt, two_checkpoints)


@pytest.mark.slow
def test_a_full_disk_names_the_file_and_keeps_the_last_checkpoint(tmp_path, capsys, monkeypatch):
    """The disk fills up while the second checkpoint's replay buffer is written: exit 1,
    one line naming the file, no partial folder left, the first checkpoint intact."""
    import errno

    real = SAC.save_replay_buffer

    def full(self, path):
        if self.num_timesteps >= 2000:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, path)

    monkeypatch.setattr(SAC, "save_replay_buffer", full)
    run_dir = tmp_path / "r"
    assert main(["train", "--steps", "2400", *TINY_FLAGS, "--run-dir", str(run_dir)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    assert "step-000000002000/replay_buffer.pkl" in err[0], err
    assert not list((run_dir / "checkpoints").glob(".step-*"))
    assert training.latest_checkpoint(run_dir)[1]["timesteps"] == 1000


KILL_IN_CHECKPOINT = """
import os, signal, sys
from fdm_explorer import files
from fdm_explorer.learning import callbacks, checkpoint
WRITER = {checkpoint.__file__, files.__file__}
real, lines = callbacks.write_checkpoint, []
def write(*args):
    # the 1st checkpoint: count the lines its write executes; the 2nd: SIGKILL halfway
    at = lines[0] // 2 if lines else None
    count = [0]
    def line(frame, event, arg):
        if event == "line":
            count[0] += 1
            if count[0] == at:
                print(f"killed at line {at} of {lines[0]}", file=sys.stderr, flush=True)
                os.kill(os.getpid(), signal.SIGKILL)
        return line
    sys.settrace(lambda frame, event, arg: line if frame.f_code.co_filename in WRITER else None)
    try:
        return real(*args)
    finally:
        sys.settrace(None)
        lines.append(count[0])
callbacks.write_checkpoint = write
from fdm_explorer.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _train_process(args: list[str], script: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    code = script or "import sys; from fdm_explorer.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, "train", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def _check_resumed(run_dir: Path, total: int) -> None:
    """The resumed run reached ``total`` with ``total`` transitions in its buffer, one
    TensorBoard curve and a consistent episode log."""
    ckpt, state = training.latest_checkpoint(run_dir)
    assert state["timesteps"] == total
    assert buffer_transitions(ckpt, 4) == total
    assert SAC.load(run_dir / "final_model.zip", device="cpu").num_timesteps == total
    steps = [s for s, _ in scalars(run_dir, "time/fps")]
    assert steps == list(range(200, total + 1, 200))
    ep_rew = [s for s, _ in scalars(run_dir, "paper/capture_rate")]
    assert ep_rew == sorted(set(ep_rew))  # monotone, no duplicate points
    lines = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    assert [e["episode"] for e in lines] == list(range(len(lines)))
    assert [e["timesteps"] for e in lines] == sorted(e["timesteps"] for e in lines)
    assert state["episodes"] == len(lines)
    hist = json.loads((run_dir / "evaluations.json").read_text())["history"]
    assert [e["timesteps"] for e in hist] == sorted({e["timesteps"] for e in hist})


@pytest.mark.slow
def test_sigkill_mid_run_then_resume(tmp_path):
    run_dir = tmp_path / "r"
    total = 6000
    proc = _train_process(["--steps", str(total), *TINY_FLAGS, "--run-dir", str(run_dir)])
    deadline = time.time() + 120
    while time.time() < deadline:
        found = training.latest_checkpoint(run_dir) if run_dir.exists() else None
        if found is not None and found[1]["timesteps"] >= 2000:
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = training.latest_checkpoint(run_dir)[1]["timesteps"]
    assert 2000 <= killed_at < total
    assert not (run_dir / "final_model.zip").exists()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--resume",
            str(run_dir),
            "--no-progress",
        ],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    _check_resumed(run_dir, total)


@pytest.mark.slow
def test_sigkill_mid_checkpoint_write_then_resume(tmp_path):
    """A real SIGKILL halfway through the lines the second checkpoint's write executes
    (counted on the first: no file name or order assumed): a complete checkpoint is left,
    the resume finishes the run, and no half-written entry stays in ``checkpoints/``.
    Every other moment of the write: tests/test_checkpoint.py."""
    run_dir = tmp_path / "r"
    total = 3200
    proc = _train_process(
        ["--steps", str(total), *TINY_FLAGS, "--run-dir", str(run_dir)], script=KILL_IN_CHECKPOINT
    )
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, err
    assert b"killed at line" in err  # in the middle of the second checkpoint's write
    ckpt, state = training.latest_checkpoint(run_dir)
    assert state["timesteps"] in (1000, 2000)  # a complete checkpoint, whichever it is
    assert main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
    _check_resumed(run_dir, total)
    for entry in (run_dir / "checkpoints").iterdir():  # nothing half-written left behind
        if entry.name != "latest":
            checkpoint.verify(entry)


def _default_sigint() -> None:
    """In the child: Ctrl-C as a terminal gives it (a suite run as a background job starts
    its children with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "status", "how"),
    [
        (signal.SIGTERM, 143, "terminated (SIGTERM)"),
        (signal.SIGINT, 130, "interrupted"),
    ],
)
def test_sigterm_and_ctrl_c_keep_the_checkpoint_and_say_how_to_resume(tmp_path, sig, status, how):
    """SIGTERM (a scheduler's, ``docker stop``'s) ends a training as Ctrl-C does: the last
    checkpoint kept, ONE stderr line with the resume command; exit 143 (130 for Ctrl-C).
    The signal is sent once the run has written its first checkpoint (watched, no sleep)."""
    run_dir = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--steps",
            "400000",
            *TINY_FLAGS,
            "--run-dir",
            str(run_dir),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.time() + 120
        while not (run_dir / "checkpoints" / "latest").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline, "no checkpoint within 120 s"
            time.sleep(0.02)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    at = training.latest_checkpoint(run_dir)[1]["timesteps"]
    assert proc.returncode == status, err
    assert out == ""
    assert err.strip().splitlines() == [
        f"fdm-explorer: {how}: continue the training from step {at:,} with: fdm-explorer "
        f"train --resume {run_dir}"
    ], err
    assert 1000 <= at < 400000 and not (run_dir / "final_model.zip").exists()


def test_trains_on_the_jsbsim_back_end_too(tmp_path):
    """A few steps of the F-16 (8 s episodes of level 3): the same run directory."""
    short = tmp_path / "short.toml"
    short.write_text('name = "short"\n[episode]\nduration_s = 8.0\n')
    cfg = tiny(
        dynamics="jsbsim",
        level=3,
        scenario=str(short),
        n_envs=2,
        steps=120,
        learning_starts=40,
        eval_every=80,
        eval_episodes=2,
        checkpoint_every=80,
        log_every=40,
    )
    r = training.train(cfg, tmp_path / "r")
    assert r["timesteps"] == 120
    hist = json.loads((tmp_path / "r" / "evaluations.json").read_text())["history"]
    assert [e["dynamics"] for e in hist] == ["jsbsim", "jsbsim"]
    assert all(e["boundary"] == "terminate" for e in hist)
    lines = (tmp_path / "r" / "episodes.jsonl").read_text().splitlines()
    assert lines and all(json.loads(x)["steps"] <= 20 for x in lines)
    assert SAC.load(tmp_path / "r" / "final_model.zip", device="cpu").num_timesteps == 120


@pytest.mark.slow
def test_jsbsim_envs_in_worker_processes_through_the_console_script(tmp_path):
    """``train --workers 2``: the run directory as in-process, config.toml records the
    workers, and the run resumes from its checkpoint with the workers' RNG states."""
    short = tmp_path / "short.toml"
    short.write_text('name = "short"\n[episode]\nduration_s = 8.0\n')
    run_dir = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-m", "fdm_explorer.cli", "train"]
    res = subprocess.run(
        [
            *args,
            "--dynamics",
            "jsbsim",
            "--level",
            "3",
            "--scenario",
            str(short),
            "--n-envs",
            "4",
            "--workers",
            "2",
            "--steps",
            "80",
            "--eval-every",
            "80",
            "--eval-episodes",
            "2",
            "--checkpoint-every",
            "40",
            "--no-progress",
            "--json",
            "--run-dir",
            str(run_dir),
            "--hyperparams",
            "net_arch=[16,16]",
            "batch_size=16",
            "learning_starts=20",
            "log_every=40",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["timesteps"] == 80
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    assert cfg["workers"] == 2 and cfg["n_envs"] == 4 and cfg["dynamics"] == "jsbsim"
    for name in (
        "run.json",
        "episodes.jsonl",
        "evaluations.json",
        "best_model.zip",
        "final_model.zip",
    ):
        assert (run_dir / name).is_file(), name
    with (training.latest_checkpoint(run_dir)[0] / "rng.pkl").open("rb") as fh:
        env_states = pickle.load(fh)["env"]
    assert isinstance(env_states, list) and len(env_states) == 4  # one per sub-environment
    assert main(["train", "--resume", str(run_dir), "--steps", "120", "--no-progress"]) == 0
    assert SAC.load(run_dir / "final_model.zip", device="cpu").num_timesteps == 120


def test_workers_setting_is_checked():
    assert training.TrainConfig().workers == 1
    with pytest.raises(ValueError, match=r"workers = 5 is more than n_envs 4"):
        tiny(workers=5)
    with pytest.raises(ValueError, match=r"workers = 0 must be an integer"):
        tiny(workers=0)
    env = training.make_env(tiny(workers=2, n_envs=2))
    try:
        assert env.env.workers == 2 and env.num_envs == 2
    finally:
        env.close()


# --------------------------------------------------------------------------- fine-tuning

#: The source policy's constant mean action (tanh of the mu bias) and its tiny spread.
SOURCE_MEAN, SOURCE_LOG_STD, SOURCE_ENT_COEF = np.tanh(1.5), -4.0, 0.3


@pytest.fixture(scope="module")
def source_model(tmp_path_factory) -> Path:
    """A SAC model of the tiny networks (seed 7, not the fine-tune's 0) whose actor asks
    for ~0.905 on every axis with a spread of ~0.02, and an entropy coefficient of 0.3."""
    import torch

    cfg = tiny(seed=7)
    env = training.make_env(cfg)
    model = training.make_model(cfg, env)
    for opt in (model.actor.optimizer, model.critic.optimizer, model.ent_coef_optimizer):
        for group in opt.param_groups:  # one Adam step: optimiser states to carry over
            for p in group["params"]:
                p.grad = torch.ones_like(p)
        opt.step()
    with torch.no_grad():
        model.actor.mu.weight.zero_()
        model.actor.mu.bias.fill_(1.5)
        model.actor.log_std.weight.zero_()
        model.actor.log_std.bias.fill_(SOURCE_LOG_STD)
        model.log_ent_coef.fill_(float(np.log(SOURCE_ENT_COEF)))
    path = tmp_path_factory.mktemp("source") / "source.zip"
    model.save(path)
    env.close()
    return path


def _state(path: Path) -> dict[str, np.ndarray]:
    """Networks, entropy coefficient and the optimisers' Adam moments of a model file."""
    model = SAC.load(path, device="cpu")
    state = {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}
    state["log_ent_coef"] = model.log_ent_coef.detach().numpy().copy()
    for name in ("actor", "critic", "ent_coef"):
        opt = model.ent_coef_optimizer if name == "ent_coef" else getattr(model, name).optimizer
        for i, st in opt.state_dict()["state"].items():
            for key in ("exp_avg", "exp_avg_sq", "step"):
                state[f"{name}.optimizer.{i}.{key}"] = st[key].numpy().copy()
    return state


def _buffer_actions(ckpt: Path) -> np.ndarray:
    with (ckpt / "replay_buffer.pkl").open("rb") as fh:
        buf = pickle.load(fh)
    n = buf.buffer_size if buf.full else buf.pos
    return buf.actions[:n].reshape(-1, 3)


def test_fine_tuning_starts_from_the_loaded_model(tmp_path, source_model):
    """Before the first update (learning_starts > steps) the run's networks -- actor,
    critics, target critics -- and entropy coefficient are the source model's; its warm-up
    flew the source policy's stochastic actions (~0.905 +- 0.02), not uniform ones."""
    cfg = tiny(
        steps=400,
        learning_starts=1000,
        eval_every=0,
        checkpoint_every=0,
        init_model=str(source_model),
    )
    training.train(cfg, tmp_path / "r")
    src, got = _state(source_model), _state(tmp_path / "r" / "final_model.zip")
    assert set(src) == set(got) and any(k.startswith("critic_target") for k in got)
    assert {
        "actor.optimizer.0.exp_avg",
        "critic.optimizer.0.exp_avg",
        "ent_coef.optimizer.0.exp_avg",
    } <= set(got)
    for key in src:
        np.testing.assert_array_equal(got[key], src[key], err_msg=key)
    fresh = _state_of_fresh(tiny())
    assert not np.array_equal(fresh["actor.latent_pi.0.weight"], src["actor.latent_pi.0.weight"])
    ckpt, _ = training.latest_checkpoint(tmp_path / "r")
    actions = _buffer_actions(ckpt)
    assert actions.shape == (400, 3)
    assert np.all(np.abs(actions.mean(axis=0) - SOURCE_MEAN) < 0.02)
    assert actions.std(axis=0).max() < 0.05 and actions.std(axis=0).min() > 0.0  # stochastic


def _state_of_fresh(cfg: training.TrainConfig) -> dict[str, np.ndarray]:
    env = training.make_env(cfg)
    model = training.make_model(cfg, env)
    env.close()
    return {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_fine_tuning_updates_from_the_loaded_model(tmp_path, source_model):
    """After learning_starts the gradient updates run (the networks move from the source's)
    and the run records the source: run.json and config.toml (path, sha256)."""
    from fdm_explorer.learning.finetune import file_sha256

    cfg = tiny(
        steps=400,
        learning_starts=200,
        eval_every=0,
        checkpoint_every=0,
        init_model=str(source_model),
    )
    r = training.train(cfg, tmp_path / "r")
    assert r["gradient_steps"] > 0
    src, got = _state(source_model), _state(tmp_path / "r" / "final_model.zip")
    assert not np.array_equal(got["actor.mu.bias"], src["actor.mu.bias"])
    # 100 Adam updates of lr 1e-3 move a weight by 0.1 at most: it started at the source's
    assert np.abs(got["actor.mu.bias"] - src["actor.mu.bias"]).max() < 0.11
    run = json.loads((tmp_path / "r" / "run.json").read_text())
    assert run["init_model"] == {
        "path": str(source_model.resolve()),
        "sha256": file_sha256(source_model),
    }
    text = (tmp_path / "r" / "config.toml").read_text()
    assert f"init_model sha256: {file_sha256(source_model)}" in text
    assert training.load_config(tmp_path / "r" / "config.toml").init_model == str(
        source_model.resolve()
    )


def test_resume_of_a_fine_tuning_run_keeps_the_policy_warm_up(tmp_path, source_model):
    """Killed (here: stopped) at 400 of its steps, resumed to 800, still before
    learning_starts: every buffered action is the source policy's."""
    run_dir = tmp_path / "r"
    flags = [
        "--level",
        "1",
        "--n-envs",
        "4",
        "--eval-every",
        "0",
        "--checkpoint-every",
        "400",
        "--no-progress",
        "--hyperparams",
        "net_arch=[16,16]",
        "batch_size=32",
        "learning_starts=2000",
        "buffer_size=20000",
        "log_every=200",
    ]
    assert (
        main(
            [
                "train",
                "--steps",
                "400",
                *flags,
                "--run-dir",
                str(run_dir),
                "--init-model",
                str(source_model),
            ]
        )
        == 0
    )
    assert main(["train", "--resume", str(run_dir), "--steps", "800"]) == 0
    ckpt, state = training.latest_checkpoint(run_dir)
    assert state["timesteps"] == 800
    actions = _buffer_actions(ckpt)
    assert actions.shape == (800, 3)
    assert np.all(np.abs(actions - SOURCE_MEAN) < 0.15)  # uniform would fill [-1, 1]
    np.testing.assert_array_equal(
        _state(run_dir / "final_model.zip")["actor.mu.bias"], _state(source_model)["actor.mu.bias"]
    )


def _model_with_spaces(path: Path, obs: int, act: int) -> Path:
    import gymnasium as gym

    class Env(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (obs,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (act,), np.float32)

    SAC("MlpPolicy", Env(), policy_kwargs={"net_arch": [16, 16]}, device="cpu").save(path)
    return path


def _text_file(path: Path) -> Path:
    path.write_text("not a model")
    return path


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (
            lambda d: _model_with_spaces(d / "m.zip", 5, 3),
            ["does not fit", "(5,) / (3,)", "(12,) / (3,)"],
        ),
        (
            lambda d: _model_with_spaces(d / "m.zip", 12, 2),
            ["does not fit", "(12,) / (2,)", "(12,) / (3,)"],
        ),
        (lambda d: d / "none.zip", ["does not exist", "none.zip"]),
        (lambda d: _text_file(d / "m.zip"), ["not a zip file"]),
    ],
)
def test_bad_init_model_is_one_line_and_writes_nothing(tmp_path, capsys, make, words):
    path = make(tmp_path)
    run_dir = tmp_path / "r"
    assert (
        main(
            [
                "train",
                "--steps",
                "400",
                *TINY_FLAGS,
                "--run-dir",
                str(run_dir),
                "--init-model",
                str(path),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert not run_dir.exists()


def test_init_model_of_other_networks_is_one_line(tmp_path, capsys, source_model):
    assert (
        main(
            [
                "train",
                "--steps",
                "400",
                *TINY_FLAGS,
                "net_arch=[32,32]",
                "--run-dir",
                str(tmp_path / "r"),
                "--init-model",
                str(source_model),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "net_arch [16, 16]" in err[0] and "[32, 32]" in err[0], err


@pytest.mark.slow
def test_init_model_through_the_console_script(tmp_path, source_model):
    run_dir = tmp_path / "r"
    proc = _train_process(
        [
            "--steps",
            "200",
            *TINY_FLAGS,
            "learning_starts=1000",
            "--run-dir",
            str(run_dir),
            "--init-model",
            str(source_model),
        ]
    )
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()
    assert json.loads((run_dir / "run.json").read_text())["init_model"]["path"] == str(
        source_model.resolve()
    )
    np.testing.assert_array_equal(
        _state(run_dir / "final_model.zip")["actor.mu.bias"], _state(source_model)["actor.mu.bias"]
    )
