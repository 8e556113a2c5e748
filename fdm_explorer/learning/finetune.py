"""Fine-tuning: start a SAC run from a trained model (``TrainConfig.init_model``).

:func:`check_init_model` reads and checks the model file (the checks of
:func:`fdm_explorer.policies.agents.load_agent`: missing, damaged, not SB3, not SAC), then its fit
to the new environment and configuration: the observation and action shapes must be the
environment's, the networks (``net_arch``, ``activation``) the configuration's.
:func:`init_from` copies into a fresh model the actor, both critics, the target critics,
their Adam states and the entropy coefficient (``log_ent_coef`` and its optimiser when
both use ``ent_coef = "auto"``; a fixed ``ent_coef`` of the configuration is kept). The
learning rate is the configuration's (SB3 sets it on every update) and the replay buffer
starts empty.

:class:`~fdm_explorer.learning.sb3_internals.PolicyWarmupSAC` is SAC whose warm-up (the
first ``learning_starts`` steps, before any gradient update) collects with the policy's own
stochastic actions instead of SB3's uniform random actions, which would fill the buffer with
transitions a pretrained policy never takes.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, cast

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.save_util import load_from_zip_file

from fdm_explorer.learning.checkpoint import file_sha256  # noqa: F401 (its home before)
from fdm_explorer.policies.agents import LOAD_ERRORS, error_text, read_model_data

#: Activation names of :data:`fdm_explorer.learning.settings.ACTIVATIONS` by torch class name.
_ACTIVATION_NAMES = {"ReLU": "relu", "Tanh": "tanh", "ELU": "elu", "LeakyReLU": "leaky_relu"}


def _shape(space: Any) -> str:
    return str(tuple(getattr(space, "shape", None) or ()))


def networks(policy_kwargs: dict[str, Any]) -> tuple[list[int] | Any, str | None]:
    """The ``net_arch`` (a list) and the activation name (:data:`ACTIVATIONS
    <fdm_explorer.learning.settings.ACTIVATIONS>`) of a saved SAC model's ``policy_kwargs``
    (SB3's defaults where it names none)."""
    arch = policy_kwargs.get("net_arch", [256, 256])  # SB3's SAC MlpPolicy default
    act = policy_kwargs.get("activation_fn", torch.nn.ReLU)
    name = _ACTIVATION_NAMES.get(getattr(act, "__name__", ""), getattr(act, "__name__", None))
    return (list(arch) if isinstance(arch, (list, tuple)) else arch), name


def check_init_model(
    path: str | Path, env: Any, net_arch: tuple[int, ...], activation: str
) -> dict[str, Any]:
    """The checked class parameters of the model file ``path`` for fine-tuning on ``env``
    with networks ``net_arch`` / ``activation``; one-line ``ValueError`` otherwise."""
    name = str(path)
    data = read_model_data(Path(path))
    obs, act = data["observation_space"], data["action_space"]
    if obs.shape != env.observation_space.shape or act.shape != env.action_space.shape:
        raise ValueError(
            f"init model {name!r} does not fit the environment: its observation "
            f"/ action shapes are {_shape(obs)} / {_shape(act)}, the "
            f"environment's {_shape(env.observation_space)} / "
            f"{_shape(env.action_space)}"
        )
    arch, act_name = networks(data.get("policy_kwargs") or {})
    if arch != list(net_arch) or act_name != activation:
        raise ValueError(
            f"init model {name!r} has networks net_arch {arch}, activation "
            f"{act_name}, the configuration net_arch {list(net_arch)}, activation "
            f"{activation}: set net_arch / activation to the model's"
        )
    return data


def init_from(model: SAC, path: str | Path) -> None:
    """Copy the networks, their optimiser states and the entropy coefficient of the model
    file ``path`` (checked by :func:`check_init_model`) into ``model``."""
    name = str(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, loaded, variables = load_from_zip_file(path, device="cpu", load_data=False)
        params = cast(dict[str, Any], loaded)  # state dicts (SB3 types them as tensors)
        model.policy.load_state_dict(params["policy"])
        model.actor.optimizer.load_state_dict(params["actor.optimizer"])
        model.critic.optimizer.load_state_dict(params["critic.optimizer"])
    except LOAD_ERRORS as exc:
        raise ValueError(
            f"init model {name!r} cannot be loaded into the new model ({error_text(exc)})"
        ) from None
    variables = variables or {}
    if model.ent_coef_optimizer is None:  # a fixed ent_coef: the configuration's
        return
    assert model.log_ent_coef is not None  # SB3 makes it with ent_coef_optimizer
    with torch.no_grad():
        if "log_ent_coef" in variables:
            model.log_ent_coef.copy_(variables["log_ent_coef"].reshape(model.log_ent_coef.shape))
            if "ent_coef_optimizer" in params:
                model.ent_coef_optimizer.load_state_dict(params["ent_coef_optimizer"])
        elif "ent_coef_tensor" in variables:  # trained with a fixed coefficient: start there
            model.log_ent_coef.fill_(float(torch.log(variables["ent_coef_tensor"]).item()))
