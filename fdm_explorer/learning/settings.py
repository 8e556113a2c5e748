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

Imports neither stable-baselines3 nor torch: ``--help`` and ``reproduce``'s plan stay fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, get_args, get_type_hints

from fdm_explorer.config import BOUNDARY_RULES, DYNAMICS, LEVELS, TARGET_MODELS
from fdm_explorer.config.schema import check_value, int_in, int_text, spec, tau_seconds  # noqa: F401
from fdm_explorer.files import atomic_write_text

#: Training episodes are drawn from this + seed (never a seed ``evaluate`` accepts).
TRAIN_SEED_OFFSET = 2**32
#: The periodic (model-selection) evaluation flies this + seed unless ``eval_seed`` is set.
EVAL_SEED_OFFSET = 2**31
#: Hyper-parameter files shipped with the package (``--config NAME``).
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")  # fdm_explorer/learning/hyperparams
#: Most environment steps one run may take.
MAX_STEPS = 10**9
#: The hidden layers' activations ``activation`` may name (torch.nn's ReLU, Tanh, ELU...).
ACTIVATIONS = ("relu", "tanh", "elu", "leaky_relu")
#: How the training collects its transitions (``collection``): ``serial`` (step, then
#: update) or ``overlapped`` (the workers step while SAC updates).
COLLECTION = ("serial", "overlapped")
#: SAC's gradient steps (``sac_update``): ``sb3`` (stable-baselines3's ``SAC.train``) or
#: ``lean`` (the same update with less work per step on a CPU, equal to float rounding:
#: :class:`fdm_explorer.learning.sb3_internals.LeanUpdates`).
SAC_UPDATES = ("sb3", "lean")
#: The JSBSim resets of training episodes (``reset_trim``).
RESET_TRIMS = ("fast", "full")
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


def setting(
    lo: float | None = None,
    hi: float | None = None,
    *,
    flag: str | None = None,
    metavar: str | None = None,
    flag_type: Any = None,
    **spec_args: Any,
) -> Any:
    """A field of :class:`TrainConfig`: its :func:`~fdm_explorer.config.schema.spec` (range
    or choices, default, help, unit) and how ``fdm-explorer train`` exposes it as an option:
    ``flag``, the option's dest (``"n_envs"`` for ``--n-envs``; None: a ``--hyperparams`` /
    TOML setting only), its ``metavar`` and ``flag_type`` (the argparse type, where it is not
    the one :func:`add_arguments` derives from the range).

    ``help`` is the option's help: ``{default}`` and ``{scenario}`` (the shipped scenario)
    are filled in, and `` (default: <value>)`` is appended unless it says its default."""
    f = spec(lo, hi, **spec_args)
    meta = {**f.metadata, "flag": flag, "metavar": metavar, "flag_type": flag_type}
    return dataclasses.field(default=f.default, metadata=meta)


_SELECT_HELP = (
    "what picks best_model.zip among the held-out evaluations, compared first "
    "(then tracking success, MAR): " + ", ".join(f"{k} ({v[0]})" for k, v in SELECT_ON.items())
)


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run (TOML keys of ``--config``, same names); each field's
    metadata (:func:`setting`) holds its range or choices, unit, help and option."""

    # task (None: the scenario's value)
    dynamics: str = setting(
        choices=DYNAMICS, default="kinematic", flag="dynamics", help="dynamics back end"
    )
    level: int = setting(
        int(min(LEVELS)),
        int(max(LEVELS)),
        choices=tuple(map(int, LEVELS)),
        default=3,
        flag="level",
        help="difficulty level",
    )
    target: str | None = setting(
        choices=TARGET_MODELS,
        default=None,
        flag="target",
        help="target motion (default: the scenario's, {scenario.target.model})",
    )
    scenario: str = setting(
        default="explorer",
        flag="scenario",
        metavar="NAME_OR_TOML",
        help="scenario name or TOML path",
    )
    boundary: str | None = setting(
        choices=BOUNDARY_RULES,
        default=None,
        flag="boundary",
        help="map rule (default: the scenario's)",
    )
    aircraft: str | None = setting(
        default=None,
        flag="aircraft",
        metavar="NAME_OR_TOML",
        help="aircraft profile (default: the back end's)",
    )
    cycle_s: float | None = setting(
        0.0,
        60.0,
        lo_open=True,
        default=None,
        unit="s",
        flag="tau",
        metavar="SECONDS",
        flag_type=tau_seconds,
        help="operating cycle [s], overrides --level's (setting cycle_s; default: the level's)",
    )
    seed: int = setting(
        0,
        2**32 - 1,
        default=0,
        flag="seed",
        help="seed of the networks, the warm-up and the training episodes",
    )
    steps: int = setting(
        1,
        MAX_STEPS,
        default=300_000,
        unit="steps",
        flag="steps",
        help="environment steps in total (default: {default:,}); with --resume a new total",
    )  # rounded up to a multiple of n_envs
    # environments
    n_envs: int = setting(1, 4096, default=32, flag="n_envs", help="episodes stepped together")
    # SAC (stable-baselines3 names)
    learning_rate: float = setting(
        0.0, 1.0, lo_open=True, default=1e-3, help="Adam's learning rate (actor, critics, ent_coef)"
    )
    buffer_size: int = setting(
        1, 10**8, default=300_000, unit="transitions", help="replay buffer capacity"
    )
    learning_starts: int = setting(
        0,
        MAX_STEPS,
        default=5_000,
        unit="steps",
        help="warm-up steps (random actions) before any update",
    )
    batch_size: int = setting(
        1, 65_536, default=256, unit="transitions", help="minibatch of one gradient step"
    )
    tau: float = setting(
        0.0,
        1.0,
        lo_open=True,
        default=0.005,
        help="soft-update rate of the target critics (not the cycle)",
    )
    gamma: float = setting(0.0, 1.0, default=0.99, help="discount factor per cycle")
    train_freq: int = setting(
        1,
        10**6,
        default=1,
        unit="batch steps",
        help="batch steps (of n_envs environment steps) between updates",
    )
    gradient_steps: int = setting(1, 10**4, default=2, help="gradient steps per update")
    ent_coef: str | float = setting(
        default="auto", help="entropy coefficient: >= 0, 'auto' (learned) or 'auto_<initial value>'"
    )
    target_entropy: str | float = setting(
        default="auto",
        help="entropy target of a learned ent_coef: a number or 'auto' (-(action dimensions))",
    )
    net_arch: tuple[int, ...] = setting(
        default=(128, 128), help="hidden layer widths of the actor and critics"
    )
    activation: str = setting(
        choices=ACTIVATIONS, default="relu", help="activation of the hidden layers"
    )
    torch_threads: int = setting(
        0,
        1024,
        default=1,
        help="torch threads, 0: torch's default (all cores); 1 is robust on a shared CPU",
    )
    workers: int = setting(
        1,
        4096,
        default=1,
        flag="workers",
        metavar="N",
        help="processes stepping the --n-envs episodes, at most n_envs; "
        "worth it for jsbsim; the episodes depend on (seed, N) "
        "(default: {default}, in this process)",
    )
    collection: str = setting(
        choices=COLLECTION,
        default="serial",
        flag="collection",
        help="serial: the env steps, then SAC's updates; overlapped: "
        "env worker processes (--workers of them, 1 included) "
        "fly the next batch while SAC updates, on actions of "
        "the policy before those updates",
    )
    sac_update: str = setting(
        choices=SAC_UPDATES,
        default="sb3",
        help="SAC's gradient steps: sb3 (stable-baselines3's own) or lean (the same "
        "losses with fused Adam and target updates, a gather-only replay sample and "
        "no critic weight gradients in the actor loss; equal to float rounding)",
    )
    reset_trim: str = setting(
        choices=RESET_TRIMS,
        default="fast",
        help="JSBSim resets of the training episodes: fast (trimmed "
        "by Newton steps from cached cell trims, the full trim's "
        "episodes within docs/jsbsim.md's tolerance) or full "
        "(JSBSim's full trim each reset, as evaluate flies)",
    )
    # evaluation, checkpoints, logs
    eval_every: int = setting(
        0,
        MAX_STEPS,
        default=20_000,
        unit="steps",
        flag="eval_every",
        metavar="STEPS",
        help="held-out evaluation every STEPS steps, 0: none",
    )
    eval_episodes: int = setting(
        1, 100_000, default=200, flag="eval_episodes", help="episodes per evaluation"
    )
    eval_seed: int | None = setting(
        0,
        2**63 - 1,
        default=None,
        help="seed of the held-out evaluation (default: EVAL_SEED_OFFSET + seed)",
    )
    checkpoint_every: int = setting(
        0,
        MAX_STEPS,
        default=50_000,
        unit="steps",
        flag="checkpoint_every",
        metavar="STEPS",
        help="checkpoint (model, replay buffer, RNG states) every STEPS steps",
    )  # 0: only at the end
    log_every: int = setting(
        1, MAX_STEPS, default=5_000, unit="steps", help="steps between TensorBoard points"
    )
    stop_tracking: float | None = setting(
        0.0,
        1.0,
        default=None,
        flag="stop_tracking",
        metavar="RATE",
        flag_type=float,
        help="stop once a held-out evaluation reaches this "
        "tracking-success rate (default: train all "
        "--steps)",
    )
    select_on: str = setting(
        choices=tuple(SELECT_ON), default="tracking", flag="select_on", help=_SELECT_HELP
    )
    select_alpha: float = setting(
        0.0,
        0.5,
        default=0.05,
        flag="select_alpha",
        metavar="P",
        flag_type=float,
        help="a new evaluation replaces the best only when its rate (select_on's first) is "
        "higher by a one-sided Fisher exact test at this level, or not lower and its MAR "
        "higher (fdm_explorer.learning.selection); 0: the plain key order",
    )
    max_wall_s: float | None = setting(
        0.0,
        1e7,
        lo_open=True,
        default=None,
        unit="s",
        help="stop after this training wall-clock (default: no limit)",
    )
    # fine-tuning: start from this trained SAC model zip (None: fresh networks)
    init_model: str | None = setting(
        default=None,
        flag="init_model",
        metavar="PATH",
        help="fine-tune: start from this trained SAC model .zip "
        "(networks, their optimiser states, entropy "
        "coefficient; its warm-up flies that policy; spaces "
        "and net_arch must match) (default: fresh networks)",
    )

    def __post_init__(self) -> None:
        check_config(self)

    @property
    def validation_seed(self) -> int:
        """The seed of the periodic held-out evaluation."""
        return EVAL_SEED_OFFSET + self.seed if self.eval_seed is None else self.eval_seed

    @property
    def total_steps(self) -> int:
        """``steps`` rounded up to whole batch steps."""
        return -(-self.steps // self.n_envs) * self.n_envs

    def replace(self, **changes: Any) -> TrainConfig:
        """This configuration with ``changes`` (checked)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The settings by name (``net_arch`` as a list, as TOML writes it)."""
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


#: stable-baselines3's SAC defaults, as a ``TrainConfig`` change (one env, UTD 1, 2 x 256,
#: Adam 3e-4, 1e6 buffer, 100 warm-up steps, torch's threads): the reference of
#: ``scripts/bench_train.py``.
SB3_DEFAULTS: dict[str, Any] = {
    "n_envs": 1,
    "learning_rate": 3e-4,
    "buffer_size": 1_000_000,
    "learning_starts": 100,
    "batch_size": 256,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
    "ent_coef": "auto",
    "target_entropy": "auto",
    "net_arch": (256, 256),
    "activation": "relu",
    "torch_threads": 0,
}

_FIELDS = {f.name: f for f in fields(TrainConfig)}


def _scalar_type(name: str) -> tuple[type | None, bool]:
    """The type of a setting, int, float or str (None for those checked explicitly:
    ``ent_coef``, ``target_entropy``, ``net_arch``), and whether it may be None."""
    hint = get_type_hints(TrainConfig)[name]
    args = get_args(hint)
    optional = type(None) in args
    if optional:
        hint = next(a for a in args if a is not type(None))
    return (hint if hint in (int, float, str) else None), optional


#: Each setting's (type, may be None) of :func:`_scalar_type`.
_TYPES = {name: _scalar_type(name) for name in _FIELDS}


def _check_rank(f: dataclasses.Field) -> int:
    """Integers are checked first, then choices, names, numbers (as they always were)."""
    typ = _TYPES[f.name][0]
    return 0 if typ is int else 3 if typ is float else 1 if f.metadata["choices"] else 2


#: The range-checked settings as (field, type, may be None), in the order of the checks
#: (the first bad one is reported).
_CHECKED = [
    (f, *_TYPES[f.name])
    for f in sorted((f for f in _FIELDS.values() if _TYPES[f.name][0] is not None), key=_check_rank)
]


def _bad(name: str, value: Any, what: str) -> ValueError:
    return ValueError(f"training setting {name} = {value!r} {what}")


def _expected(meta: Any, typ: type | None) -> str:
    """What a range-checked setting must be, as its error message says it."""
    lo, hi = meta["lo"], meta["hi"]
    if typ is int:
        return f"must be an integer in [{lo}, {hi:,}]"
    if typ is float:
        return f"must be a number in {'(' if meta['lo_open'] else '['}{lo:g}, {hi:g}]"
    if meta["choices"]:
        return f"is not one of {', '.join(meta['choices'])}"
    return "must be a non-empty name or path"


def check_config(cfg: TrainConfig) -> None:
    """One-line ``ValueError`` for the first setting out of its range or choices (the
    fields' metadata), then the checks of the entropy settings, ``net_arch`` and the
    settings that bound each other."""
    for f, typ, optional in _CHECKED:
        v = getattr(cfg, f.name)
        if v is None and optional:
            continue
        try:
            check_value(v, typ, f.metadata, f.name)
        except ValueError:
            raise _bad(f.name, v, _expected(f.metadata, typ)) from None
        if typ is str and not v:
            raise _bad(f.name, v, _expected(f.metadata, typ))
    _check_entropy(cfg)
    arch = cfg.net_arch
    if not (
        isinstance(arch, tuple)
        and 1 <= len(arch) <= 8
        and all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 4096 for w in arch)
    ):
        raise _bad(
            "net_arch",
            list(arch) if isinstance(arch, tuple) else arch,
            "must be a list of 1 to 8 layer widths in [1, 4096]",
        )
    _check_bounds(cfg)


def _check_entropy(cfg: TrainConfig) -> None:
    """``ent_coef``: a number >= 0, 'auto' or 'auto_<initial value>'; ``target_entropy``: a
    number or 'auto'."""
    for name in ("ent_coef", "target_entropy"):
        v = getattr(cfg, name)
        if isinstance(v, str):
            if v == "auto" or (
                name == "ent_coef" and v.startswith("auto_") and _is_positive(v[5:])
            ):
                continue
            raise _bad(
                name,
                v,
                "must be a number, 'auto'"
                + (" or 'auto_<initial value>'" if name == "ent_coef" else ""),
            )
        if (
            name == "ent_coef"
            and not isinstance(v, bool)
            and isinstance(v, (int, float))
            and math.isfinite(v)
            and v < 0
        ):
            raise _bad(
                name, v, "must be a number >= 0, 'auto' or 'auto_<initial value>' (e.g. auto_0.1)"
            )
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _bad(
                name,
                v,
                "must be a finite number or 'auto'"
                + (" or 'auto_<initial value>'" if name == "ent_coef" else ""),
            )


def _check_bounds(cfg: TrainConfig) -> None:
    """The settings that bound each other."""
    if cfg.stop_tracking is not None and cfg.eval_every == 0:
        raise _bad(
            "stop_tracking",
            cfg.stop_tracking,
            "can never trigger with eval_every = 0 "
            "(it stops at a periodic evaluation): set eval_every > 0 or leave it out",
        )
    if cfg.buffer_size < cfg.n_envs:
        raise _bad(
            "buffer_size",
            cfg.buffer_size,
            f"is smaller than n_envs {cfg.n_envs} "
            "(SB3 keeps buffer_size / n_envs steps of each env)",
        )
    if cfg.workers > cfg.n_envs:
        raise _bad(
            "workers",
            cfg.workers,
            f"is more than n_envs {cfg.n_envs} (each worker process steps at least one env)",
        )
    if cfg.batch_size > cfg.buffer_size:
        raise _bad("batch_size", cfg.batch_size, f"is larger than buffer_size {cfg.buffer_size}")


def _is_positive(text: str) -> bool:
    try:
        return float(text) > 0 and math.isfinite(float(text))
    except ValueError:
        return False


def _coerce(name: str, value: Any) -> Any:
    """A TOML / command-line value as the field's type (lists -> tuples; an integer setting
    written in exponent form, ``1e6``, as the integer it is; an integer for a number)."""
    if name == "net_arch" and isinstance(value, list):
        return tuple(value)
    typ = _TYPES[name][0] if name in _TYPES else None
    if typ is int and isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def config_from(base: TrainConfig | None = None, **changes: Any) -> TrainConfig:
    """``base`` (default: the defaults) with ``changes``; unknown names are one-line errors."""
    unknown = sorted(set(changes) - set(_FIELDS))
    if unknown:
        raise ValueError(
            f"unknown training setting(s) {', '.join(unknown)} (known: {', '.join(_FIELDS)})"
        )
    values = (
        base.to_dict() if base is not None else {f.name: f.default for f in fields(TrainConfig)}
    )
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
            raise ValueError(
                f"--config {source!r}: no such file or shipped hyper-parameter "
                f"set (shipped: {names})"
            )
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
        raise ValueError(
            f"--config {str(path)!r}: unexpected table(s) {', '.join(nested)} "
            "(settings are top-level keys)"
        )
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


# --------------------------------------------------------------------------- command line

#: The settings ``fdm-explorer train`` takes as options: option dest -> setting name (in
#: the order of the fields), from the fields' ``flag`` metadata.
FLAGS: dict[str, str] = {
    f.metadata["flag"]: f.name for f in _FIELDS.values() if f.metadata.get("flag")
}


def _option(f: dataclasses.Field, scenario: Any) -> dict[str, Any]:
    """The ``add_argument`` keywords of the option of setting ``f``: default None (not
    given: the configuration's value), type and choices from its range, help from its
    metadata."""
    meta, typ = f.metadata, _TYPES[f.name][0]
    kw: dict[str, Any] = {"default": None}
    if meta["flag_type"] is not None:
        kw["type"] = meta["flag_type"]
    elif typ is int and meta["choices"]:
        kw.update(type=int, choices=list(meta["choices"]))
    elif typ is int:
        kw["type"] = int_in(meta["lo"], meta["hi"])
    elif meta["choices"]:
        kw["choices"] = meta["choices"]
    if meta["metavar"]:
        kw["metavar"] = meta["metavar"]
    text = meta["help"].format(default=f.default, scenario=scenario)
    if "default:" not in text:
        text += f" (default: {f.default:,})" if typ is int else f" (default: {f.default})"
    kw["help"] = text
    return kw


def add_arguments(parser: argparse.ArgumentParser, scenario: Any = None) -> None:
    """Add to ``parser`` the option of each setting of :data:`FLAGS` (``--n-envs`` for
    ``n_envs``, ``--tau`` for ``cycle_s``), each defaulting to None; read them back with
    :func:`changes_from_args`. ``scenario`` (default: the shipped 'explorer') names the
    defaults the scenario decides in the help."""
    if scenario is None:
        from fdm_explorer.config import load_scenario

        scenario = load_scenario("explorer")
    for dest, name in FLAGS.items():
        parser.add_argument(
            f"--{dest.replace('_', '-')}", dest=dest, **_option(_FIELDS[name], scenario)
        )


def changes_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The settings given as options in ``args`` (those of :func:`add_arguments` not None),
    by setting name: ``config_from(cfg, **changes_from_args(args))``."""
    return {
        name: getattr(args, dest)
        for dest, name in FLAGS.items()
        if getattr(args, dest, None) is not None
    }
