"""The stable-baselines3 callbacks of a training run (:func:`fdm_explorer.learning.train.train`),
each doing one thing, composed as SB3 composes its own (a ``CallbackList``; an evaluation
with ``callback_on_new_best`` and ``callback_after_eval``, as SB3's ``EvalCallback``):

- :class:`TrainingClock`: the training wall-clock [s] and the stop at ``max_wall_s``;
- :class:`EpisodeLog`: ``episodes.jsonl`` and the rolling window of the last episodes;
- :class:`TensorBoardPoints`: ``rollout/*``, ``paper/*`` and ``time/*`` every ``log_every``
  steps;
- :class:`HeldOutEvaluation`: every ``eval_every`` steps, the held-out evaluation
  (``evaluations.json``, ``eval/*``); on a new best :class:`SaveBestModel`, after each
  :class:`StopOnTrackingSuccess` (``stop_tracking``);
- :class:`SaveFinalModel`: ``final_model.zip`` (and ``best_model.zip`` if none was chosen);
- :class:`Checkpoints`: a checkpoint every ``checkpoint_every`` steps and at the end;
- :class:`ProgressBar`: the progress bar.

:class:`RunCallbacks` is their list for one run (a new one, or one resumed from a
checkpoint's state). Log points, evaluations and checkpoints run at the start of a rollout,
when the replay buffer, the step counter and the gradient updates of the previous steps all
agree, and at the end of training; the clock does not count that time.
"""

from __future__ import annotations

import json
import os
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EventCallback

from fdm_explorer.files import atomic_save_model, atomic_write_text, dumps, json_default
from fdm_explorer.learning.checkpoint import write_checkpoint
from fdm_explorer.learning.sb3_internals import gradient_steps
from fdm_explorer.learning.selection import replaces, score  # noqa: F401 (score: re-export)
from fdm_explorer.learning.settings import TrainConfig

#: Episodes in the rolling window of the progress bar and ``rollout/*`` logs (SB3's 100).
ROLLING_EPISODES = 100
#: The episode metrics the rolling window keeps (and checkpoints carry over).
WINDOW_KEYS = (
    "captured",
    "tracking_success",
    "episode_return",
    "mean_reward",
    "steps",
    "bha_mean",
    "mean_distance_m",
    "hold_ratio",
)
#: The evaluation summary's keys that ``best_model.json`` records.
BEST_KEYS = (
    "timesteps",
    "episodes",
    "tracking_success_rate",
    "capture_rate",
    "mar",
    "hold_ratio",
    "mean_distance_m",
    "terminations",
)


def next_multiple(t: int, every: int) -> int:
    """The first multiple of ``every`` after step ``t`` (0 when ``every`` is 0: never)."""
    return (t // every + 1) * every if every else 0


def read_best(run_dir: Path) -> dict[str, Any] | None:
    """The record of ``run_dir/best_model.json`` (None if absent or damaged)."""
    try:
        best = json.loads((run_dir / "best_model.json").read_text())
    except (OSError, ValueError):
        return None
    return best if isinstance(best, dict) and "tracking_success_rate" in best else None


class TrainingClock(BaseCallback):
    """The wall-clock of the training steps [s] and this process's CPU time in them
    (``train_cpu_s``: what a comparison on a shared machine reads; :class:`RunCallbacks`
    stops both while the other callbacks work between rollouts); stops the run past
    ``max_wall_s``."""

    def __init__(
        self, train_wall_s: float = 0.0, max_wall_s: float | None = None, train_cpu_s: float = 0.0
    ) -> None:
        super().__init__(verbose=0)
        self.train_wall_s, self.train_cpu_s = train_wall_s, train_cpu_s
        self.max_wall_s = max_wall_s
        self.out_of_time = False
        self._t_last, self._cpu_last = 0.0, 0.0
        self.start()

    def pause(self) -> None:
        """Add the time since the last :meth:`start` to ``train_wall_s`` (``train_cpu_s``)."""
        now, cpu = time.perf_counter(), time.process_time()
        self.train_wall_s += now - self._t_last
        self.train_cpu_s += cpu - self._cpu_last
        self._t_last, self._cpu_last = now, cpu

    def start(self) -> None:
        """Count from now."""
        self._t_last, self._cpu_last = time.perf_counter(), time.process_time()

    def _on_training_start(self) -> None:
        self.start()

    def _on_step(self) -> bool:
        if (
            self.max_wall_s is not None
            and self.train_wall_s + time.perf_counter() - self._t_last > self.max_wall_s
        ):
            self.out_of_time = True
        return not self.out_of_time


class EpisodeLog(BaseCallback):
    """One line of ``episodes.jsonl`` per finished training episode (``episode``,
    ``timesteps`` and its metrics), and the last :data:`ROLLING_EPISODES` of them."""

    def __init__(self, path: Path, episodes: int = 0, window: list[dict] | None = None) -> None:
        super().__init__(verbose=0)
        self.path = path
        self.episodes = episodes
        self.window: deque[dict[str, Any]] = deque(window or [], maxlen=ROLLING_EPISODES)
        self._fh: Any = None

    def _on_training_start(self) -> None:
        self._fh = self.path.open("a")

    def _on_step(self) -> bool:
        t = int(self.model.num_timesteps)
        for info in self.locals["infos"]:
            m = info.get("episode_metrics")
            if m is None:
                continue
            self._fh.write(dumps({"episode": self.episodes, "timesteps": t, **m}) + "\n")
            self.episodes += 1
            self.window.append({k: m[k] for k in WINDOW_KEYS})
        return True

    def mean(self, key: str) -> float:
        """The mean of ``key`` over the window."""
        return float(np.mean([e[key] for e in self.window]))

    def sync(self) -> None:
        """Write the lines so far through to the disk (before a checkpoint counts them)."""
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class TensorBoardPoints(BaseCallback):
    """The rolling ``rollout/*`` and ``paper/*`` means and ``time/*`` every ``log_every``
    steps and at the end (each dump also writes SB3's ``train/*``)."""

    def __init__(self, log_every: int, episodes: EpisodeLog, clock: TrainingClock) -> None:
        super().__init__(verbose=0)
        self.log_every = log_every
        self.episodes = episodes
        self.clock = clock
        self._last_step = self._fps_steps = 0
        self._fps_t = time.perf_counter()

    def _on_training_start(self) -> None:
        self._last_step = self._fps_steps = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        t = int(self.model.num_timesteps)
        if t - self._last_step >= self.log_every:
            self.write(t)

    def _on_training_end(self) -> None:
        t = int(self.model.num_timesteps)
        if self._last_step < t:
            self.write(t)

    def write(self, t: int) -> None:
        """The points of step ``t``."""
        rec, log = self.logger.record, self.episodes
        now = time.perf_counter()
        if log.window:
            rec("rollout/ep_rew_mean", log.mean("episode_return"))
            rec("rollout/ep_len_mean", log.mean("steps"))
            rec("paper/capture_rate", log.mean("captured"))
            rec("paper/tracking_success_rate", log.mean("tracking_success"))
            rec("paper/mar", log.mean("mean_reward"))
            rec("paper/bha", log.mean("bha_mean"))
            rec("paper/mean_distance_m", log.mean("mean_distance_m"))
            rec("paper/hold_ratio", log.mean("hold_ratio"))
        rec("time/fps", (t - self._fps_steps) / max(now - self._fps_t, 1e-9))
        rec("time/episodes", log.episodes)
        rec("time/train_wall_s", self.clock.train_wall_s)
        self._fps_t, self._fps_steps = now, t
        self.logger.dump(step=t)
        self._last_step = t


class HeldOutEvaluation(EventCallback):
    """The periodic held-out evaluation of the policy (``eval_episodes`` episodes of
    ``cfg.validation_seed``) every ``eval_every`` steps and at the end of training, into
    ``evaluations.json`` and ``eval/*``. A better one by ``select_on`` (:func:`score`) is
    the new ``best`` and calls ``callback_on_new_best``; ``callback_after_eval`` is called
    after each, and stops the run by returning False."""

    def __init__(
        self,
        cfg: TrainConfig,
        run_dir: Path,
        clock: TrainingClock,
        *,
        history: list[dict] | None = None,
        best: dict[str, Any] | None = None,
        eval_wall_s: float = 0.0,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
    ) -> None:
        super().__init__(callback_after_eval, verbose=0)
        self.callback_on_new_best = callback_on_new_best
        if callback_on_new_best is not None:
            callback_on_new_best.parent = self
        self.cfg, self.run_dir, self.clock = cfg, run_dir, clock
        self.history: list[dict[str, Any]] = list(history or [])
        self.best = best
        self.eval_wall_s = eval_wall_s
        self.stopped = False  # by callback_after_eval
        self._next = 0

    def _init_callback(self) -> None:
        if self.callback_on_new_best is not None:
            self.callback_on_new_best.init_callback(self.model)

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._next = next_multiple(int(self.model.num_timesteps), self.cfg.eval_every)

    def _on_step(self) -> bool:
        return not self.stopped

    def _on_rollout_start(self) -> None:
        t = int(self.model.num_timesteps)
        if self.cfg.eval_every and t >= self._next and t > 0:
            self._next = next_multiple(t, self.cfg.eval_every)
            self.evaluate(t)

    def _on_training_end(self) -> None:
        """The last evaluation, unless the run stopped at one (``stop_tracking``, not
        ``max_wall_s``) or just had one."""
        t = int(self.model.num_timesteps)
        if (
            self.cfg.eval_every
            and (not self.history or self.history[-1]["timesteps"] < t)
            and (not self.stopped or self.clock.out_of_time)
        ):
            self.evaluate(t)

    def evaluate(self, t: int) -> None:
        """Evaluate the policy at step ``t``, record it, and call the child callbacks."""
        entry = self._run(t)
        self.history.append(entry)
        atomic_write_text(
            self.run_dir / "evaluations.json",
            json.dumps(
                {
                    "seed": self.cfg.validation_seed,
                    "episodes": self.cfg.eval_episodes,
                    "history": self.history,
                },
                indent=1,
                default=json_default,
            ),
        )
        for key in (
            "capture_rate",
            "tracking_success_rate",
            "mar",
            "episode_return",
            "bha_mean",
            "mean_distance_m",
            "hold_ratio",
            "face_share",
        ):
            self.logger.record(f"eval/{key}", entry[key])
        sel, alpha = self.cfg.select_on, self.cfg.select_alpha
        earlier = self.history[:-1]
        if replaces(entry, self.best, earlier, sel, alpha, self.cfg.eval_episodes):
            self.best = {
                **{k: entry[k] for k in BEST_KEYS if k in entry},
                "select_on": sel,
                "select_alpha": alpha,
            }
            if self.callback_on_new_best is not None:
                self.callback_on_new_best.on_step()
        assert self.best is not None  # the first evaluation is the first best
        self.logger.record("eval/best_tracking_success_rate", self.best["tracking_success_rate"])
        self.logger.dump(step=t)
        if self.callback is not None and not self._on_event():
            self.stopped = True

    def _run(self, t: int) -> dict[str, Any]:
        """The evaluation entry of step ``t`` (steps, wall-clock and the summary)."""
        from fdm_explorer.policies.agents import AgentPolicy
        from fdm_explorer.protocol import EvalSpec, evaluate_spec

        cfg = self.cfg
        t0 = time.perf_counter()
        spec = EvalSpec(
            f"sac@{t}",
            dynamics=cfg.dynamics,
            level=cfg.level,
            target=cfg.target,
            episodes=cfg.eval_episodes,
            seed=cfg.validation_seed,
            scenario=cfg.scenario,
            aircraft=cfg.aircraft,
            tau=cfg.cycle_s,
            boundary=cfg.boundary,
            policy=AgentPolicy(self.model),
        )
        summary = evaluate_spec(spec, drop=("mar_blocks", "wall_s"))
        self.eval_wall_s += time.perf_counter() - t0
        train_wall_s = self.clock.train_wall_s
        return {
            "timesteps": t,
            "wall_s": train_wall_s + self.eval_wall_s,
            "train_wall_s": train_wall_s,
            "train_cpu_s": self.clock.train_cpu_s,
            "gradient_steps": gradient_steps(self.model),
            **summary,
        }


class SaveBestModel(BaseCallback):
    """``callback_on_new_best``: the policy as ``best_model.zip`` and its evaluation's
    record (:data:`BEST_KEYS`, ``select_on``) as ``best_model.json``."""

    def __init__(self, run_dir: Path) -> None:
        super().__init__(verbose=0)
        self.run_dir = run_dir

    def _on_step(self) -> bool:
        atomic_save_model(self.model, self.run_dir / "best_model.zip")
        assert isinstance(self.parent, HeldOutEvaluation)  # SB3 sets the callback's parent
        atomic_write_text(self.run_dir / "best_model.json", json.dumps(self.parent.best))
        return True


class StopOnTrackingSuccess(BaseCallback):
    """``callback_after_eval``: stop once an evaluation reaches ``threshold`` tracking
    success (SB3's ``StopTrainingOnRewardThreshold`` for the project's measure)."""

    def __init__(self, threshold: float) -> None:
        super().__init__(verbose=0)
        self.threshold = threshold

    def _on_step(self) -> bool:
        assert isinstance(self.parent, HeldOutEvaluation)  # SB3 sets the callback's parent
        return self.parent.history[-1]["tracking_success_rate"] < self.threshold


class SaveFinalModel(BaseCallback):
    """At the end of training: ``final_model.zip``, and ``best_model.zip`` too when no
    evaluation chose one (``eval_every = 0``)."""

    def __init__(self, run_dir: Path, evaluation: HeldOutEvaluation) -> None:
        super().__init__(verbose=0)
        self.run_dir = run_dir
        self.evaluation = evaluation

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if not self.evaluation.history or self.evaluation.best is None:
            atomic_save_model(self.model, self.run_dir / "best_model.zip")
        atomic_save_model(self.model, self.run_dir / "final_model.zip")


class Checkpoints(BaseCallback):
    """A checkpoint (:func:`~fdm_explorer.learning.checkpoint.write_checkpoint`) of the run's
    ``state()`` every ``every`` steps (0: none) and at the end of training, once the episode
    log it counts is on disk."""

    def __init__(
        self, run_dir: Path, every: int, episodes: EpisodeLog, state: Callable[[], dict[str, Any]]
    ) -> None:
        super().__init__(verbose=0)
        self.run_dir, self.every = run_dir, every
        self.episodes, self.state = episodes, state
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = next_multiple(int(self.model.num_timesteps), self.every)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        t = int(self.model.num_timesteps)
        if self.every and t >= self._next and t > 0:
            self._next = next_multiple(t, self.every)
            self.write()

    def _on_training_end(self) -> None:
        self.write()

    def write(self) -> None:
        """A checkpoint now."""
        self.episodes.sync()
        write_checkpoint(self.run_dir, self.model, self.training_env, self.state())


class ProgressBar(BaseCallback):
    """A tqdm bar of the run's steps with the rolling capture, tracking success and reward
    (and the last evaluation's tracking success)."""

    def __init__(
        self, total: int, level: int, episodes: EpisodeLog, evaluation: HeldOutEvaluation
    ) -> None:
        super().__init__(verbose=0)
        self.total, self.level = total, level
        self.episodes, self.evaluation = episodes, evaluation
        self.bar: Any = None
        self._postfix_t = 0.0

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=self.total,
            initial=int(self.model.num_timesteps),
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            smoothing=0.1,
            desc=f"SAC level {self.level}",
        )

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        now = time.perf_counter()
        if now - self._postfix_t > 0.5 and self.episodes.window:
            self._postfix_t = now
            log, history = self.episodes, self.evaluation.history
            self.bar.set_postfix_str(
                f"capture {log.mean('captured'):.0%} "
                f"track {log.mean('tracking_success'):.0%} "
                f"reward {log.mean('mean_reward'):+.3f}"
                + (f" | eval track {history[-1]['tracking_success_rate']:.0%}" if history else ""),
                refresh=False,
            )
        return True

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class RunCallbacks(CallbackList):
    """The callbacks of one run of ``cfg`` into ``run_dir`` (from a checkpoint's ``state``
    when resumed), in order: the clock, episode log, TensorBoard points, evaluation, final
    model, checkpoints, progress bar. Between rollouts and at the end the clock stops
    while the others work."""

    def __init__(
        self,
        cfg: TrainConfig,
        run_dir: Path,
        state: dict[str, Any] | None = None,
        progress: bool = False,
    ) -> None:
        state = state or {}
        self.run_dir, self.config = run_dir, cfg.to_dict()
        self.clock = TrainingClock(
            float(state.get("train_wall_s", 0.0)),
            cfg.max_wall_s,
            float(state.get("train_cpu_s", 0.0)),
        )
        self.episodes = EpisodeLog(
            run_dir / "episodes.jsonl", int(state.get("episodes", 0)), state.get("window", [])
        )
        stop = None if cfg.stop_tracking is None else StopOnTrackingSuccess(cfg.stop_tracking)
        self.evaluation = HeldOutEvaluation(
            cfg,
            run_dir,
            self.clock,
            history=state.get("evaluations", []),
            best=read_best(run_dir) or state.get("best"),
            eval_wall_s=float(state.get("eval_wall_s", 0.0)),
            callback_on_new_best=SaveBestModel(run_dir),
            callback_after_eval=stop,
        )
        self.progress = (
            ProgressBar(cfg.total_steps, cfg.level, self.episodes, self.evaluation)
            if progress
            else None
        )
        super().__init__(
            [
                self.clock,
                self.episodes,
                TensorBoardPoints(cfg.log_every, self.episodes, self.clock),
                self.evaluation,
                SaveFinalModel(run_dir, self.evaluation),
                Checkpoints(run_dir, cfg.checkpoint_every, self.episodes, self.state),
                *([self.progress] if self.progress else []),
            ]
        )

    def _on_rollout_start(self) -> None:
        self.clock.pause()
        super()._on_rollout_start()
        self.clock.start()

    def _on_training_end(self) -> None:
        self.clock.pause()
        super()._on_training_end()

    def state(self) -> dict[str, Any]:
        """What a checkpoint carries over (``state.json``, less its ``timesteps``)."""
        return {
            "episodes": self.episodes.episodes,
            "evaluations": self.evaluation.history,
            "best": self.evaluation.best,
            "train_wall_s": self.clock.train_wall_s,
            "train_cpu_s": self.clock.train_cpu_s,
            "eval_wall_s": self.evaluation.eval_wall_s,
            "window": list(self.episodes.window),
            "gradient_steps": gradient_steps(self.model),
            "config": self.config,
        }

    def summary(self) -> dict[str, Any]:
        """The run's result: steps, episodes, gradient steps, best evaluation, wall-clock
        [s], the evaluations, and whether it stopped early (``stop_tracking`` or
        ``max_wall_s``) or out of time (``max_wall_s``)."""
        return {
            "timesteps": int(self.model.num_timesteps),
            "episodes": self.episodes.episodes,
            "gradient_steps": gradient_steps(self.model),
            "best": self.evaluation.best,
            "train_wall_s": self.clock.train_wall_s,
            "train_cpu_s": self.clock.train_cpu_s,
            "eval_wall_s": self.evaluation.eval_wall_s,
            "evaluations": self.evaluation.history,
            "run_dir": str(self.run_dir),
            "stopped_early": self.evaluation.stopped or self.clock.out_of_time,
            "out_of_time": self.clock.out_of_time,
        }

    def close(self) -> None:
        """Close the episode log and the progress bar (however the run ended)."""
        if self.progress is not None:
            self.progress.close()
        self.episodes.close()
