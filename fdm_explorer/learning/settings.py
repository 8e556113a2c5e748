"""The settings of a training run: :class:`TrainConfig`, reading and writing its TOML
files (``--config``, ``config.toml``), ``--hyperparams`` overrides, and its validation.

:class:`TrainConfig` holds every setting of a run; its defaults are the project's, found
by measurement on a 2-core CPU (``scripts/bench_train.py``): 32 episodes stepped as one
batch by the native vector env (:class:`~fdm_explorer.learning.vec_env.SB3VecEnv`), 2 gradient
steps per batch step (an update-to-data ratio of 1/16), 2 x 128 ReLU networks, Adam 1e-3.
SB3's own SAC defaults are :data:`SB3_DEFAULTS` (hyper-parameter file ``sb3-defaults``).
Hyper-parameter names are SB3's (``tau`` is the soft-update rate; the operating cycle is
``cycle_s``), so an RL-Zoo hyper-parameter set reads across.

Seeds: training episodes are drawn from ``TRAIN_SEED_OFFSET + seed`` (>= 2**32) and the
periodic evaluation flies ``eval_seed`` (default ``EVAL_SEED_OFFSET + seed``), so neither
is a seed of ``fdm-explorer evaluate`` (default 0, at most 2**32 - 1) below 2**31: a
reported evaluation never flies a training or model-selection episode.

Imports neither stable-baselines3 nor torch: reading or checking a configuration (the
command line's ``--help``, ``reproduce``'s plan) stays fast.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from fdm_explorer.config import BOUNDARY_RULES, DYNAMICS, LEVELS, TARGET_MODELS
from fdm_explorer.files import atomic_write_text

#: Training episodes are drawn from this + seed (never a seed ``evaluate`` accepts).
TRAIN_SEED_OFFSET = 2**32
#: The periodic (model-selection) evaluation flies this + seed unless ``eval_seed`` is set.
EVAL_SEED_OFFSET = 2**31
#: Hyper-parameter files shipped with the package (``--config NAME``).
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")  # fdm_explorer/learning/hyperparams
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
