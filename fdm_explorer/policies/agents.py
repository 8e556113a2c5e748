"""Trained agents: load a stable-baselines3 SAC model file, checked, and fly it as a policy.

:func:`load_agent` reads a ``SAC.save`` zip (what ``fdm-explorer train`` writes:
``best_model.zip``, ``final_model.zip``, ``checkpoints/step-<T>/model.zip``) on the CPU
and refuses, with one line naming the file and the problem, anything that is not one: a
missing path, a directory, an empty, truncated or damaged zip, a zip that is not an SB3
model, an SB3 model of another algorithm, and a SAC model whose spaces do not fit the
environment (observation ``Box`` of shape (12,), action ``Box(-1, 1, (3,))``).

:class:`AgentPolicy` flies the loaded model with the action contract of the baselines
(:class:`fdm_explorer.policies.baselines.Policy`): a batch of observations ``(n, 12)`` in one
forward pass of the actor, deterministic (the mean action squashed into [-1, 1]).

:func:`shipped_agent_path` finds the agents shipped in ``data/agents/``; :func:`agent_env_id`
names the registered id a model file flies on (its report's ``env_id``, else the one of its
observation layout), and :func:`check_env_fits` refuses, in one line naming that id, an
environment of another observation layout (``load_agent(path, env=...)`` and
``load_policy(path, env=...)`` do it when given the env or its id).
"""

from __future__ import annotations

import json
import pickle
import struct
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.sac.policies import SACPolicy

from fdm_explorer.config import DYNAMICS, LEVELS
from fdm_explorer.policies.model_files import (  # noqa: F401 (trained_task, TASK_KEYS: here too)
    TASK_KEYS,
    agents_dir,
    check_model_path,
    trained_task,
)
from fdm_explorer.sim.task import OBS_SIZES

#: Size of the action (lateral, tangential, normal fractions).
ACTION_SIZE = 3
#: Members every ``SAC.save`` zip holds: the class parameters (JSON) and the policy weights.
MODEL_MEMBERS = ("data", "policy.pth")
#: Where the shipped agents live (``sac-<dynamics>-level<L>.zip``).
#: Where the shipped agents are.
AGENTS_DIR = agents_dir()
#: Errors SB3's loader raises for a damaged file (torch's readers of a ``.pth`` member, the
#: zip reader, missing keys of the saved data); anything else is a bug and surfaces.
LOAD_ERRORS = (
    RuntimeError,
    ValueError,
    KeyError,
    EOFError,
    struct.error,
    pickle.UnpicklingError,
    zipfile.BadZipFile,
)


def _first_member(path: Path) -> str | None:
    """Name of the zip's first local file header (at offset 0), or None."""
    with path.open("rb") as f:
        head = f.read(30)
        if len(head) < 30 or head[:4] != b"PK\x03\x04":
            return None
        (name_len,) = struct.unpack("<H", head[26:28])
        return f.read(name_len).decode("utf-8", "replace")


def error_text(exc: BaseException, limit: int = 100) -> str:
    """``Type: message`` of an exception, on one line, at most ``limit`` characters of it."""
    kind = type(exc)
    label = kind.__name__ if kind.__module__ == "builtins" else f"{kind.__module__}.{kind.__name__}"
    text = " ".join(str(exc).split())
    return f"{label}: {text[:limit]}{'...' if len(text) > limit else ''}"


def _space_text(space: Any) -> str:
    if isinstance(space, spaces.Box):
        lo, hi = np.unique(space.low), np.unique(space.high)
        bounds = f"{lo[0]:g}, {hi[0]:g}, " if len(lo) == 1 and len(hi) == 1 else ""
        return f"Box({bounds}{space.shape}, {space.dtype})"
    return repr(space)


def read_model_data(path: Path) -> dict[str, Any]:
    """The checked ``data`` member of a model zip (SB3's class parameters, e.g.
    ``policy_kwargs``) without building the model: the file checks of :func:`load_agent`,
    each failure a one-line ``ValueError``."""
    name = str(path)
    check_model_path(path)
    try:
        size = path.stat().st_size
        is_zip = zipfile.is_zipfile(path)
        first = _first_member(path)
    except OSError as exc:
        raise ValueError(f"model file {name!r} cannot be read ({exc.strerror or exc})") from None
    if size == 0:
        raise ValueError(f"model file {name!r} is empty (0 bytes)")
    if not is_zip:
        what = (
            "a truncated or damaged zip (no central directory)"
            if first is not None
            else "not a zip file"
        )
        raise ValueError(
            f"model file {name!r} is {what}: a model is the .zip written by "
            "stable-baselines3's SAC.save"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            bad = archive.testzip()
            raw = archive.read("data") if "data" in names and bad is None else None
    except (zipfile.BadZipFile, EOFError, OSError, NotImplementedError) as exc:
        raise ValueError(f"model file {name!r} is a damaged zip ({exc})") from None
    if bad is not None:
        raise ValueError(
            f"model file {name!r} is a damaged zip (member {bad!r} fails its CRC check)"
        )
    missing = [m for m in MODEL_MEMBERS if m not in names]
    if missing:
        if first is not None and first not in names:
            raise ValueError(
                f"model file {name!r} is a truncated or damaged zip (its first "
                f"member {first!r} is not in its directory)"
            )
        raise ValueError(
            f"model file {name!r} is not a stable-baselines3 model (no "
            f"{' or '.join(repr(m) for m in missing)} member; it holds "
            f"{', '.join(names[:5]) or 'nothing'}{', ...' if len(names) > 5 else ''})"
        )
    assert raw is not None
    with warnings.catch_warnings():  # SB3 warns of objects it cannot unpickle: checked below
        warnings.simplefilter("ignore")
        try:
            text = raw.decode("utf-8")
            if not isinstance(json.loads(text), dict):
                raise ValueError("not a JSON object")
            data = json_to_data(text)
        except (ValueError, pickle.UnpicklingError, EOFError, ImportError) as exc:
            raise ValueError(
                f"model file {name!r} is damaged: its 'data' member is not "
                f"stable-baselines3's JSON ({error_text(exc)})"
            ) from None
    policy_class = data.get("policy_class")
    if not (isinstance(policy_class, type) and issubclass(policy_class, SACPolicy)):
        what = (
            f"{policy_class.__module__}.{policy_class.__name__}"
            if isinstance(policy_class, type)
            else "none that can be read"
        )
        raise ValueError(
            f"model file {name!r} is not a SAC model (its policy class is {what}; "
            "expected a stable_baselines3 SACPolicy)"
        )
    for key in ("observation_space", "action_space"):
        if not isinstance(data.get(key), spaces.Space):
            raise ValueError(f"model file {name!r} is damaged: its {key} cannot be read")
    return data


def _check_spaces(name: str, obs_space: spaces.Space, act_space: spaces.Space) -> None:
    """The model's spaces against the environment's contract. Only the observation's shape
    and dtype must match: its bounds depend on the target speed and the aircraft's v_max,
    and a model may fly another target model or aircraft than it was trained on."""
    want_act = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
    shapes = {(size,) for size in OBS_SIZES.values()}
    if not (
        isinstance(obs_space, spaces.Box)
        and obs_space.shape in shapes
        and obs_space.dtype == np.float32
    ):
        want = " or ".join(
            f"Box(({size},), float32) ({layout!r})" for layout, size in OBS_SIZES.items()
        )
        raise ValueError(
            f"model file {name!r} does not fit the environment: observation "
            f"space expected {want}, got {_space_text(obs_space)}"
        )
    if act_space != want_act:
        raise ValueError(
            f"model file {name!r} does not fit the environment: action space "
            f"expected {_space_text(want_act)}, got {_space_text(act_space)}"
        )


def agent_env_id(path: str | Path, obs_size: int | None = None) -> str:
    """The registered id the model file ``path`` flies on: the ``env_id`` its report
    (``<stem>.json`` beside it) names, else that of its observation layout on the back end
    it was trained on (:func:`~fdm_explorer.policies.model_files.trained_task`).
    ``obs_size``: the model's observation size, when known (else read from the file)."""
    from fdm_explorer.envs.ids import env_id_for

    report = Path(path).with_suffix(".json")
    try:
        named = json.loads(report.read_text()).get("env_id")
    except (OSError, ValueError, AttributeError):
        named = None
    if isinstance(named, str) and named:
        return named
    if obs_size is None:
        obs_size = int(read_model_data(Path(path))["observation_space"].shape[0])
    layout = next((k for k, v in OBS_SIZES.items() if v == obs_size), "paper")
    found = trained_task(path)
    return env_id_for((found[0] if found else {}).get("dynamics", "jsbsim"), layout)


def check_env_fits(name: str, obs_size: int, env_id: str, env: Any) -> None:
    """One-line ``ValueError`` when ``env`` (a Gymnasium env, or a registered id) gives
    another observation size than ``obs_size``, naming ``env_id``, the id to make."""
    if isinstance(env, str):
        from fdm_explorer.config import load_scenario
        from fdm_explorer.envs.ids import TASK_DEFAULTS

        if env not in TASK_DEFAULTS:
            raise ValueError(
                f"env {env!r} is not one of the registered ids ({', '.join(TASK_DEFAULTS)})"
            )
        have: int | None = OBS_SIZES[load_scenario(TASK_DEFAULTS[env][1]).task.observation]
        what = env
    else:
        space = env.observation_space
        spec = getattr(env, "spec", None)
        what = spec.id if spec is not None else type(env).__name__
        have = space.shape[-1] if isinstance(space, spaces.Box) and space.shape else None
    if have != obs_size:
        layout = next((k for k, v in OBS_SIZES.items() if v == obs_size), "?")
        raise ValueError(
            f"model file {name!r} takes {obs_size} observations ({layout!r}) but "
            f"{what} gives {have}: make its env with "
            f"gymnasium.make({env_id!r})"
        )


def load_agent(path: str | Path, env: Any = None) -> SAC:
    """Load a SAC model file (``SAC.save`` zip) on the CPU, checked.

    The model's observation space must be a float32 ``Box`` of shape (12,) or (19,) (the
    ``paper`` or ``aircraft`` observation of :mod:`fdm_explorer.sim.task`; its bounds
    may differ from the env's, e.g. for another target speed or aircraft) and its action
    space exactly ``Box(-1, 1, (3,), float32)``: the same for every scenario and back end.
    Every problem with the file is a one-line ``ValueError`` naming it. ``env`` (an env or
    a registered id): also refuse it, naming the id to make, if its observation does not
    fit the model's (:func:`check_env_fits`).
    """
    p = Path(path)
    data = read_model_data(p)
    _check_spaces(str(p), data["observation_space"], data["action_space"])
    if env is not None:
        size = int(data["observation_space"].shape[0])
        check_env_fits(str(p), size, agent_env_id(p, size), env)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SB3's notes on unpicklable schedules
            model = SAC.load(p, device="cpu")
    except LOAD_ERRORS as exc:
        raise ValueError(
            f"model file {str(p)!r} is damaged: stable-baselines3 cannot load "
            f"it ({error_text(exc)})"
        ) from None
    return model


class NoOptimizer:
    """What a policy that only acts needs of an optimiser: nothing. Given to SB3's policy
    as its ``optimizer_class``: torch's Adam costs seconds to build the first time in a
    process (it imports torch's compiler stack), an evaluation never steps it."""

    def __init__(self, params: Any, **kwargs: Any) -> None:
        self.param_groups: list[dict[str, Any]] = []


def load_policy(path: str | Path, name: str | None = None, env: Any = None) -> AgentPolicy:
    """A SAC model file as a policy, fast: only its policy network is built from the zip
    (no replay buffer, critic optimiser or SAC set-up, ~0.06 s against ~3.6 s for
    :func:`load_agent`), with the same checks and one-line errors as :func:`load_agent`.
    Its actions are bit-identical to those of the full model. ``name``: the policy's name
    (default: the file's stem); ``env``: as for :func:`load_agent`."""
    from stable_baselines3.common.save_util import load_from_zip_file

    p = Path(path)
    data = read_model_data(p)
    _check_spaces(str(p), data["observation_space"], data["action_space"])
    size = int(data["observation_space"].shape[0])
    env_id = agent_env_id(p, size)
    if env is not None:
        check_env_fits(str(p), size, env_id, env)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, params, _ = load_from_zip_file(p, device="cpu")
            kwargs = {**(data.get("policy_kwargs") or {}), "optimizer_class": NoOptimizer}
            policy = data["policy_class"](
                data["observation_space"], data["action_space"], lambda _: 0.0, **kwargs
            )
            policy.load_state_dict(params["policy"])
    except (*LOAD_ERRORS, TypeError) as exc:
        raise ValueError(
            f"model file {str(p)!r} is damaged: stable-baselines3 cannot load "
            f"it ({error_text(exc)})"
        ) from None
    return AgentPolicy(policy, name=name or p.stem, env_id=env_id)


#: Torch threads of a forward pass: one. A 1000-row pass of the 2 x 128 actor takes ~2 ms
#: on one thread and ~30 ms on two once the other core is busy (the threads wait on each
#: other); the actions are the same.
INFERENCE_THREADS = 1


class AgentPolicy:
    """A trained SAC agent as a :class:`~fdm_explorer.policies.baselines.Policy`:
    deterministic actions for a batch of observations in one forward pass. ``model`` is the
    SAC model (:func:`load_agent`, a training run's) or only its policy network
    (:func:`load_policy`)."""

    def __init__(self, model: Any, name: str = "sac", env_id: str | None = None) -> None:
        from fdm_explorer.envs.ids import env_id_for

        self.model = model
        self.name = name
        self.policy = model.policy if isinstance(model, SAC) else model
        #: observation size the model was trained on (12: ``paper``, 19: ``aircraft``)
        self.obs_size = int(self.policy.observation_space.shape[0])  # type: ignore[index]
        layout = next((k for k, v in OBS_SIZES.items() if v == self.obs_size), "paper")
        #: the registered id whose observation the model takes
        self.env_id = env_id or env_id_for("jsbsim", layout)
        self.policy.set_training_mode(False)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``(n, obs_size)`` observations -> ``(n, 3)`` float32 actions in [-1, 1] (a
        ``(obs_size,)`` observation gives a ``(3,)`` action)."""
        o = np.asarray(obs, dtype=np.float32)
        single = o.ndim == 1
        batch = o.reshape(1, -1) if single else o
        if batch.ndim != 2 or batch.shape[1] != self.obs_size:
            raise ValueError(
                f"observations must have shape (n, {self.obs_size}) or "
                f"({self.obs_size},), got {o.shape}: agent {self.name!r} flies "
                f"on gymnasium.make({self.env_id!r})"
            )
        threads = torch.get_num_threads()
        torch.set_num_threads(INFERENCE_THREADS)
        try:
            with torch.no_grad():
                a = self.policy.actor(torch.as_tensor(batch), deterministic=True)
        finally:
            torch.set_num_threads(threads)
        out = np.clip(a.numpy().astype(np.float32, copy=False), -1.0, 1.0)
        return out[0] if single else out

    def predict(
        self,
        obs: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """stable-baselines3 signature (always deterministic)."""
        return self.act(obs), None


def shipped_agent_path(dynamics: str = "kinematic", level: int = 3) -> Path:
    """Path of the shipped agent ``data/agents/sac-<dynamics>-level<level>.zip``; a
    one-line ``ValueError`` listing the shipped agents if it is not there."""
    if dynamics not in DYNAMICS:
        raise ValueError(f"unknown dynamics {dynamics!r} (available: {', '.join(DYNAMICS)})")
    if str(level) not in LEVELS:
        raise ValueError(f"level {level!r} is not one of {', '.join(LEVELS)}")
    path = AGENTS_DIR / f"sac-{dynamics}-level{level}.zip"
    if not path.is_file():
        have = sorted(p.name for p in AGENTS_DIR.glob("*.zip")) if AGENTS_DIR.is_dir() else []
        raise ValueError(
            f"no shipped agent {path.name} in {AGENTS_DIR} (shipped: {', '.join(have) or 'none'})"
        )
    return path


def set_torch_threads(n: int) -> int:
    """Let torch use ``n`` threads for a trained agent's forward passes (e.g. 1 in a worker
    process, one per core already); returns the number it used before."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    return before
