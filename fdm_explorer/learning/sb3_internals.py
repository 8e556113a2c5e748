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
