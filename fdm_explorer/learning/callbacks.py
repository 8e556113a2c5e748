"""The SB3 callback of :func:`fdm_explorer.learning.train.train`: what a training run records.

Kept apart from :mod:`fdm_explorer.learning.train` so that reading or checking a configuration
(the command line's ``--help``, ``reproduce``'s plan) does not import stable-baselines3.
"""

from __future__ import annotations

import json
import os
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from fdm_explorer.files import atomic_save_model, atomic_write_text, dumps, json_default
from fdm_explorer.learning.train import (
    ROLLING_EPISODES,
    TrainConfig,
    _next_multiple,
    _read_best,
    _score,
    write_checkpoint,
)


class TrainingCallback(BaseCallback):
    """Episode log, rolling metrics, progress bar, TensorBoard points, periodic held-out
    evaluation (best model), checkpoints and the early stop of :func:`train`.

    Evaluations and checkpoints run at the start of a rollout, when the replay buffer, the
    step counter and the gradient updates of the previous steps all agree."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, state: dict[str, Any] | None,
                 progress: bool) -> None:
        super().__init__(verbose=0)
        self.cfg = cfg
        self.run_dir = run_dir
        state = state or {}
        self.episodes = int(state.get("episodes", 0))
        self.history: list[dict[str, Any]] = list(state.get("evaluations", []))
        self.best: dict[str, Any] | None = _read_best(run_dir) or state.get("best")
        self.train_wall_s = float(state.get("train_wall_s", 0.0))
        self.eval_wall_s = float(state.get("eval_wall_s", 0.0))
        self.window: deque[dict[str, Any]] = deque(state.get("window", []),
                                                   maxlen=ROLLING_EPISODES)
        self.progress = progress
        self.bar: Any = None
        self._stop = self._out_of_time = False
        self._fh: Any = None
        self._t_last = time.perf_counter()
        self._last_log_step = 0
        self._next_eval = self._next_ckpt = 0
        self._log_t = time.perf_counter()
        self._log_steps = 0
        self._postfix_t = 0.0

    # SB3 hooks ---------------------------------------------------------------------

    def _on_training_start(self) -> None:
        t = int(self.model.num_timesteps)
        self._fh = (self.run_dir / "episodes.jsonl").open("a")
        self._next_eval = _next_multiple(t, self.cfg.eval_every)
        self._next_ckpt = _next_multiple(t, self.cfg.checkpoint_every)
        self._last_log_step = t
        self._log_steps = t
        self._t_last = time.perf_counter()
        if self.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.cfg.total_steps, initial=t, unit="step",
                            unit_scale=True, dynamic_ncols=True, smoothing=0.1,
                            desc=f"SAC level {self.cfg.level}")

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        t = int(self.model.num_timesteps)
        for info in infos:
            m = info.get("episode_metrics")
            if m is None:
                continue
            self._fh.write(dumps({"episode": self.episodes, "timesteps": t, **m}) + "\n")
            self.episodes += 1
            self.window.append({k: m[k] for k in ("captured", "tracking_success",
                                                  "episode_return", "mean_reward", "steps",
                                                  "bha_mean", "mean_distance_m",
                                                  "hold_ratio")})
        if self.cfg.max_wall_s is not None and \
                self.train_wall_s + time.perf_counter() - self._t_last > self.cfg.max_wall_s:
            self._stop = self._out_of_time = True
        if self.bar is not None:
            self.bar.update(self.training_env.num_envs)
            now = time.perf_counter()
            if now - self._postfix_t > 0.5 and self.window:
                self._postfix_t = now
                w = self.window
                self.bar.set_postfix_str(
                    f"capture {np.mean([e['captured'] for e in w]):.0%} "
                    f"track {np.mean([e['tracking_success'] for e in w]):.0%} "
                    f"reward {np.mean([e['mean_reward'] for e in w]):+.3f}"
                    + (f" | eval track {self.history[-1]['tracking_success_rate']:.0%}"
                       if self.history else ""), refresh=False)
        return not self._stop

    def _on_rollout_start(self) -> None:
        t = int(self.model.num_timesteps)
        now = time.perf_counter()
        self.train_wall_s += now - self._t_last
        self._t_last = now
        if t - self._last_log_step >= self.cfg.log_every:
            self._log(t)
        if self.cfg.eval_every and t >= self._next_eval and t > 0:
            self._next_eval = _next_multiple(t, self.cfg.eval_every)
            self._evaluate(t)
        if self.cfg.checkpoint_every and t >= self._next_ckpt and t > 0:
            self._next_ckpt = _next_multiple(t, self.cfg.checkpoint_every)
            self._checkpoint(t)
        self._t_last = time.perf_counter()

    # pieces ------------------------------------------------------------------------

    def _log(self, t: int) -> None:
        rec = self.logger.record
        now = time.perf_counter()
        if self.window:
            w = self.window
            rec("rollout/ep_rew_mean", float(np.mean([e["episode_return"] for e in w])))
            rec("rollout/ep_len_mean", float(np.mean([e["steps"] for e in w])))
            rec("paper/capture_rate", float(np.mean([e["captured"] for e in w])))
            rec("paper/tracking_success_rate",
                float(np.mean([e["tracking_success"] for e in w])))
            rec("paper/mar", float(np.mean([e["mean_reward"] for e in w])))
            rec("paper/bha", float(np.mean([e["bha_mean"] for e in w])))
            rec("paper/mean_distance_m", float(np.mean([e["mean_distance_m"] for e in w])))
            rec("paper/hold_ratio", float(np.mean([e["hold_ratio"] for e in w])))
        rec("time/fps", (t - self._log_steps) / max(now - self._log_t, 1e-9))
        rec("time/episodes", self.episodes)
        rec("time/train_wall_s", self.train_wall_s)
        self._log_t, self._log_steps = now, t
        self.logger.dump(step=t)
        self._last_log_step = t

    def _evaluate(self, t: int) -> None:
        from fdm_explorer.evaluation.runner import evaluate
        from fdm_explorer.policies.agents import AgentPolicy

        t0 = time.perf_counter()
        summary = evaluate(f"sac@{t}", dynamics=self.cfg.dynamics, level=self.cfg.level,
                           target=self.cfg.target, episodes=self.cfg.eval_episodes,
                           seed=self.cfg.validation_seed, scenario=self.cfg.scenario,
                           aircraft=self.cfg.aircraft, tau=self.cfg.cycle_s,
                           boundary=self.cfg.boundary, policy=AgentPolicy(self.model))
        summary.pop("mar_blocks", None)
        self.eval_wall_s += time.perf_counter() - t0
        entry = {"timesteps": t, "wall_s": self.train_wall_s + self.eval_wall_s,
                 "train_wall_s": self.train_wall_s, "gradient_steps": int(self.model._n_updates),
                 **summary}
        self.history.append(entry)
        atomic_write_text(self.run_dir / "evaluations.json", json.dumps(
            {"seed": self.cfg.validation_seed, "episodes": self.cfg.eval_episodes,
             "history": self.history}, indent=1, default=json_default))
        for key in ("capture_rate", "tracking_success_rate", "mar", "bha_mean",
                    "mean_distance_m", "hold_ratio", "face_share"):
            self.logger.record(f"eval/{key}", summary[key])
        sel = self.cfg.select_on
        if self.best is None or _score(entry, sel) > _score(self.best, sel):
            self.best = {k: entry[k] for k in ("timesteps", "tracking_success_rate",
                                               "capture_rate", "mar", "hold_ratio",
                                               "mean_distance_m", "terminations")}
            self.best["select_on"] = sel
            atomic_save_model(self.model, self.run_dir / "best_model.zip")
            atomic_write_text(self.run_dir / "best_model.json", json.dumps(self.best))
        self.logger.record("eval/best_tracking_success_rate", self.best["tracking_success_rate"])
        self.logger.dump(step=t)
        stop = self.cfg.stop_tracking
        if stop is not None and summary["tracking_success_rate"] >= stop:
            self._stop = True

    def _state(self) -> dict[str, Any]:
        return {"episodes": self.episodes, "evaluations": self.history, "best": self.best,
                "train_wall_s": self.train_wall_s, "eval_wall_s": self.eval_wall_s,
                "window": list(self.window), "gradient_steps": int(self.model._n_updates)}

    def _checkpoint(self, t: int) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())
        write_checkpoint(self.run_dir, self.model, self.training_env, self._state())

    def finish(self, model: Any, env: Any) -> None:
        """After ``learn``: the last log point, evaluation and checkpoint, the final model."""
        t = int(model.num_timesteps)
        self.train_wall_s += time.perf_counter() - self._t_last
        if self._last_log_step < t:
            self._log(t)
        if self.cfg.eval_every and (not self.history or self.history[-1]["timesteps"] < t) \
                and (not self._stop or self._out_of_time):
            self._evaluate(t)
        if not self.history or self.best is None:
            atomic_save_model(model, self.run_dir / "best_model.zip")
        atomic_save_model(model, self.run_dir / "final_model.zip")
        self._checkpoint(t)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def summary(self) -> dict[str, Any]:
        return {"timesteps": int(self.model.num_timesteps), "episodes": self.episodes,
                "gradient_steps": int(self.model._n_updates), "best": self.best,
                "train_wall_s": self.train_wall_s, "eval_wall_s": self.eval_wall_s,
                "evaluations": self.history, "run_dir": str(self.run_dir),
                "stopped_early": self._stop, "out_of_time": self._out_of_time}
