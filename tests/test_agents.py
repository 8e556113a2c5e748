"""Trained agents: loading a SAC model file (checked, one-line errors naming the file),
flying it as a batched deterministic policy, and ``evaluate`` / ``baselines --model``."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import PPO, SAC

import fdm_explorer  # noqa: F401  (registers the env)
from fdm_explorer.cli import main
from fdm_explorer.evaluation.runner import evaluate
from fdm_explorer.policies import agents
from fdm_explorer.policies.agents import AgentPolicy, load_agent, shipped_agent_path
from fdm_explorer.policies.baselines import BASELINES

SHORT = 'name = "short"\n[episode]\nduration_s = 8.0\n'  # 20 steps at level 3


def tiny() -> dict:
    """Keyword arguments of a tiny model (fresh: SB3 adds to ``policy_kwargs``)."""
    return {"policy_kwargs": {"net_arch": [8, 8]}, "device": "cpu", "seed": 0}


class OtherSpaces(gym.Env):
    """An env with the tracking task's observation and another action space."""

    def __init__(self, action_space: spaces.Box) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(12,), dtype=np.float32)
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(12, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(12, dtype=np.float32), 0.0, False, True, {}


def _rewrite(
    src: Path, dst: Path, replace: dict[str, bytes], compression: int = zipfile.ZIP_DEFLATED
) -> Path:
    """Copy the model zip ``src`` to ``dst`` with some members' bytes replaced."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w", compression) as b:
        for name in a.namelist():
            b.writestr(name, replace.get(name, a.read(name)))
    return dst


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    """A tiny SAC agent trained for 50 steps, and model files broken in every way."""
    d = tmp_path_factory.mktemp("models")
    env = gym.make("fdm_explorer/Explorer-v0", level=1)
    sac = SAC("MlpPolicy", env, learning_starts=0, batch_size=16, buffer_size=500, **tiny())
    sac.learn(50)
    good = d / "sac-tiny.zip"
    sac.save(good)
    raw = good.read_bytes()
    out = {
        "good": good,
        "missing": d / "nowhere" / "model.zip",
        "directory": d / "folder.zip",
        "empty": d / "empty.zip",
        "text": d / "notes.zip",
        "truncated": d / "half.zip",
        "other zip": d / "photos.zip",
        "ppo": d / "ppo.zip",
        "pendulum": d / "pend.zip",
        "action bounds": d / "wide.zip",
        "action size": d / "two.zip",
    }
    out["directory"].mkdir()
    out["empty"].write_bytes(b"")
    out["text"].write_text("not a model\n")
    out["truncated"].write_bytes(raw[: len(raw) // 2])
    out["garbage data"] = _rewrite(good, d / "garbage.zip", {"data": b"\x00\xff garbage"})
    out["data not json"] = _rewrite(good, d / "badjson.zip", {"data": b"{not json"})
    out["data a list"] = _rewrite(good, d / "list.zip", {"data": b"[1, 2]"})
    out["garbage weights"] = _rewrite(good, d / "badpth.zip", {"policy.pth": b"junk"})
    crc = out["crc"] = _rewrite(good, d / "crc.zip", {}, compression=zipfile.ZIP_STORED)
    with zipfile.ZipFile(crc) as z:
        info = z.getinfo("data")
    blob = bytearray(crc.read_bytes())  # flip a byte of the stored 'data' member
    blob[info.header_offset + 30 + len(info.filename) + len(info.extra) + 5] ^= 0xFF
    crc.write_bytes(bytes(blob))
    with zipfile.ZipFile(out["other zip"], "w") as z:
        z.writestr("holiday.txt", "sun")
    PPO("MlpPolicy", env, n_steps=16, batch_size=16, **tiny()).save(out["ppo"])
    SAC("MlpPolicy", "Pendulum-v1", **tiny()).save(out["pendulum"])
    SAC("MlpPolicy", OtherSpaces(spaces.Box(-2.0, 2.0, (3,), np.float32)), **tiny()).save(
        out["action bounds"]
    )
    SAC("MlpPolicy", OtherSpaces(spaces.Box(-1.0, 1.0, (2,), np.float32)), **tiny()).save(
        out["action size"]
    )
    env.close()
    return out


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(SHORT)
    return str(path)


# ------------------------------------------------------------------ loading, acting


def test_load_gives_a_sac_model_on_the_cpu(models):
    model = load_agent(models["good"])
    assert isinstance(model, SAC) and model.device.type == "cpu"
    assert model.observation_space.shape == (12,)
    assert model.action_space == spaces.Box(-1.0, 1.0, (3,), np.float32)


def test_policy_acts_as_sb3_predicts(models):
    """A batch (n, 12) -> (n, 3) float32 in [-1, 1], each row SB3's deterministic action;
    a single (12,) observation gives that row's action."""
    model = load_agent(models["good"])
    pol = AgentPolicy(model, name="tiny")
    obs = np.random.default_rng(1).uniform(-1, 1, (257, 12)).astype(np.float32)
    act = pol.act(obs)
    assert act.shape == (257, 3) and act.dtype == np.float32
    assert np.all(np.abs(act) <= 1.0)
    want, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(act, want, atol=1e-6)
    assert not np.allclose(act, act[0])  # depends on the observation
    np.testing.assert_allclose(pol.act(obs[7]), want[7], atol=1e-6)
    assert pol.act(obs[7]).shape == (3,)
    np.testing.assert_array_equal(pol.act(obs), act)  # deterministic
    got, state = pol.predict(obs, deterministic=True)
    np.testing.assert_array_equal(got, act)
    assert state is None and pol.name == "tiny"


def test_fast_loaded_policy_acts_exactly_as_the_full_model(models):
    """load_policy builds only the policy network: the same actions, bit for bit, as the
    policy of the full model (and torch's thread count is left as it was)."""
    import torch

    from fdm_explorer.policies.agents import load_policy

    full = AgentPolicy(load_agent(models["good"]))
    fast = load_policy(models["good"])
    assert not isinstance(fast.model, SAC) and fast.name == Path(models["good"]).stem
    assert fast.obs_size == 12
    obs = np.random.default_rng(2).uniform(-1, 1, (513, 12)).astype(np.float32)
    threads = torch.get_num_threads()
    np.testing.assert_array_equal(fast.act(obs), full.act(obs))
    np.testing.assert_array_equal(fast.act(obs[3]), full.act(obs[3]))
    assert torch.get_num_threads() == threads


@pytest.mark.parametrize("shape", [(5, 11), (13,), (2, 3, 12)])
def test_policy_rejects_wrong_observation_shapes(models, shape):
    pol = AgentPolicy(load_agent(models["good"]))
    with pytest.raises(ValueError, match=r"shape \(n, 12\)"):
        pol.act(np.zeros(shape, dtype=np.float32))


def test_kinematic_evaluation_is_one_batch_of_1000(models, short):
    """1000 kinematic episodes go through the policy in one batch each step."""
    pol = AgentPolicy(load_agent(models["good"]))
    sizes = []
    act = pol.act
    pol.act = lambda obs: (sizes.append(len(obs)), act(obs))[1]
    s = evaluate("tiny", episodes=1000, scenario=short, policy=pol)
    assert s["episodes"] == 1000 and s["policy"] == "tiny"
    assert sizes and set(sizes) == {1000}


# ------------------------------------------------------------------ bad model files

#: what the one error line must say of each broken file
BAD = {
    "missing": "does not exist",
    "directory": "is a directory",
    "empty": "is empty",
    "text": "not a zip file",
    "truncated": "truncated",
    "garbage data": "'data' member is not stable-baselines3's JSON",
    "data not json": "'data' member is not stable-baselines3's JSON",
    "data a list": "'data' member is not stable-baselines3's JSON",
    "garbage weights": "stable-baselines3 cannot load it",
    "crc": "fails its CRC check",
    "other zip": "not a stable-baselines3 model",
    "ppo": "not a SAC model",
    "pendulum": "observation space expected Box((12,), float32) ('paper') or "
    "Box((19,), float32) ('aircraft'), got Box((3,), float32)",
    "action bounds": "action space expected Box(-1, 1, (3,), float32), got Box(-2, 2, (3,)",
    "action size": "action space expected Box(-1, 1, (3,), float32), got Box(-1, 1, (2,)",
}


@pytest.mark.parametrize("kind", BAD)
def test_bad_model_file_is_one_line_naming_it(models, kind):
    from fdm_explorer.policies.agents import load_policy

    path = models[kind]
    for load in (load_agent, load_policy):
        with pytest.raises(ValueError) as err:
            load(path)
        text = str(err.value)
        assert "\n" not in text and len(text) < 300, text
        assert repr(str(path)) in text and BAD[kind] in text, text


@pytest.mark.parametrize("kind", ["truncated", "ppo", "pendulum"])
def test_evaluate_bad_model_exits_2_with_one_line(models, kind, capsys):
    assert main(["evaluate", "--model", str(models[kind]), "--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fdm-explorer: error: model file ")
    assert str(models[kind]) in err[0] and BAD[kind] in err[0]


def test_baselines_bad_model_exits_2_before_flying(models, capsys, monkeypatch):
    flown = []
    monkeypatch.setattr(
        "fdm_explorer.evaluation.runner.run_episodes", lambda *a, **k: flown.append(1)
    )
    assert main(["baselines", "--model", str(models["empty"]), "--episodes", "2"]) == 2
    assert "is empty" in capsys.readouterr().err and not flown


# ------------------------------------------------------------------ command line


def test_evaluate_model_json_has_the_baselines_keys(models, short, capsys):
    """Same keys as a baseline's summary plus ``model``; ``policy`` is the file's stem."""
    argv = ["--episodes", "6", "--scenario", short, "--seed", "4", "--json"]
    assert main(["evaluate", "--policy", "pursuit", *argv]) == 0
    base = json.loads(capsys.readouterr().out)
    assert main(["evaluate", "--model", str(models["good"]), *argv]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    s = json.loads(out)
    assert set(s) == set(base) | {"model"}
    assert s["policy"] == "sac-tiny" and s["model"] == str(models["good"])
    assert (s["episodes"], s["seed"], s["scenario"]) == (6, 4, "short")


def test_evaluate_model_table(models, short, capsys):
    assert (
        main(["evaluate", "--model", str(models["good"]), "--episodes", "3", "--scenario", short])
        == 0
    )
    out = capsys.readouterr().out
    assert out.startswith("sac-tiny: scenario short") and "capture rate" in out


@pytest.mark.parametrize(
    "argv, words",
    [
        (["evaluate"], ["--policy", "--model", "required"]),
        (["evaluate", "--policy", "pn", "--model", "x.zip"], ["not allowed"]),
    ],
)
def test_evaluate_needs_one_of_policy_or_model(argv, words, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words)


def test_baselines_with_model_flies_the_same_episodes(models, short, capsys):
    """The agent's column is its ``evaluate`` summary on the same episodes, beside every
    baseline's."""
    argv = ["--episodes", "5", "--scenario", short, "--seed", "3"]
    assert main(["baselines", "--model", str(models["good"]), *argv, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [s["policy"] for s in table] == [*BASELINES, "sac-tiny"]
    assert main(["evaluate", "--model", str(models["good"]), *argv, "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    for s in (table[-1], alone):
        s.pop("wall_s")
    assert table[-1] == alone
    assert main(["baselines", "--model", str(models["good"]), *argv]) == 0
    head = capsys.readouterr().out.splitlines()[1].split()
    assert head == [*BASELINES, "sac-tiny"]


def test_model_named_like_a_baseline_leaves_the_baseline_alone(models, short, tmp_path, capsys):
    named = tmp_path / "pn.zip"
    named.write_bytes(models["good"].read_bytes())
    argv = ["--episodes", "4", "--scenario", short, "--json"]
    assert main(["baselines", "--model", str(named), *argv]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [s["policy"] for s in table] == [*BASELINES, "pn"]
    assert "model" not in table[3] and table[-1]["model"] == str(named)
    assert main(["evaluate", "--policy", "pn", *argv]) == 0
    base = json.loads(capsys.readouterr().out)
    assert table[3]["mar"] == base["mar"] != table[-1]["mar"]


# ------------------------------------------------------------------ shipped agents


def test_shipped_agent_path(tmp_path, monkeypatch):
    monkeypatch.setattr(agents, "AGENTS_DIR", tmp_path)
    with pytest.raises(
        ValueError,
        match=r"no shipped agent sac-kinematic-level3\.zip .* "
        r"\(shipped: none\)",
    ):
        shipped_agent_path()
    (tmp_path / "sac-jsbsim-level2.zip").write_bytes(b"PK")
    assert shipped_agent_path("jsbsim", 2) == tmp_path / "sac-jsbsim-level2.zip"
    with pytest.raises(ValueError, match=r"shipped: sac-jsbsim-level2\.zip"):
        shipped_agent_path("kinematic", 4)
    with pytest.raises(ValueError, match="unknown dynamics 'x-plane'"):
        shipped_agent_path("x-plane")
    with pytest.raises(ValueError, match="level 7 is not one of 1, 2, 3, 4"):
        shipped_agent_path(level=7)


def test_agents_dir_is_the_repositorys_data_agents():
    assert agents.AGENTS_DIR == Path(fdm_explorer.__file__).resolve().parents[1] / "data" / "agents"


# ------------------------------------------------------------------ demo


def test_demo_flies_the_agent_beside_the_best_baseline(models, short, tmp_path, capsys):
    fig = tmp_path / "demo.png"
    assert (
        main(
            [
                "demo",
                "--model",
                str(models["good"]),
                "--scenario",
                short,
                "--episodes",
                "3",
                "--figure",
                str(fig),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    header = out.splitlines()[1].split()
    assert header == ["sac-tiny", "pursuit-speed"]
    assert "trained agent" in out and fig.stat().st_size > 10_000


def test_demo_flies_the_shipped_agent_of_the_level(monkeypatch, models, short, tmp_path, capsys):
    from fdm_explorer.policies import agents

    shipped = tmp_path / "agents"
    shipped.mkdir()
    (shipped / "sac-kinematic-level2.zip").write_bytes(models["good"].read_bytes())
    monkeypatch.setattr(agents, "AGENTS_DIR", shipped)
    fig = tmp_path / "demo.png"
    assert (
        main(["demo", "--level", "2", "--scenario", short, "--episodes", "2", "--figure", str(fig)])
        == 0
    )
    assert capsys.readouterr().out.splitlines()[1].split() == [
        "sac-kinematic-level2",
        "pursuit-speed",
    ]
    assert (
        main(["demo", "--level", "1", "--scenario", short, "--episodes", "2", "--figure", str(fig)])
        == 0
    )
    out = capsys.readouterr().out
    assert "no trained agent ships" in out and out.splitlines()[1].split() == ["pursuit-speed"]


def test_demo_with_a_broken_model_is_one_line(models, capsys):
    assert main(["demo", "--model", str(models["truncated"])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(models["truncated"]) in err


# ------------------------------------------------------------------ a model's own task


def test_trained_task_is_read_from_beside_the_model(tmp_path):
    """A shipped agent's task comes from its report, a run's from its config.toml (also
    for a checkpoint's model two folders down); a bare file has none."""
    task, where = agents.trained_task(agents.AGENTS_DIR / "sac-kinematic-level2.zip")
    assert where.name == "sac-kinematic-level2.json"
    assert task["scenario"] == "explorer" and task["level"] == 2
    assert "target" not in task  # None: the scenario's own
    task, _ = agents.trained_task(agents.AGENTS_DIR / "sac-jsbsim-level3.zip")
    assert (task["scenario"], task["dynamics"]) == ("explorer-f16", "jsbsim")
    run = tmp_path / "run"
    (run / "checkpoints" / "step-10").mkdir(parents=True)
    (run / "config.toml").write_text(
        'dynamics = "jsbsim"\nscenario = "explorer-f16"\nlevel = 2\ntarget = "weave"\n'
    )
    for model in (run / "best_model.zip", run / "checkpoints" / "step-10" / "model.zip"):
        task, where = agents.trained_task(model)
        assert where == run / "config.toml"
        assert task == {
            "dynamics": "jsbsim",
            "scenario": "explorer-f16",
            "level": 2,
            "target": "weave",
        }
    assert agents.trained_task(tmp_path / "alone.zip") is None


@pytest.mark.parametrize("dynamics", ["kinematic", "jsbsim"])
def test_a_models_map_rule_and_aircraft_are_taken_only_on_its_own_back_end(
    dynamics, tmp_path, capsys
):
    """A model trained on the kinematic back end under ``clip`` with the paper's UCAV: flown
    there, it takes its level, map rule and aircraft; flown on JSBSim, only its level (the
    rule and the airframe are the back end's own there)."""
    import argparse

    from fdm_explorer.cli.options import apply_model_task

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(
        'dynamics = "kinematic"\nscenario = "explorer"\n'
        'level = 2\nboundary = "clip"\naircraft = "paper-ucav"\n'
    )
    (run / "best_model.zip").write_bytes(b"")
    args = argparse.Namespace(
        model=str(run / "best_model.zip"),
        dynamics=dynamics,
        scenario=None,
        level=None,
        target=None,
        boundary=None,
        tau=None,
        aircraft=None,
    )
    apply_model_task(args)
    own = dynamics == "kinematic"
    assert (args.scenario, args.level) == ("explorer", 2)
    assert args.boundary == ("clip" if own else None)
    assert args.aircraft == ("paper-ucav" if own else None)
    assert ("--boundary clip" in capsys.readouterr().err) == own


def test_evaluate_model_flies_its_own_task_unless_told(capsys):
    """``evaluate --model`` of the level-2 agent flies level 2 (said on stderr); a named
    ``--level`` wins; a baseline keeps the shipped scenario's level."""
    model = str(agents.AGENTS_DIR / "sac-kinematic-level2.zip")
    assert main(["evaluate", "--model", model, "--episodes", "2", "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["level"] == 2
    assert "flies the task it was trained on" in out.err and "--level 2" in out.err
    assert main(["evaluate", "--model", model, "--episodes", "2", "--level", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["level"] == 3
    assert main(["evaluate", "--policy", "pursuit", "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["level"] == 3
