"""The transfer study's trainings as Ray tasks (``fdm-explorer transfer --address ADDR``):
each arm to train is one task of one CPU (its JSBSim workers, ``--workers``, inside it),
arms a to c at once, and a fine-tuning arm (``d``: arm ``b``'s agent fine-tuned on
JSBSim) a dependent task, submitted once the arm it starts from is done
(:func:`fdm_explorer.sweeps.execute.ray_map`'s ``after``). A failed or killed training is
retried up to ``retries`` times, resuming from its last checkpoint
(:func:`fdm_explorer.sweeps.trial.train_or_resume`); ``OUT`` must be on a file system every
node reaches. The evaluations then run in the driver, as the local study's.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from fdm_explorer.experiments.transfer import Arm, Study, agent_path, arm_agent, reused_entry


def arm_task(study: Study, arm: Arm, out: str, init: str | None) -> tuple[str, dict[str, Any]]:
    """One arm's training (a Ray task): ``(agent path, results entry)``. ``init``: the
    given model of the arm it fine-tunes, else that arm's agent in ``out``."""
    from fdm_explorer.sweeps.trial import train_or_resume

    root = Path(out)
    paths = {}
    if arm.init_from is not None:
        paths[arm.init_from] = Path(init) if init else agent_path(root / f"arm-{arm.init_from}")
    path, entry = arm_agent(study, arm, root, paths, False, trainer=train_or_resume)
    return str(path), entry


def arm_agents(
    study: Study, out: Path, *, address: str, retries: int, log: Callable[[str], None] | None = None
) -> dict[str, tuple[Path, dict[str, Any]]]:
    """Every arm's agent and results entry, by arm key: the given models' here, the others
    trained as Ray tasks on the cluster at ``address``."""
    from fdm_explorer.sweeps.execute import ray_map

    agents: dict[str, tuple[Path, dict[str, Any]]] = {}
    tasks: list[tuple[Any, ...]] = []
    keys: list[str] = []
    after: list[int | None] = []
    for arm in study.arms:
        if arm.key in study.models:
            path = Path(study.models[arm.key])
            agents[arm.key] = (path, reused_entry(arm, path))
            continue
        given = study.models.get(arm.init_from) if arm.init_from else None
        after.append(keys.index(arm.init_from) if arm.init_from in keys else None)
        tasks.append((study, arm, str(out), given))
        keys.append(arm.key)

    def done(i: int, result: tuple[str, dict[str, Any]]) -> None:
        agents[keys[i]] = (Path(result[0]), result[1])
        if log is not None:
            log(f"arm {keys[i]} trained (Ray task); {result[0]}")

    if tasks:
        ray_map(
            arm_task,
            tasks,
            address=address,
            cpus=None,
            retries=retries,
            done=done,
            log=log,
            labels=[f"arm {k}" for k in keys],
            after=after,
        )
    return agents
