"""``sac_update = "lean"``: SAC's gradient steps with less work each (issue 29 item 5), the
same update as stable-baselines3's to float rounding, recorded in the run and kept on
``--resume``."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from test_train import tiny  # noqa: E402

from fdm_explorer.learning import sb3_internals  # noqa: E402
from fdm_explorer.learning import train as training  # noqa: E402


def test_polyak_foreach_equals_sb3s_polyak_update():
    from stable_baselines3.common.utils import polyak_update

    gen = torch.Generator().manual_seed(3)
    params = [torch.randn(s, generator=gen) for s in ((128, 20), (128,), (1, 128))]
    targets = [torch.randn(p.shape, generator=gen) for p in params]
    theirs = [t.clone() for t in targets]
    for tau in (0.005, 0.3, 1.0):
        sb3_internals.polyak_foreach(params, targets, tau)
        polyak_update(params, theirs, tau)
        for a, b in zip(targets, theirs, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
    # tau 1 copies the params (the targets moved, not just agreed with each other)
    for a, p in zip(targets, params, strict=True):
        torch.testing.assert_close(a, p, rtol=0, atol=1e-6)


def _filled_buffer(n_envs: int = 3, slots: int = 50, fill: int = 37):
    """An SB3 ReplayBuffer whose every stored field encodes its (slot, env): obs k,
    next obs k + 0.5, action k / 1000, reward -k, done and timeout by pattern."""
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_space = spaces.Box(-1e6, 1e6, (4,), np.float32)
    act_space = spaces.Box(-1e6, 1e6, (2,), np.float32)
    buf = ReplayBuffer(slots, obs_space, act_space, device="cpu", n_envs=n_envs)
    for t in range(fill):
        k = (t * n_envs + np.arange(n_envs)).astype(np.float32)
        buf.add(
            np.repeat(k[:, None], 4, 1),
            np.repeat(k[:, None] + 0.5, 4, 1),
            np.repeat(k[:, None] / 1000, 2, 1),
            -k,
            (k % 3 == 0),
            [{"TimeLimit.truncated": bool(x % 2 == 0)} for x in k],
        )
    return buf


def test_lean_sample_is_sb3s_sample_of_stored_transitions():
    buf = _filled_buffer()
    np.random.seed(11)  # noqa: NPY002 (SB3 samples from the global RNG)
    theirs = buf.sample(256)
    np.random.seed(11)  # noqa: NPY002 (SB3 samples from the global RNG)
    mine = sb3_internals.lean_sample(buf, 256)
    for name, a, b in zip(theirs._fields, theirs, mine, strict=True):
        if a is not None:
            assert b.dtype == a.dtype and b.shape == a.shape, name
            torch.testing.assert_close(b, a, rtol=0, atol=0, msg=name)
    # each row is one stored transition: every field encodes the same (slot, env)
    k = mine.observations[:, 0]
    assert (mine.observations == k[:, None]).all() and k.max() < 37 * 3
    torch.testing.assert_close(mine.next_observations[:, 0], k + 0.5)
    torch.testing.assert_close(mine.actions[:, 1], k / 1000)
    torch.testing.assert_close(mine.rewards[:, 0], -k)
    # done only where the episode ended and not by the time limit (SB3's bootstrapping)
    expect = ((k % 3 == 0) & (k % 2 != 0)).float()
    torch.testing.assert_close(mine.dones[:, 0], expect)
    assert 0 < expect.sum() < len(expect)


def test_lean_sample_follows_a_replaced_buffer():
    buf = _filled_buffer()
    views = sb3_internals._BufferViews(buf)
    other = _filled_buffer()
    other.observations += 1000.0  # (next_observations etc. as before)
    mine = sb3_internals.lean_sample(other, 64, views)
    assert (mine.observations >= 1000).all()


def _model_pair(tmp_path):
    """A SAC trained a little, loaded twice from the same file: as SB3's SAC and as the
    lean SAC, sharing one replay buffer."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    cfg = tiny(steps=600, learning_starts=200, batch_size=64)
    env = training.make_env(cfg)
    model = training.make_model(cfg, env)
    model.set_logger(configure(None, []))
    model.learn(total_timesteps=600)
    blob = io.BytesIO()
    model.save(blob)
    out = []
    for cls in (SAC, sb3_internals.lean(SAC)):
        blob.seek(0)
        m = cls.load(blob, env=env, device="cpu")
        m.replay_buffer = model.replay_buffer
        m.set_logger(configure(None, []))
        out.append(m)
    return out, env


@pytest.mark.slow
def test_lean_train_is_sb3s_train_to_float_rounding(tmp_path):
    (theirs, mine), env = _model_pair(tmp_path)
    before = {k: v.clone() for k, v in mine.policy.state_dict().items()}
    for m in (theirs, mine):
        np.random.seed(5)  # noqa: NPY002 (SB3 samples from the global RNG)
        torch.manual_seed(5)
        m.train(gradient_steps=4, batch_size=64)
    a, b = theirs.policy.state_dict(), mine.policy.state_dict()
    moved = [k for k in a if not torch.equal(b[k], before[k])]
    # actor, critics and target critics all moved: the update ran, not just agreed
    for part in ("actor.", "critic.", "critic_target."):
        assert any(k.startswith(part) for k in moved), part
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=0, atol=1e-5, msg=k)
    torch.testing.assert_close(mine.log_ent_coef, theirs.log_ent_coef, rtol=0, atol=1e-6)
    assert mine._n_updates == theirs._n_updates
    assert all(p.requires_grad for p in mine.critic.parameters())
    env.close()


@pytest.mark.slow
def test_sac_update_recorded_and_kept_on_resume(tmp_path, monkeypatch):
    calls = []
    lean_train = sb3_internals.LeanUpdates.train

    def counted(self, *args, **kwargs):
        calls.append(1)
        return lean_train(self, *args, **kwargs)

    monkeypatch.setattr(sb3_internals.LeanUpdates, "train", counted)
    run_dir = tmp_path / "r"
    training.train(tiny(steps=1000, eval_every=0, sac_update="lean"), run_dir)
    assert json.loads((run_dir / "run.json").read_text())["sac_update"] == "lean"
    assert training.load_config(run_dir / "config.toml").sac_update == "lean"
    assert len(calls) == (1000 - 200) // 4  # each batch step after the warm-up
    text = (run_dir / "config.toml").read_text()
    (run_dir / "config.toml").write_text(text.replace('sac_update = "lean"', 'sac_update = "sb3"'))
    with pytest.raises(ValueError, match=r"sac_update \(lean -> sb3\)"):
        training.resume(run_dir, steps=1400)
    (run_dir / "config.toml").write_text(text)
    calls.clear()
    training.resume(run_dir, steps=1400)
    assert len(calls) == 400 // 4  # the resumed run updates the lean way too
    run = json.loads((run_dir / "run.json").read_text())
    assert [r["sac_update"] for r in run["resumes"]] == ["lean"]


def test_sac_update_default_and_bad_value():
    assert training.TrainConfig().sac_update == "sb3"
    with pytest.raises(ValueError, match="sac_update = 'fast' is not one of sb3, lean"):
        training.config_from(sac_update="fast")


def test_the_fast_file_changes_only_the_cost_of_a_gradient_step():
    """``--config fast`` (issue 29 item 5): the defaults' recipe (envs, update-to-data
    ratio, learning rate, warm-up, buffer) with the lean update, 2 x 64 networks and
    128-transition minibatches."""
    fast, base = training.load_config("fast").to_dict(), training.TrainConfig().to_dict()
    changed = {k: fast[k] for k in fast if fast[k] != base[k]}
    assert changed == {"sac_update": "lean", "net_arch": [64, 64], "batch_size": 128}


@pytest.mark.slow
def test_a_fast_run_trains_those_networks(tmp_path):
    from stable_baselines3 import SAC

    training.train(training.load_config("fast", tiny(steps=600, eval_every=0)), tmp_path / "r")
    model = SAC.load(tmp_path / "r" / "final_model.zip", device="cpu")
    widths = [m.out_features for m in model.actor.latent_pi if hasattr(m, "out_features")]
    assert widths == [64, 64] and model.batch_size == 128
    assert json.loads((tmp_path / "r" / "run.json").read_text())["sac_update"] == "lean"
