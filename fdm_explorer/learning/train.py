"""Train a Soft Actor-Critic agent (stable-baselines3) on the tracking task (SPEC §8).

:func:`train` starts a run of a :class:`~fdm_explorer.learning.settings.TrainConfig` (the
settings, their files, checks and seeds: :mod:`fdm_explorer.learning.settings`);
:func:`resume` continues one from its newest checkpoint
(:mod:`fdm_explorer.learning.checkpoint`). A run directory holds ``config.toml`` (the run
again with ``--config``), ``run.json`` (command, versions, resumes, ``result``),
``episodes.jsonl``, ``evaluations.json``, ``best_model.zip`` / ``best_model.json`` (the
evaluation :mod:`fdm_explorer.learning.selection` picks), ``final_model.zip``, ``tb/SAC_1/`` and
``checkpoints/step-<T>/`` (``checkpoints/latest`` the newest); docs/training.md has them."""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text, versions
from fdm_explorer.learning.checkpoint import (
    KEEP_CHECKPOINTS,
    DamagedCheckpoint,
    Skipped,
    check_lines,
    file_sha256,
    latest_checkpoint,
    restore,
    skipped_note,
    step_of,
    truncate_lines,
    write_checkpoint,
)
from fdm_explorer.learning.run_files import (
    check_work,
    load_run_config,
    read_run_record,
    record_result,
    record_resume,
    record_steps,
)
from fdm_explorer.learning.settings import (
    ACTIVATIONS,
    EVAL_SEED_OFFSET,
    HYPERPARAMS_DIR,
    MAX_STEPS,
    SB3_DEFAULTS,
    SELECT_ON,
    TRAIN_SEED_OFFSET,
    TrainConfig,
    check_config,
    config_from,
    load_config,
    parse_override,
    write_config,
)

#: The names of the settings and checkpoint modules that callers read from here too.
__all__ = [
    "ACTIVATIONS",
    "EVAL_SEED_OFFSET",
    "HYPERPARAMS_DIR",
    "KEEP_CHECKPOINTS",
    "LOCK_FILE",
    "MAX_STEPS",
    "SB3_DEFAULTS",
    "SELECT_ON",
    "TRAIN_SEED_OFFSET",
    "TB_FOLDER",
    "TrainConfig",
    "check_config",
    "config_from",
    "latest_checkpoint",
    "load_config",
    "lock_run_dir",
    "make_env",
    "make_model",
    "parse_override",
    "resume",
    "train",
    "versions",
    "write_checkpoint",
    "write_config",
]

#: The TensorBoard events' folder in a run directory (SB3's name for a first SAC run).
TB_FOLDER = Path("tb") / "SAC_1"

# --------------------------------------------------------------------------- training


def make_env(cfg: TrainConfig, num_envs: int | None = None) -> Any:
    """The training vector env of ``cfg`` as an SB3 ``VecEnv``: ``cfg.workers`` processes
    (1: this one) step its envs. Episodes are deterministic for a (seed, workers) pair and
    differ between worker counts (see :mod:`fdm_explorer.envs.parallel`)."""
    from fdm_explorer.learning.vec_env import SB3VecEnv

    n = num_envs or cfg.n_envs
    return SB3VecEnv.make(
        n,
        workers=min(cfg.workers, n),
        processes=cfg.collection == "overlapped",
        dynamics=cfg.dynamics,
        level=cfg.level,
        target=cfg.target,
        tau=cfg.cycle_s,
        aircraft=cfg.aircraft,
        scenario=cfg.scenario,
        boundary=cfg.boundary,
        fast_reset=cfg.reset_trim == "fast",
    )


def _policy_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    import torch

    act = {
        "relu": torch.nn.ReLU,
        "tanh": torch.nn.Tanh,
        "elu": torch.nn.ELU,
        "leaky_relu": torch.nn.LeakyReLU,
    }[cfg.activation]
    return {"net_arch": list(cfg.net_arch), "activation_fn": act}


def _sac_class(cfg: TrainConfig) -> Any:
    """SB3's SAC; for a fine-tuning run (``init_model``) the SAC whose warm-up flies the
    loaded policy (:class:`fdm_explorer.learning.sb3_internals.PolicyWarmupSAC`); with
    ``collection = "overlapped"`` either with its updates run while the env workers step
    (:class:`~fdm_explorer.learning.sb3_internals.OverlappedUpdates`); with ``sac_update =
    "lean"`` with :class:`~fdm_explorer.learning.sb3_internals.LeanUpdates`' gradient
    steps."""
    from stable_baselines3 import SAC

    from fdm_explorer.learning.sb3_internals import PolicyWarmupSAC, lean, overlapped

    sac: type = PolicyWarmupSAC if cfg.init_model is not None else SAC
    if cfg.sac_update == "lean":
        sac = _MADE.setdefault(("lean", sac), lean(sac))
    if cfg.collection == "overlapped":
        sac = _MADE.setdefault(("overlapped", sac), overlapped(sac))
    return sac


#: The SAC classes made so far, by (what was added, base class): SB3 loads by class.
_MADE: dict[tuple[str, type], type] = {}


def make_model(cfg: TrainConfig, env: Any) -> Any:
    """A fresh SB3 SAC of ``cfg`` on ``env`` (CPU); with ``init_model`` its networks,
    optimiser states and entropy coefficient are the model file's
    (:func:`fdm_explorer.learning.finetune.init_from`)."""
    model = _sac_class(cfg)(
        "MlpPolicy",
        env,
        learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=cfg.train_freq,
        gradient_steps=cfg.gradient_steps,
        ent_coef=cfg.ent_coef,
        target_entropy=cfg.target_entropy,
        policy_kwargs=_policy_kwargs(cfg),
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    env.seed(TRAIN_SEED_OFFSET + cfg.seed)  # training episodes: never an evaluate seed
    if cfg.init_model is not None:
        from fdm_explorer.learning.finetune import init_from

        init_from(model, cfg.init_model)
    return model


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
        raise ValueError(
            f"{flag} {str(run_dir)!r}: cannot write there ({exc.strerror or exc})"
        ) from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = " ".join(fh.read().split()) or "another process"
        fh.close()
        raise ValueError(
            f"{flag} {str(run_dir)!r} is in use by another training ({holder}): "
            "wait for it to end, or name another --run-dir"
        ) from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()} since {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}\n")
    fh.flush()
    return fh


def _check_run_dir(run_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"--run-dir {str(run_dir)!r} is a file, not a directory")
    if run_dir.is_dir() and any(p.name != LOCK_FILE for p in run_dir.iterdir()):
        raise ValueError(
            f"--run-dir {str(run_dir)!r} already holds a run: continue it with "
            "--resume, or name another --run-dir"
        )


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    *,
    progress: bool = False,
    command: list[str] | None = None,
) -> dict[str, Any]:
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


def _train_locked(
    cfg: TrainConfig, run_dir: Path, *, progress: bool, command: list[str] | None
) -> dict[str, Any]:
    from fdm_explorer.learning.sb3_internals import tensorboard_logger

    cfg_env = make_env(cfg)  # checks the scenario options before anything is written
    init = None
    if cfg.init_model is not None:
        cfg, init = _check_init_model(cfg, cfg_env)
    _set_threads(cfg)
    model = make_model(cfg, cfg_env)
    try:
        check_work(cfg, model, run_dir)
    except ValueError:
        cfg_env.close()
        raise
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(
        cfg, run_dir / "config.toml", note=f"init_model sha256: {init['sha256']}" if init else None
    )
    atomic_write_text(
        run_dir / "run.json",
        json.dumps(
            {
                "command": command or [],
                "versions": versions(),
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "collection": cfg.collection,
                "workers": cfg.workers,
                "reset_trim": cfg.reset_trim,
                "sac_update": cfg.sac_update,
                **({"init_model": init} if init else {}),
            },
            indent=2,
        ),
    )
    model.set_logger(tensorboard_logger(run_dir / TB_FOLDER))
    (run_dir / "episodes.jsonl").touch()
    return _run(cfg, run_dir, model, cfg_env, state=None, progress=progress)


def _check_init_model(cfg: TrainConfig, env: Any) -> tuple[TrainConfig, dict[str, str]]:
    """``cfg`` with ``init_model`` as an absolute path, and its record for run.json (path,
    sha256); one-line ``ValueError`` if the file is no SAC model fitting ``env``."""
    from fdm_explorer.learning.finetune import check_init_model

    assert cfg.init_model is not None  # called only for a run with an init model
    try:
        check_init_model(cfg.init_model, env, cfg.net_arch, cfg.activation)
    except ValueError:
        env.close()
        raise
    path = str(Path(cfg.init_model).resolve())
    return cfg.replace(init_model=path), {"path": path, "sha256": file_sha256(path)}


def resume(
    run_dir: str | Path,
    *,
    steps: int | None = None,
    progress: bool = False,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """Continue the run in ``run_dir`` from its newest complete checkpoint to its total step
    count (or ``steps``). Episodes in flight at the checkpoint start anew. run.json's
    ``resumes`` records each (when, from which step, ``command``, checkpoints passed over)."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.toml").is_file():
        raise ValueError(
            f"--resume {str(run_dir)!r}: not a training run directory (no config.toml)"
        )
    lock = lock_run_dir(run_dir, "--resume")
    try:
        return _resume_locked(run_dir, steps=steps, progress=progress, command=command)
    finally:
        lock.close()


def _resume_locked(
    run_dir: Path, *, steps: int | None, progress: bool, command: list[str] | None
) -> dict[str, Any]:
    from fdm_explorer.learning.sb3_internals import tensorboard_logger

    cfg = load_run_config(run_dir)
    read_run_record(run_dir)  # a damaged run.json is refused, never replaced
    recorded_steps = cfg.steps
    if steps is not None:
        cfg = cfg.replace(steps=steps)
    skipped: list[Skipped] = []
    found = _restore_newest(run_dir, cfg, skipped)
    if found is None:  # stopped before its first checkpoint: it starts again from step 0
        if cfg.steps != recorded_steps:
            record_steps(run_dir, cfg)
        return _restart(run_dir, cfg, progress=progress, command=command)
    ckpt, state, model, env = found
    try:
        check_lines(run_dir / "episodes.jsonl", int(state["episodes"]))
    except ValueError:
        env.close()
        raise
    if cfg.steps != recorded_steps:  # the new total is the run's: a later --resume goes on
        record_steps(run_dir, cfg)
    if skipped:
        _set_aside(skipped, int(state["timesteps"]))
        print(
            f"fdm-explorer: warning: {skipped_note(skipped, int(state['timesteps']))}",
            file=sys.stderr,
        )
    # the points after the checkpoint were logged by the lost steps: TensorBoard drops them
    model.set_logger(
        tensorboard_logger(run_dir / TB_FOLDER, purge_step=int(state["timesteps"]) + 1)
    )
    truncate_lines(run_dir / "episodes.jsonl", int(state["episodes"]))
    record_resume(
        run_dir,
        {
            "at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "from_step": int(state["timesteps"]),
            "to_step": cfg.total_steps,
            "collection": cfg.collection,
            "sac_update": cfg.sac_update,
            "command": command or [],
            **(
                {"passed_over": [{"checkpoint": s.path.name, "reason": s.reason} for s in skipped]}
                if skipped
                else {}
            ),
        },
    )
    return _run(cfg, run_dir, model, env, state=state, progress=progress)


def _restore_newest(
    run_dir: Path,
    cfg: TrainConfig,
    skipped: list[Skipped],
) -> tuple[Path, dict[str, Any], Any, Any] | None:
    """The newest checkpoint of ``run_dir`` that verifies and loads (those passed over are
    appended to ``skipped``), its state, its model and the env it runs on (built once the
    checkpoint's configuration matched ``cfg``: :func:`check_resume_config`); None for a
    run without any checkpoint."""
    env = None
    try:
        while True:
            found = latest_checkpoint(run_dir, skipped)
            if found is None and not skipped:
                return None  # the run stopped before its first checkpoint
            if found is None:
                why = "every checkpoint is damaged: " + "; ".join(
                    f"{s.path.name}: {s.reason}" for s in skipped
                )
                raise ValueError(
                    f"--resume {str(run_dir)!r}: no complete checkpoint to "
                    f"resume from ({why}): start it again"
                )
            ckpt, state = found
            if state["timesteps"] >= cfg.total_steps:
                raise ValueError(
                    f"--resume {str(run_dir)!r}: the run is complete "
                    f"({state['timesteps']:,} of {cfg.total_steps:,} steps); "
                    "pass a larger --steps to go on"
                )
            check_resume_config(cfg, state, ckpt, run_dir)  # before anything is built
            if env is None:
                _set_threads(cfg)
                env = make_env(cfg)
            try:
                return ckpt, state, restore(ckpt, _sac_class(cfg), env), env
            except DamagedCheckpoint as exc:
                if "files" in state:  # its files verified: no damage but a real failure
                    raise (exc.__cause__ or exc) from None
                skipped.append(Skipped(ckpt, step_of(ckpt), f"{exc.path.name} {exc.reason}"))
    except BaseException:
        if env is not None:
            env.close()
        raise


def _restart(
    run_dir: Path, cfg: TrainConfig, *, progress: bool, command: list[str] | None
) -> dict[str, Any]:
    """A run stopped before its first checkpoint, trained again from step 0 in its own
    folder with its own configuration (run.json's history kept, the resume recorded)."""
    from fdm_explorer.learning.sb3_internals import tensorboard_logger

    print(
        f"fdm-explorer: {run_dir} stopped before its first checkpoint: training it again "
        "from step 0",
        file=sys.stderr,
    )
    env = make_env(cfg)
    if cfg.init_model is not None:
        cfg, _ = _check_init_model(cfg, env)
    _set_threads(cfg)
    model = make_model(cfg, env)
    model.set_logger(tensorboard_logger(run_dir / TB_FOLDER, purge_step=1))
    truncate_lines(run_dir / "episodes.jsonl", 0)
    record_resume(
        run_dir,
        {
            "at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "from_step": 0,
            "to_step": cfg.total_steps,
            "command": command or [],
        },
    )
    return _run(cfg, run_dir, model, env, state=None, progress=progress)


def _set_aside(skipped: list[Skipped], resumed_at: int) -> None:
    """Rename the damaged checkpoints of steps after ``resumed_at`` (steps the resumed run
    flies again) to ``damaged-step-<T>``: kept for inspection, never resumed from, never
    counted among the checkpoints kept."""
    for s in skipped:
        if (s.timesteps or 0) > resumed_at and s.path.is_dir():
            aside = s.path.with_name(f"damaged-{s.path.name}")
            shutil.rmtree(aside, ignore_errors=True)
            os.replace(s.path, aside)


#: Settings a resume may find changed in ``config.toml``: the total (``--steps``) and the
#: schedule of evaluations, checkpoints, logs and stops, and the torch threads; none of them
#: changes the networks, the envs or what SAC learns from. Any other change is refused.
RESUMABLE_CHANGES = (
    "steps",
    "eval_every",
    "eval_episodes",
    "checkpoint_every",
    "log_every",
    "stop_tracking",
    "max_wall_s",
    "torch_threads",
)


def check_resume_config(cfg: TrainConfig, state: dict[str, Any], ckpt: Path, run_dir: Path) -> None:
    """A one-line ``ValueError`` naming the settings in which the run's ``config.toml``
    differs from the configuration its checkpoint was trained with (``state['config']``;
    for a checkpoint of an older version, without it, those its ``model.zip`` records:
    ``n_envs``, ``net_arch``, ``activation`` and the SAC numbers it holds)."""
    stored = state.get("config")
    now = cfg.to_dict()
    if isinstance(stored, dict):
        try:
            then = config_from(**stored).to_dict()
        except ValueError:
            return
    else:
        then = _model_settings(ckpt / "model.zip")
    diff = [
        f"{k} ({then[k]!r} -> {now[k]!r})".replace("'", "")
        for k in now
        if k in then and k not in RESUMABLE_CHANGES and now[k] != then[k]
    ]
    if diff:
        raise ValueError(
            f"--resume {str(run_dir)!r}: config.toml differs from the "
            f"configuration checkpoint {ckpt.name} was trained with, in "
            f"{', '.join(diff)}: put those settings back to resume, or start "
            f"a new run (--config {run_dir / 'config.toml'})"
        )


def _model_settings(path: Path) -> dict[str, Any]:
    """The settings a model zip records (SB3's class parameters), by setting name; {} if
    it cannot be read (:func:`restore` then reports it)."""
    from fdm_explorer.learning.finetune import networks
    from fdm_explorer.policies.agents import read_model_data

    try:
        data = read_model_data(path)
    except ValueError:
        return {}
    arch, act = networks(data.get("policy_kwargs") or {})
    out: dict[str, Any] = {"net_arch": list(arch), "activation": act}
    for k in (
        "n_envs",
        "gamma",
        "tau",
        "batch_size",
        "buffer_size",
        "learning_starts",
        "gradient_steps",
    ):
        if isinstance(data.get(k), (int, float)):
            out[k] = data[k]
    return out


def _torch_default_threads() -> int:
    """torch's own default: one thread per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _set_threads(cfg: TrainConfig) -> None:
    import torch

    torch.set_num_threads(cfg.torch_threads or _torch_default_threads())


def _run(
    cfg: TrainConfig,
    run_dir: Path,
    model: Any,
    env: Any,
    state: dict[str, Any] | None,
    progress: bool,
) -> dict[str, Any]:
    """``model.learn`` to ``cfg.total_steps`` with the run's callbacks (the last evaluation,
    final model and checkpoint at its end), then the result into run.json."""
    from fdm_explorer.learning.callbacks import RunCallbacks

    callbacks = RunCallbacks(cfg, run_dir, state=state, progress=progress)
    remaining = cfg.total_steps - int(model.num_timesteps)
    if cfg.collection == "overlapped":  # the deferred updates run while the workers step
        env.between_steps = model.run_pending
    try:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            log_interval=None,
            reset_num_timesteps=state is None,
            progress_bar=False,
        )
        record_result(run_dir, callbacks.summary())
    finally:
        callbacks.close()
        model.logger.close()
        env.close()
    return callbacks.summary()
