"""The one place the training reaches into stable-baselines3's internals (SB3 2.x), each
where SB3 has no public API for what the run needs. Everything else uses SB3's public API
(``SAC.load(..., force_reset=True)`` starts fresh episodes after a resume, callbacks read
``self.locals`` and ``self.training_env``).

- :func:`tensorboard_logger`: SB3's ``TensorBoardOutputFormat`` opens its own
  ``SummaryWriter`` and takes no ``purge_step``, which a resumed run needs (TensorBoard
  must drop the points the lost steps logged): the format is built around a writer of ours.
- :func:`gradient_steps`: SB3 counts the gradient steps in ``_n_updates`` and only logs
  it (``train/n_updates``); a run records it in its checkpoints, evaluations and result.
- :class:`PolicyWarmupSAC`: SAC's warm-up (uniform random actions for the first
  ``learning_starts`` steps) has no switch; its one hook is the protected
  ``_sample_action``.
- :func:`overlapped`: SB3's ``learn`` runs ``collect_rollouts`` then ``train``, one after
  the other, with no hook between a step's ``step_async`` and its ``step_wait``; the
  overlapped SAC defers ``train`` (SB3 calls it by keyword) to the next env step, where
  the env's ``between_steps`` runs it (:class:`fdm_explorer.learning.vec_env.SB3VecEnv`).
- :func:`lean`: SAC's gradient steps for a small MLP on a CPU (``sac_update = "lean"``,
  :class:`LeanUpdates`), sampling SB3's buffer arrays directly (:func:`lean_sample`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat


def tensorboard_logger(folder: Path, purge_step: int | None = None) -> Logger:
    """An SB3 logger writing TensorBoard events into ``folder``; ``purge_step`` (resume)
    tells TensorBoard to drop the points at and after that step from the earlier files."""
    from torch.utils.tensorboard import SummaryWriter

    folder.mkdir(parents=True, exist_ok=True)
    # TensorBoardOutputFormat(folder) would open a SummaryWriter without purge_step (and
    # an events file beside ours): set the two attributes its __init__ sets instead.
    out = TensorBoardOutputFormat.__new__(TensorBoardOutputFormat)
    out.writer = SummaryWriter(log_dir=str(folder), purge_step=purge_step)
    out._is_closed = False
    return Logger(str(folder), [out])


def gradient_steps(model: Any) -> int:
    """The gradient steps ``model`` (an SB3 off-policy algorithm) has taken, over all its
    ``learn`` calls and reloads (SB3's ``_n_updates``, saved with the model)."""
    return int(model._n_updates)


class PolicyWarmupSAC(SAC):
    """SAC whose warm-up steps take the policy's stochastic actions (not uniform ones);
    gradient updates still wait for ``learning_starts`` steps (the fine-tuning SAC of
    :mod:`fdm_explorer.learning.finetune`)."""

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        # SB3 samples the action space while num_timesteps < learning_starts: 0 makes
        # every step, warm-up included, sample the policy.
        return super()._sample_action(0, action_noise, n_envs)


class OverlappedUpdates:
    """Mixin for an SB3 SAC: the gradient steps that ``learn`` asks for after a batch step
    run during the next batch step, while the env worker processes fly it (the env's
    ``between_steps`` is :meth:`run_pending`). That step's actions were sampled before
    (``collect_rollouts`` samples, then steps): the actors fly the policy one update
    older, as in Ape-X-style learners; each transition is stored once its step is back,
    so what is stored is what the workers flew. The last batch's updates run when
    ``learn`` returns; a run stopped and resumed from a checkpoint skips the one update
    that was pending then (2 gradient steps of ~10^4 in a run, at the defaults)."""

    _pending: tuple[int, int] | None = None

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self._pending = (gradient_steps, batch_size)

    def run_pending(self) -> None:
        """The deferred gradient steps, if any (then the policy back in acting mode)."""
        if self._pending is None:
            return
        gradient_steps, batch_size = self._pending
        self._pending = None
        super().train(gradient_steps, batch_size)  # type: ignore[misc]
        self.policy.set_training_mode(False)  # type: ignore[attr-defined]

    def learn(self, *args: Any, **kwargs: Any) -> Any:
        out = super().learn(*args, **kwargs)  # type: ignore[misc]
        self.run_pending()
        return out

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_pending"]  # type: ignore[misc]


def overlapped(sac_class: type) -> type:
    """``sac_class`` (SAC or a subclass) with :class:`OverlappedUpdates`."""
    return type(f"Overlapped{sac_class.__name__}", (OverlappedUpdates, sac_class), {})


def polyak_foreach(params: list[Any], targets: list[Any], tau: float) -> None:
    """SB3's ``polyak_update`` (``target = (1 - tau) target + tau param``, in place, no
    grad) as one fused ``torch._foreach_lerp_`` over all the tensors."""
    import torch

    with torch.no_grad():
        torch._foreach_lerp_(targets, params, tau)


class _BufferViews:
    """torch views sharing the memory of an SB3 ``ReplayBuffer``'s arrays, flattened to
    (slot * n_envs + env, ...) rows; rebuilt when the buffer's arrays are replaced."""

    def __init__(self, buf: Any) -> None:
        import torch

        self.source = buf.observations
        rows = buf.buffer_size * buf.n_envs

        def flat(a: np.ndarray) -> Any:
            return torch.from_numpy(a).reshape(rows, -1)

        self.obs, self.next_obs = flat(buf.observations), flat(buf.next_observations)
        self.actions, self.rewards = flat(buf.actions), flat(buf.rewards)
        self.dones, self.timeouts = flat(buf.dones), flat(buf.timeouts)


def lean_sample(buf: Any, batch_size: int, views: _BufferViews | None = None) -> Any:
    """SB3's ``ReplayBuffer.sample(batch_size)`` (the same draws from numpy's global RNG,
    the same transitions, as float32 tensors) by one gather per field from torch views of
    the buffer's arrays (``views``, if they are still ``buf``'s), without numpy's
    fancy-indexed copies and the copy into torch. ``optimize_memory_usage`` buffers and
    observation/reward normalisation are not supported (the training uses neither)."""
    import torch
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    if buf.optimize_memory_usage:
        raise ValueError("lean_sample: optimize_memory_usage buffers are not supported")
    if views is None or views.source is not buf.observations:
        views = _BufferViews(buf)
    upper = buf.buffer_size if buf.full else buf.pos
    # the global RNG, as SB3 draws them (BaseBuffer.sample, then _get_samples)
    batch_inds = np.random.randint(0, upper, size=batch_size)  # noqa: NPY002
    env_inds = np.random.randint(0, high=buf.n_envs, size=(batch_size,))  # noqa: NPY002
    idx = torch.from_numpy(batch_inds * buf.n_envs + env_inds)
    dones = views.dones.index_select(0, idx) * (1 - views.timeouts.index_select(0, idx))
    return ReplayBufferSamples(
        views.obs.index_select(0, idx),
        views.actions.index_select(0, idx),
        views.next_obs.index_select(0, idx),
        dones,
        views.rewards.index_select(0, idx),
    )


def _same_in_both_modes(mode: bool) -> None:
    """A policy's ``set_training_mode`` where no module (dropout, batch norm) acts on it."""


class LeanUpdates:
    """Mixin for an SB3 SAC: ``train`` does SB3's SAC gradient steps (the same losses, the
    same order, the same random draws) with less work per step on a CPU:

    - the replay sample by :func:`lean_sample`;
    - Adam ``fused`` (one kernel per update, not a dozen ops per tensor);
    - the target critics' Polyak update by :func:`polyak_foreach`;
    - the actor loss backpropagated with the critics' weights frozen: SB3 computes their
      gradients there and throws them away at the next critic ``zero_grad``;
    - the policy's train/eval mode left alone where no module acts on it (no dropout or
      batch norm: SB3 walks every module twice per batch step for nothing).

    The results equal SB3's ``train`` to float rounding (the fused Adam rounds
    differently), not bit for bit."""

    def _setup_model(self) -> None:
        import torch

        super()._setup_model()  # type: ignore[misc]
        policy = self.policy  # type: ignore[attr-defined]
        modal = (torch.nn.modules.dropout._DropoutNd, torch.nn.modules.batchnorm._NormBase)
        if not any(isinstance(m, modal) for m in policy.modules()):
            policy.set_training_mode = _same_in_both_modes

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_lean_views"]  # type: ignore[misc]

    def _sample(self, batch_size: int) -> Any:
        buf = self.replay_buffer  # type: ignore[attr-defined]
        views = getattr(self, "_lean_views", None)
        if views is None or views.source is not buf.observations:
            views = self._lean_views = _BufferViews(buf)
        return lean_sample(buf, batch_size, views)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:

        self.policy.set_training_mode(True)  # type: ignore[attr-defined]
        optimizers = [self.actor.optimizer, self.critic.optimizer]  # type: ignore[attr-defined]
        if self.ent_coef_optimizer is not None:  # type: ignore[attr-defined]
            optimizers.append(self.ent_coef_optimizer)  # type: ignore[attr-defined]
        self._update_learning_rate(optimizers)  # type: ignore[attr-defined]
        for opt in optimizers:  # (a loaded optimiser state brings its own flags)
            for group in opt.param_groups:
                group.update(foreach=False, fused=True)
        critic_params = list(self.critic.parameters())  # type: ignore[attr-defined]
        target_params = list(self.critic_target.parameters())  # type: ignore[attr-defined]
        if self.batch_norm_stats:  # type: ignore[attr-defined]
            raise ValueError("sac_update lean: batch norm in the critics is not supported")
        losses: dict[str, list[float]] = {"ent_coef": [], "actor": [], "critic": []}
        ent_coefs = []
        for step in range(gradient_steps):
            data = self._sample(batch_size)
            ent_coefs.append(self._lean_step(data, losses, critic_params))
            if step % self.target_update_interval == 0:  # type: ignore[attr-defined]
                polyak_foreach(critic_params, target_params, self.tau)  # type: ignore[attr-defined]
        self._n_updates += gradient_steps  # type: ignore[attr-defined]
        log = self.logger  # type: ignore[attr-defined]
        log.record("train/n_updates", self._n_updates, exclude="tensorboard")  # type: ignore[attr-defined]
        log.record("train/ent_coef", np.mean(ent_coefs))
        log.record("train/actor_loss", np.mean(losses["actor"]))
        log.record("train/critic_loss", np.mean(losses["critic"]))
        if losses["ent_coef"]:
            log.record("train/ent_coef_loss", np.mean(losses["ent_coef"]))

    def _lean_step(self, data: Any, losses: dict[str, list[float]], critic_params: list) -> float:
        """One SAC gradient step on the sample ``data`` (SB3's ``SAC.train`` loop body);
        returns the entropy coefficient it used."""
        import torch
        import torch.nn.functional as F

        actor, critic = self.actor, self.critic  # type: ignore[attr-defined]
        actions_pi, log_prob = actor.action_log_prob(data.observations)
        log_prob = log_prob.reshape(-1, 1)
        if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:  # type: ignore[attr-defined]
            ent_coef = torch.exp(self.log_ent_coef.detach())  # type: ignore[attr-defined]
            ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()  # type: ignore[attr-defined]
            losses["ent_coef"].append(ent_coef_loss.item())
            self.ent_coef_optimizer.zero_grad()  # type: ignore[attr-defined]
            ent_coef_loss.backward()
            self.ent_coef_optimizer.step()  # type: ignore[attr-defined]
        else:
            ent_coef = self.ent_coef_tensor  # type: ignore[attr-defined]
        with torch.no_grad():
            next_actions, next_log_prob = actor.action_log_prob(data.next_observations)
            next_q = torch.cat(self.critic_target(data.next_observations, next_actions), dim=1)  # type: ignore[attr-defined]
            next_q, _ = torch.min(next_q, dim=1, keepdim=True)
            next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
            target_q = data.rewards + (1 - data.dones) * self.gamma * next_q  # type: ignore[attr-defined]
        current_q = critic(data.observations, data.actions)
        critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
        assert isinstance(critic_loss, torch.Tensor)  # (sum's start, 0, is never returned)
        losses["critic"].append(critic_loss.item())
        critic.optimizer.zero_grad()
        critic_loss.backward()
        critic.optimizer.step()
        for p in critic_params:  # the actor loss needs d/d(action) only
            p.requires_grad_(False)
        try:
            q_pi = torch.cat(critic(data.observations, actions_pi), dim=1)
        finally:
            for p in critic_params:
                p.requires_grad_(True)
        min_q_pi, _ = torch.min(q_pi, dim=1, keepdim=True)
        actor_loss = (ent_coef * log_prob - min_q_pi).mean()
        losses["actor"].append(actor_loss.item())
        actor.optimizer.zero_grad()
        actor_loss.backward()
        actor.optimizer.step()
        return ent_coef.item()


def lean(sac_class: type) -> type:
    """``sac_class`` (SAC or a subclass) with :class:`LeanUpdates`."""
    return type(f"Lean{sac_class.__name__}", (LeanUpdates, sac_class), {})
