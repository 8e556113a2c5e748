"""Train a Soft Actor-Critic agent (stable-baselines3) on the tracking task (SPEC §8).

:class:`TrainConfig` holds every setting of a run; its defaults are the project's, found
by measurement on a 2-core CPU (``scripts/bench_train.py``): 32 episodes stepped as one
batch by the native vector env (:class:`~fdm_explorer.learning.vec_env.SB3VecEnv`), 2 gradient
steps per batch step (an update-to-data ratio of 1/16), 2 x 128 ReLU networks, Adam 1e-3.
SB3's own SAC defaults are :data:`SB3_DEFAULTS` (hyper-parameter file ``sb3-defaults``).
Hyper-parameter names are SB3's (``tau`` is the soft-update rate; the operating cycle is
``cycle_s``), so an RL-Zoo hyper-parameter set reads across.

A run directory (:func:`train`) holds:

- ``config.toml``: the resolved configuration (``--config`` reads it back: the run again);
- ``run.json``: command line, package versions, start time, and at the end ``result``
  (env steps, episodes, gradient steps, training / validation wall-clock [s]); for a fine-tuning run
  (``init_model``: the networks start from that trained model, see
  :mod:`fdm_explorer.learning.finetune`) the model's absolute path and sha256 (also in config.toml);
- ``episodes.jsonl``: one line per finished training episode (``episode``, ``timesteps``
  and the metrics of :meth:`fdm_explorer.sim.metrics.EpisodeStats.episode`);
- ``evaluations.json``: the periodic held-out evaluations (``seed``, ``episodes``,
  ``history``: ``timesteps``, ``wall_s``, ``train_wall_s`` and the evaluation summary);
- ``best_model.zip`` / ``best_model.json``: the best evaluated policy (by tracking success,
  then capture rate, then MAR); ``final_model.zip``: the policy at the end;
- ``tb/SAC_1/``: TensorBoard events (SB3's ``train/*`` beside ``rollout/*``, ``paper/*``,
  ``eval/*`` and ``time/*``);
- ``checkpoints/step-<T>/``: model, replay buffer, RNG states and progress, written
  atomically every ``checkpoint_every`` steps (``checkpoints/latest`` names the newest).

Seeds: training episodes are drawn from ``TRAIN_SEED_OFFSET + seed`` (>= 2**32) and the
periodic evaluation flies ``eval_seed`` (default ``EVAL_SEED_OFFSET + seed``), so neither
is a seed of ``fdm-explorer evaluate`` (default 0, at most 2**32 - 1) below 2**31: a
reported evaluation never flies a training or model-selection episode.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
import pickle
import random
import shutil
import sys
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import BOUNDARY_RULES, DYNAMICS, LEVELS, TARGET_MODELS
from fdm_explorer.files import (
    atomic_write_bytes,
    atomic_write_text,
    dumps,
    fsync_dir,
)

#: Training episodes are drawn from this + seed (never a seed ``evaluate`` accepts).
TRAIN_SEED_OFFSET = 2**32
#: The periodic (model-selection) evaluation flies this + seed unless ``eval_seed`` is set.
EVAL_SEED_OFFSET = 2**31
#: Hyper-parameter files shipped with the package (``--config NAME``).
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")  # fdm_explorer/learning/hyperparams
#: Checkpoints kept in ``checkpoints/`` (the newest ones).
KEEP_CHECKPOINTS = 2
#: Episodes in the rolling window of the progress bar and ``rollout/*`` logs (SB3's 100).
ROLLING_EPISODES = 100
#: Most environment steps one run may take.
MAX_STEPS = 10**9
ACTIVATIONS = ("relu", "tanh", "elu", "leaky_relu")
#: What picks the best model among the periodic held-out evaluations (``select_on``): each
#: a key order of the evaluation summary, the first compared first (``mean_distance_m``
#: counts as better when smaller). ``tracking`` is the project's default.
SELECT_ON = {
    "tracking": ("tracking_success_rate", "capture_rate", "mar"),
    "capture": ("capture_rate", "tracking_success_rate", "mar"),
    "mar": ("mar", "tracking_success_rate", "capture_rate"),
    "hold": ("hold_ratio", "tracking_success_rate", "mar"),
    "in_bounds_tracking": ("in_bounds_rate", "tracking_success_rate", "mar"),
    "distance": ("mean_distance_m", "tracking_success_rate", "mar"),
}


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run (TOML keys of ``--config``, same names)."""

    # task (None: the scenario's value)
    dynamics: str = "kinematic"
    level: int = 3
    target: str | None = None
    scenario: str = "explorer"
    boundary: str | None = None
    aircraft: str | None = None
    cycle_s: float | None = None
    seed: int = 0
    steps: int = 300_000  # environment steps (rounded up to a multiple of n_envs)
    # environments
    n_envs: int = 32
    # SAC (stable-baselines3 names)
    learning_rate: float = 1e-3
    buffer_size: int = 300_000
    learning_starts: int = 5_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1  # batch steps (of n_envs environment steps) between updates
    gradient_steps: int = 2
    ent_coef: str | float = "auto"
    target_entropy: str | float = "auto"
    net_arch: tuple[int, ...] = (128, 128)
    activation: str = "relu"
    torch_threads: int = 1  # 0: torch's default (all cores); 1 is robust on a shared CPU
    workers: int = 1  # processes stepping the n_envs envs (1: in-process; >1 for jsbsim)
    # evaluation, checkpoints, logs
    eval_every: int = 20_000  # environment steps; 0: no periodic evaluation
    eval_episodes: int = 200
    eval_seed: int | None = None  # None: EVAL_SEED_OFFSET + seed
    checkpoint_every: int = 50_000  # environment steps; 0: only at the end
    log_every: int = 5_000  # environment steps between TensorBoard points
    stop_tracking: float | None = None  # stop once the evaluation reaches this success rate
    select_on: str = "tracking"  # what picks best_model.zip (SELECT_ON)
    max_wall_s: float | None = None  # stop after this much training wall-clock [s]
    # fine-tuning: start from this trained SAC model zip (None: fresh networks)
    init_model: str | None = None

    def __post_init__(self) -> None:
        check_config(self)

    @property
    def validation_seed(self) -> int:
        return EVAL_SEED_OFFSET + self.seed if self.eval_seed is None else self.eval_seed

    @property
    def total_steps(self) -> int:
        """``steps`` rounded up to whole batch steps."""
        return -(-self.steps // self.n_envs) * self.n_envs

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


#: stable-baselines3's SAC defaults, as a ``TrainConfig`` change (one env, UTD 1, 2 x 256,
#: Adam 3e-4, 1e6 buffer, 100 warm-up steps, torch's threads): the reference of
#: ``scripts/bench_train.py``.
SB3_DEFAULTS: dict[str, Any] = {
    "n_envs": 1, "learning_rate": 3e-4, "buffer_size": 1_000_000, "learning_starts": 100,
    "batch_size": 256, "tau": 0.005, "gamma": 0.99, "train_freq": 1, "gradient_steps": 1,
    "ent_coef": "auto", "target_entropy": "auto", "net_arch": (256, 256),
    "activation": "relu", "torch_threads": 0,
}

_FIELDS = {f.name: f for f in fields(TrainConfig)}
_INT_RANGES = {  # name: (low, high)
    "level": (int(min(LEVELS)), int(max(LEVELS))), "seed": (0, 2**32 - 1), "steps": (1, MAX_STEPS),
    "n_envs": (1, 4096), "buffer_size": (1, 10**8), "learning_starts": (0, MAX_STEPS),
    "batch_size": (1, 65_536), "train_freq": (1, 10**6), "gradient_steps": (1, 10**4),
    "torch_threads": (0, 1024), "workers": (1, 4096), "eval_every": (0, MAX_STEPS),
    "eval_episodes": (1, 100_000),
    "eval_seed": (0, 2**63 - 1), "checkpoint_every": (0, MAX_STEPS),
    "log_every": (1, MAX_STEPS),
}


def _bad(name: str, value: Any, what: str) -> ValueError:
    return ValueError(f"training setting {name} = {value!r} {what}")


def check_config(cfg: TrainConfig) -> None:
    """One-line ``ValueError`` for the first setting out of range."""
    for name, (lo, hi) in _INT_RANGES.items():
        v = getattr(cfg, name)
        if v is None and name == "eval_seed":
            continue
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise _bad(name, v, f"must be an integer in [{lo}, {hi:,}]")
    choices = {"dynamics": DYNAMICS, "target": TARGET_MODELS, "boundary": BOUNDARY_RULES,
               "activation": ACTIVATIONS, "select_on": tuple(SELECT_ON)}
    for name, allowed in choices.items():
        v = getattr(cfg, name)
        if v is not None and v not in allowed:
            raise _bad(name, v, f"is not one of {', '.join(allowed)}")
    for name in ("scenario", "aircraft", "init_model"):
        v = getattr(cfg, name)
        if v is not None and (not isinstance(v, str) or not v):
            raise _bad(name, v, "must be a non-empty name or path")
    for name, lo, hi, lo_open in (("learning_rate", 0.0, 1.0, True), ("tau", 0.0, 1.0, True),
                                  ("gamma", 0.0, 1.0, False), ("cycle_s", 0.0, 60.0, True),
                                  ("stop_tracking", 0.0, 1.0, False),
                                  ("max_wall_s", 0.0, 1e7, True)):
        v = getattr(cfg, name)
        if v is None and name in ("cycle_s", "stop_tracking", "max_wall_s"):
            continue
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
              and (v > lo if lo_open else v >= lo) and v <= hi)
        if not ok:
            raise _bad(name, v, f"must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    for name in ("ent_coef", "target_entropy"):
        v = getattr(cfg, name)
        if isinstance(v, str):
            if v == "auto" or (name == "ent_coef" and v.startswith("auto_")
                               and _is_positive(v[5:])):
                continue
            raise _bad(name, v, "must be a number, 'auto'" + (" or 'auto_<initial value>'"
                                                              if name == "ent_coef" else ""))
        if name == "ent_coef" and not isinstance(v, bool) and isinstance(v, (int, float)) \
                and math.isfinite(v) and v < 0:
            raise _bad(name, v, "must be a number >= 0, 'auto' or 'auto_<initial value>' "
                                "(e.g. auto_0.1)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _bad(name, v, "must be a finite number or 'auto'"
                       + (" or 'auto_<initial value>'" if name == "ent_coef" else ""))
    arch = cfg.net_arch
    if not (isinstance(arch, tuple) and 1 <= len(arch) <= 8
            and all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 4096
                    for w in arch)):
        raise _bad("net_arch", list(arch) if isinstance(arch, tuple) else arch,
                   "must be a list of 1 to 8 layer widths in [1, 4096]")
    if cfg.stop_tracking is not None and cfg.eval_every == 0:
        raise _bad("stop_tracking", cfg.stop_tracking, "can never trigger with eval_every = 0 "
                   "(it stops at a periodic evaluation): set eval_every > 0 or leave it out")
    if cfg.buffer_size < cfg.n_envs:
        raise _bad("buffer_size", cfg.buffer_size, f"is smaller than n_envs {cfg.n_envs} "
                   "(SB3 keeps buffer_size / n_envs steps of each env)")
    if cfg.workers > cfg.n_envs:
        raise _bad("workers", cfg.workers, f"is more than n_envs {cfg.n_envs} (each worker "
                   "process steps at least one env)")
    if cfg.batch_size > cfg.buffer_size:
        raise _bad("batch_size", cfg.batch_size, f"is larger than buffer_size "
                   f"{cfg.buffer_size}")


def _is_positive(text: str) -> bool:
    try:
        return float(text) > 0 and math.isfinite(float(text))
    except ValueError:
        return False


def _coerce(name: str, value: Any) -> Any:
    """A TOML / command-line value as the field's type (lists -> tuples; an integer setting
    written in exponent form, ``1e6``, as the integer it is)."""
    if name == "net_arch" and isinstance(value, list):
        return tuple(value)
    if name in _INT_RANGES and isinstance(value, float) and math.isfinite(value) \
            and value.is_integer():
        return int(value)
    if name in ("learning_rate", "tau", "gamma", "cycle_s", "stop_tracking", "max_wall_s") \
            and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def config_from(base: TrainConfig | None = None, **changes: Any) -> TrainConfig:
    """``base`` (default: the defaults) with ``changes``; unknown names are one-line errors."""
    unknown = sorted(set(changes) - set(_FIELDS))
    if unknown:
        raise ValueError(f"unknown training setting(s) {', '.join(unknown)} (known: "
                         f"{', '.join(_FIELDS)})")
    values = base.to_dict() if base is not None else \
        {f.name: f.default for f in fields(TrainConfig)}
    values.update({k: _coerce(k, v) for k, v in changes.items()})
    values["net_arch"] = _coerce("net_arch", values["net_arch"])
    return TrainConfig(**values)


def load_config(source: str | Path, base: TrainConfig | None = None) -> TrainConfig:
    """A TOML hyper-parameter file (a path, or a name in :data:`HYPERPARAMS_DIR`) applied
    over ``base``. One-line errors for a missing file, bad TOML and bad keys/values."""
    path = Path(source)
    if not path.suffix and not path.exists():
        shipped = HYPERPARAMS_DIR / f"{source}.toml"
        if shipped.exists():
            path = shipped
        else:
            names = ", ".join(sorted(p.stem for p in HYPERPARAMS_DIR.glob("*.toml")))
            raise ValueError(f"--config {source!r}: no such file or shipped hyper-parameter "
                             f"set (shipped: {names})")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"--config {str(path)!r}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"--config {str(path)!r} is a directory") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"--config {str(path)!r} is not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"--config {str(path)!r} cannot be read ({exc})") from None
    data.pop("versions", None)
    nested = [k for k, v in data.items() if isinstance(v, dict)]
    if nested:
        raise ValueError(f"--config {str(path)!r}: unexpected table(s) {', '.join(nested)} "
                         "(settings are top-level keys)")
    try:
        return config_from(base, **data)
    except ValueError as exc:
        raise ValueError(f"--config {str(path)!r}: {exc}") from None


def parse_override(text: str) -> tuple[str, Any]:
    """``name=value`` (or RL-Zoo's ``name:value``), the value read as TOML (``1e-3``,
    ``[64, 64]``, ``"auto"``; a bare word is a string)."""
    sep = "=" if "=" in text else ":"
    name, _, raw = text.partition(sep)
    name = name.strip()
    if not name or not _ or not raw.strip():
        raise ValueError(f"--hyperparams {text!r}: write name=value, e.g. learning_rate=1e-3")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return name, value


def write_config(cfg: TrainConfig, path: Path, note: str | None = None) -> None:
    """``cfg`` as a flat TOML file; unset (None) settings are written as comments, and
    ``note`` as a last comment line."""
    import tomli_w

    d = cfg.to_dict()
    unset = [k for k, v in d.items() if v is None]
    text = "# fdm-explorer training configuration, resolved (fdm-explorer train --config FILE)\n"
    text += tomli_w.dumps({k: v for k, v in d.items() if v is not None})
    if unset:
        text += "# unset (the scenario's value / derived): " + ", ".join(unset) + "\n"
    if note:
        text += f"# {note}\n"
    atomic_write_text(path, text)


# --------------------------------------------------------------------------- checkpoints


def _rng_states(model: Any, env: Any) -> dict[str, Any]:
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 seeds it)
            "torch": torch.get_rng_state(),
            "action_space": model.action_space.np_random.bit_generator.state,
            "env": env.rng_state()}


def _restore_rng_states(states: dict[str, Any], model: Any, env: Any) -> None:
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    torch.set_rng_state(states["torch"])
    model.action_space.np_random.bit_generator.state = states["action_space"]
    env.set_rng_state(states["env"])


def write_checkpoint(run_dir: Path, model: Any, env: Any, state: dict[str, Any]) -> Path:
    """Save model, replay buffer, RNG states and ``state`` as ``checkpoints/step-<T>/``.

    Files are written into a fresh folder, ``state.json`` last; ``checkpoints/latest`` is
    then replaced atomically and older checkpoints beyond :data:`KEEP_CHECKPOINTS` go. A
    crash at any moment leaves the previous complete checkpoint readable.
    """
    root = run_dir / "checkpoints"
    root.mkdir(exist_ok=True)
    step = int(model.num_timesteps)
    final = root / f"step-{step:012d}"
    work = root / f".step-{step:012d}.partial"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    model.save(work / "model.zip")
    model.save_replay_buffer(work / "replay_buffer.pkl")
    with (work / "rng.pkl").open("wb") as fh:
        pickle.dump(_rng_states(model, env), fh)
    for name in ("model.zip", "replay_buffer.pkl", "rng.pkl"):
        with (work / name).open("rb") as fh:
            os.fsync(fh.fileno())
    atomic_write_text(work / "state.json", dumps({**state, "timesteps": step}))
    shutil.rmtree(final, ignore_errors=True)
    os.replace(work, final)
    fsync_dir(root)
    atomic_write_text(root / "latest", final.name + "\n")
    done = sorted(p for p in root.glob("step-*") if p.is_dir())
    for old in done[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old, ignore_errors=True)
    for stale in root.glob(".step-*.partial"):
        shutil.rmtree(stale, ignore_errors=True)
    return final


def _complete(ckpt: Path) -> dict[str, Any] | None:
    """The state of a complete checkpoint folder, or None."""
    try:
        state = json.loads((ckpt / "state.json").read_text())
    except (OSError, ValueError):
        return None
    if not all((ckpt / n).is_file() for n in ("model.zip", "replay_buffer.pkl", "rng.pkl")):
        return None
    return state if isinstance(state, dict) and "timesteps" in state else None


def latest_checkpoint(run_dir: Path) -> tuple[Path, dict[str, Any]] | None:
    """The newest complete checkpoint of ``run_dir`` and its state (None if there is none).

    ``checkpoints/latest`` is tried first, then every ``step-*`` folder, newest first."""
    root = run_dir / "checkpoints"
    candidates: list[Path] = []
    try:
        candidates.append(root / (root / "latest").read_text().strip())
    except OSError:
        pass
    candidates += sorted((p for p in root.glob("step-*") if p.is_dir()), reverse=True)
    for ckpt in candidates:
        state = _complete(ckpt)
        if state is not None:
            return ckpt, state
    return None


# --------------------------------------------------------------------------- training


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    from fdm_explorer import __version__

    return {"fdm_explorer": __version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": sys.version.split()[0]}


def make_env(cfg: TrainConfig, num_envs: int | None = None) -> Any:
    """The training vector env of ``cfg`` as an SB3 ``VecEnv``: ``cfg.workers`` processes
    (1: this one) step its envs. Episodes are deterministic for a (seed, workers) pair and
    differ between worker counts (see :mod:`fdm_explorer.envs.parallel`)."""
    from fdm_explorer.learning.vec_env import SB3VecEnv

    n = num_envs or cfg.n_envs
    return SB3VecEnv.make(n, workers=min(cfg.workers, n), dynamics=cfg.dynamics,
                          level=cfg.level, target=cfg.target, tau=cfg.cycle_s,
                          aircraft=cfg.aircraft, scenario=cfg.scenario, boundary=cfg.boundary)


def _policy_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    import torch

    act = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU,
           "leaky_relu": torch.nn.LeakyReLU}[cfg.activation]
    return {"net_arch": list(cfg.net_arch), "activation_fn": act}


def _sac_class(cfg: TrainConfig) -> Any:
    """SB3's SAC; for a fine-tuning run (``init_model``) the SAC whose warm-up flies the
    loaded policy (:class:`fdm_explorer.learning.finetune.PolicyWarmupSAC`)."""
    if cfg.init_model is not None:
        from fdm_explorer.learning.finetune import PolicyWarmupSAC

        return PolicyWarmupSAC
    from stable_baselines3 import SAC

    return SAC


def make_model(cfg: TrainConfig, env: Any) -> Any:
    """A fresh SB3 SAC of ``cfg`` on ``env`` (CPU); with ``init_model`` its networks,
    optimiser states and entropy coefficient are the model file's
    (:func:`fdm_explorer.learning.finetune.init_from`)."""
    model = _sac_class(cfg)("MlpPolicy", env, learning_rate=cfg.learning_rate,
                buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
                batch_size=cfg.batch_size, tau=cfg.tau, gamma=cfg.gamma,
                train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps,
                ent_coef=cfg.ent_coef, target_entropy=cfg.target_entropy,
                policy_kwargs=_policy_kwargs(cfg), seed=cfg.seed, device="cpu", verbose=0)
    env.seed(TRAIN_SEED_OFFSET + cfg.seed)  # training episodes: never an evaluate seed
    if cfg.init_model is not None:
        from fdm_explorer.learning.finetune import init_from

        init_from(model, cfg.init_model)
    return model


def _logger(run_dir: Path, purge_step: int | None = None) -> Any:
    """SB3 logger writing TensorBoard events into ``tb/SAC_1``; ``purge_step`` (resume)
    tells TensorBoard to drop the points at and after that step from the earlier files."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat
    from torch.utils.tensorboard import SummaryWriter

    folder = run_dir / "tb" / "SAC_1"
    folder.mkdir(parents=True, exist_ok=True)
    out = TensorBoardOutputFormat.__new__(TensorBoardOutputFormat)
    out.writer = SummaryWriter(log_dir=str(folder), purge_step=purge_step)
    out._is_closed = False
    return Logger(str(folder), [out])


#: The run directory's lock file: an OS lock (``flock``) held by the process training in it.
LOCK_FILE = ".lock"


def lock_run_dir(run_dir: Path, flag: str = "--run-dir") -> Any:
    """Take the run directory's lock for this process (creating the directory); returns the
    open lock file, to keep open for the life of the run (closing it releases the lock).

    A directory another process trains in (``train`` or ``--resume``) is a one-line
    ``ValueError`` naming that process; the lock goes with the process, however it ends.
    """
    import fcntl

    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"{flag} {str(run_dir)!r} is a file, not a directory")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        fh = open(run_dir / LOCK_FILE, "a+")  # noqa: SIM115 (held for the run's life)
    except OSError as exc:
        raise ValueError(f"{flag} {str(run_dir)!r}: cannot write there "
                         f"({exc.strerror or exc})") from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = " ".join(fh.read().split()) or "another process"
        fh.close()
        raise ValueError(f"{flag} {str(run_dir)!r} is in use by another training ({holder}): "
                         "wait for it to end, or name another --run-dir") from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()} since "
             f"{_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}\n")
    fh.flush()
    return fh


def _check_run_dir(run_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"--run-dir {str(run_dir)!r} is a file, not a directory")
    if run_dir.is_dir() and any(p.name != LOCK_FILE for p in run_dir.iterdir()):
        raise ValueError(f"--run-dir {str(run_dir)!r} already holds a run: continue it with "
                         "--resume, or name another --run-dir")


def train(cfg: TrainConfig, run_dir: str | Path, *, progress: bool = False,
          command: list[str] | None = None) -> dict[str, Any]:
    """Train a new agent into ``run_dir`` (which must not hold a run); returns the summary
    of :func:`_run` (final timesteps, best evaluation, wall-clock)."""
    run_dir = Path(run_dir)
    _check_run_dir(run_dir)
    created = not run_dir.exists()
    lock = lock_run_dir(run_dir)
    try:
        _check_run_dir(run_dir)  # (again, holding the lock: one run per directory)
        return _train_locked(cfg, run_dir, progress=progress, command=command)
    except BaseException:
        if created and not any(p.name != LOCK_FILE for p in run_dir.iterdir()):
            shutil.rmtree(run_dir, ignore_errors=True)  # refused before anything was written
        raise
    finally:
        lock.close()


def _train_locked(cfg: TrainConfig, run_dir: Path, *, progress: bool,
                  command: list[str] | None) -> dict[str, Any]:
    cfg_env = make_env(cfg)  # checks the scenario options before anything is written
    init = None
    if cfg.init_model is not None:
        cfg, init = _check_init_model(cfg, cfg_env)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(cfg, run_dir / "config.toml",
                 note=f"init_model sha256: {init['sha256']}" if init else None)
    atomic_write_text(run_dir / "run.json", json.dumps({
        "command": command or [], "versions": _versions(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        **({"init_model": init} if init else {})}, indent=2))
    _set_threads(cfg)
    model = make_model(cfg, cfg_env)
    model.set_logger(_logger(run_dir))
    (run_dir / "episodes.jsonl").touch()
    return _run(cfg, run_dir, model, cfg_env, state=None, progress=progress)


def _check_init_model(cfg: TrainConfig, env: Any) -> tuple[TrainConfig, dict[str, str]]:
    """``cfg`` with ``init_model`` as an absolute path, and its record for run.json (path,
    sha256); one-line ``ValueError`` if the file is no SAC model fitting ``env``."""
    from fdm_explorer.learning.finetune import check_init_model, file_sha256

    try:
        check_init_model(cfg.init_model, env, cfg.net_arch, cfg.activation)
    except ValueError:
        env.close()
        raise
    path = str(Path(cfg.init_model).resolve())
    return cfg.replace(init_model=path), {"path": path, "sha256": file_sha256(path)}


def resume(run_dir: str | Path, *, steps: int | None = None,
           progress: bool = False) -> dict[str, Any]:
    """Continue the run in ``run_dir`` from its newest complete checkpoint to its total step
    count (or ``steps``). Episodes in flight at the checkpoint start anew."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.toml").is_file():
        raise ValueError(f"--resume {str(run_dir)!r}: not a training run directory (no "
                         "config.toml)")
    lock = lock_run_dir(run_dir, "--resume")
    try:
        return _resume_locked(run_dir, steps=steps, progress=progress)
    finally:
        lock.close()


def _resume_locked(run_dir: Path, *, steps: int | None, progress: bool) -> dict[str, Any]:
    cfg = load_config(run_dir / "config.toml")
    if steps is not None:
        cfg = cfg.replace(steps=steps)
    found = latest_checkpoint(run_dir)
    if found is None:
        raise ValueError(f"--resume {str(run_dir)!r}: no complete checkpoint to resume from "
                         "(the run stopped before its first one): start it again")
    ckpt, state = found
    if state["timesteps"] >= cfg.total_steps:
        raise ValueError(f"--resume {str(run_dir)!r}: the run is complete ({state['timesteps']:,}"
                         f" of {cfg.total_steps:,} steps); pass a larger --steps to go on")
    _set_threads(cfg)
    env = make_env(cfg)
    model = _sac_class(cfg).load(ckpt / "model.zip", env=env, device="cpu")
    model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    with (ckpt / "rng.pkl").open("rb") as fh:
        _restore_rng_states(pickle.load(fh), model, env)
    model._last_obs = None  # start fresh episodes in the new env
    # the points after the checkpoint were logged by the lost steps: TensorBoard drops them
    model.set_logger(_logger(run_dir, purge_step=int(state["timesteps"]) + 1))
    _truncate_lines(run_dir / "episodes.jsonl", int(state["episodes"]))
    return _run(cfg, run_dir, model, env, state=state, progress=progress)


def _truncate_lines(path: Path, keep: int) -> None:
    """Keep the first ``keep`` complete lines of ``path`` (those the checkpoint counted)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        data = b""
    lines = data.split(b"\n")
    kept = b"".join(line + b"\n" for line in lines[:keep])
    if kept != data:
        atomic_write_bytes(path, kept)


def _torch_default_threads() -> int:
    """torch's own default: one thread per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _set_threads(cfg: TrainConfig) -> None:
    import torch

    torch.set_num_threads(cfg.torch_threads or _torch_default_threads())


def _run(cfg: TrainConfig, run_dir: Path, model: Any, env: Any, state: dict[str, Any] | None,
         progress: bool) -> dict[str, Any]:
    from fdm_explorer.learning.callbacks import TrainingCallback

    cb = TrainingCallback(cfg, run_dir, state=state, progress=progress)
    remaining = cfg.total_steps - int(model.num_timesteps)
    try:
        model.learn(total_timesteps=remaining, callback=cb, log_interval=None,
                    reset_num_timesteps=state is None, progress_bar=False)
        cb.finish(model, env)
        _record_result(run_dir, cb.summary())
    finally:
        cb.close()
        model.logger.close()
        env.close()
    return cb.summary()


def _record_result(run_dir: Path, summary: dict[str, Any]) -> None:
    """Add the run's cost so far to run.json (``result``: env steps, episodes, gradient
    steps, training and validation wall-clock [s]), e.g. for ``fdm-explorer transfer``."""
    path = run_dir / "run.json"
    try:
        run = json.loads(path.read_text())
    except (OSError, ValueError):
        run = {}
    run["result"] = {k: summary[k] for k in ("timesteps", "episodes", "gradient_steps",
                                             "train_wall_s", "eval_wall_s")}
    atomic_write_text(path, json.dumps(run, indent=2))


def _next_multiple(t: int, every: int) -> int:
    return (t // every + 1) * every if every else 0


def _score(entry: dict[str, Any], select_on: str = "tracking") -> tuple[float, ...]:
    """The ``select_on`` order of an evaluation ``entry`` (larger is better)."""
    out = []
    for key in SELECT_ON[select_on]:
        if key == "in_bounds_rate":
            n = max(1, sum(entry.get("terminations", {}).values()))
            out.append(1.0 - entry.get("terminations", {}).get("out_of_bounds", 0) / n)
        elif key == "mean_distance_m":
            out.append(-entry.get(key, math.inf))
        else:  # (a best model of an older run may lack a key: it then loses)
            out.append(entry.get(key, -math.inf))
    return tuple(out)


def _read_best(run_dir: Path) -> dict[str, Any] | None:
    try:
        best = json.loads((run_dir / "best_model.json").read_text())
    except (OSError, ValueError):
        return None
    return best if isinstance(best, dict) and "tracking_success_rate" in best else None
