"""The transfer study (``fdm-explorer transfer``): does a policy trained on a kinematic
model fly JSBSim's F-16, and does fine-tuning on JSBSim pay?

Four SAC arms at level 3 (:func:`default_arms`): ``a`` trained on the paper's kinematic
model, ``b`` on the F-16's kinematic twin, ``c`` on JSBSim from scratch, ``d`` ``b``'s
agent fine-tuned on JSBSim. Each trains into ``OUT/arm-<key>/`` (or reuses a given model,
its cost and provenance read from its run, :func:`reused_entry`), then every agent (and
with ``baselines`` the guidance baselines) flies the same held-out episodes on each back
end of :func:`default_backends` in ``baseline_scenario``. ``OUT`` holds ``results.json``,
``report.md`` and ``transfer.png``, rewritten as arms finish, and continues when run again
(docs/cli.md, "reproduce and transfer on Ray"); the study is in docs/f16-task.md."""

from __future__ import annotations

import json
import shlex
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdm_explorer.experiments import on_ray
from fdm_explorer.experiments.provenance import model_cost, model_provenance
from fdm_explorer.experiments.transfer_report import cost_text, plot_transfer, report_markdown
from fdm_explorer.files import now_iso, numbered_out_dir, run_header, write_results
from fdm_explorer.learning.train import MAX_STEPS, TrainConfig, config_from
from fdm_explorer.protocol import (
    EvalSpec,
    check_episodes,
    check_eval_seed,
    check_int,
    check_test_seed,
    evaluate_spec,
)
from fdm_explorer.reports.summary import fmt, termination_share
from fdm_explorer.sweeps.trial import record_once

#: Level and target motion of the study (None: each scenario's own target).
LEVEL, TARGET = 3, None
#: Held-out test episodes per agent and back end (JSBSim flies ~1,400 agent steps/s on one
#: core: 200 episodes of 300 s at 0.4 s are ~45 s per agent).
DEFAULT_EPISODES = 200
#: Test episodes of a shipped agent's row (``--shipped``): its report's size.
DEFAULT_SHIPPED_EPISODES = 1000
#: Environment steps per arm.
DEFAULT_STEPS = {"a": 300_000, "b": 300_000, "c": 300_000, "d": 150_000}
#: The kind of a study folder's records of its finished evaluations (what continues it).
EVALUATIONS = "evaluation"
#: Training settings the study sets per arm: a base configuration may not fix them.
PER_ARM_SETTINGS = (
    "dynamics",
    "aircraft",
    "scenario",
    "level",
    "target",
    "steps",
    "init_model",
    "cycle_s",
)


@dataclass(frozen=True)
class Arm:
    """One way of training an agent: its back end, aircraft, scenario, budget [env
    steps] and (fine-tuning) the arm whose agent it starts from."""

    key: str
    label: str
    dynamics: str
    aircraft: str
    scenario: str
    steps: int
    init_from: str | None = None


@dataclass(frozen=True)
class Backend:
    """A back end every agent is evaluated on."""

    key: str
    label: str
    dynamics: str
    aircraft: str


def default_arms(
    steps: dict[str, int] | None = None,
    *,
    paper_scenario: str = "explorer",
    paper_aircraft: str = "paper-ucav",
    f16_scenario: str = "explorer-f16",
    twin_aircraft: str = "f16-twin",
    jsbsim_aircraft: str = "f16",
) -> tuple[Arm, ...]:
    """The four arms (``steps`` by arm key, default :data:`DEFAULT_STEPS`)."""
    s = {**DEFAULT_STEPS, **(steps or {})}
    return (
        Arm("a", "paper kinematic", "kinematic", paper_aircraft, paper_scenario, s["a"]),
        Arm("b", "F-16 twin", "kinematic", twin_aircraft, f16_scenario, s["b"]),
        Arm("c", "JSBSim from scratch", "jsbsim", jsbsim_aircraft, f16_scenario, s["c"]),
        Arm(
            "d",
            "twin, fine-tuned on JSBSim",
            "jsbsim",
            jsbsim_aircraft,
            f16_scenario,
            s["d"],
            init_from="b",
        ),
    )


def default_backends(
    *, twin_aircraft: str = "f16-twin", jsbsim_aircraft: str = "f16"
) -> tuple[Backend, ...]:
    """The twin (kinematic) and JSBSim back ends."""
    return (
        Backend("twin", "F-16 twin (kinematic)", "kinematic", twin_aircraft),
        Backend("jsbsim", "JSBSim F-16", "jsbsim", jsbsim_aircraft),
    )


@dataclass(frozen=True)
class Study:
    """What :func:`transfer` runs (built and checked by :func:`make_study`)."""

    base: TrainConfig
    arms: tuple[Arm, ...]
    backends: tuple[Backend, ...]
    models: dict[str, str] = field(default_factory=dict)
    episodes: int = DEFAULT_EPISODES
    test_seed: int = 0
    workers: int | None = None
    baselines: bool = False
    baseline_scenario: str = "explorer-f16"
    #: Shipped (or any other given) agents flown beside the arms, label -> model path, on
    #: ``shipped_episodes`` test episodes each (the same seed, so its first ``episodes``
    #: are the arms' episodes).
    shipped: dict[str, str] = field(default_factory=dict)
    shipped_episodes: int = DEFAULT_SHIPPED_EPISODES

    def config(self, arm: Arm, init_model: str | None = None) -> TrainConfig:
        """The training configuration of ``arm`` (fine-tuning from ``init_model``)."""
        cfg = self.base.replace(
            dynamics=arm.dynamics,
            aircraft=arm.aircraft,
            scenario=arm.scenario,
            level=LEVEL,
            target=TARGET,
            steps=arm.steps,
            init_model=init_model,
        )
        if self.workers is not None and "workers" in TrainConfig.__dataclass_fields__:
            cfg = cfg.replace(workers=self.workers)
        return cfg

    def to_dict(self) -> dict[str, Any]:
        default = TrainConfig().to_dict()
        base = self.base.to_dict()
        return {
            "level": LEVEL,
            "target": TARGET,
            "episodes": self.episodes,
            "test_seed": self.test_seed,
            "workers": self.workers,
            "baselines": self.baselines,
            "baseline_scenario": self.baseline_scenario,
            "arms": [a.__dict__ for a in self.arms],
            "backends": [b.__dict__ for b in self.backends],
            "models": self.models,
            "shipped": self.shipped,
            "shipped_episodes": self.shipped_episodes,
            "changed": {
                k: v for k, v in base.items() if k not in PER_ARM_SETTINGS and v != default[k]
            },
        }


def make_study(
    base: TrainConfig | None = None,
    *,
    arms: Sequence[Arm] | None = None,
    backends: Sequence[Backend] | None = None,
    models: dict[str, str] | None = None,
    episodes: int = DEFAULT_EPISODES,
    test_seed: int = 0,
    workers: int | None = None,
    baselines: bool = False,
    baseline_scenario: str | None = None,
    shipped: dict[str, str] | None = None,
    shipped_episodes: int = DEFAULT_SHIPPED_EPISODES,
) -> Study:
    """Check the study's settings (one-line ``ValueError`` for the first bad one): budgets,
    episodes, seeds, the given model files, and that every arm's training and every
    evaluation (arm scenario x back end) resolves."""
    from fdm_explorer.evaluation.runner import resolve
    from fdm_explorer.policies.agents import read_model_data

    base = base or config_from()
    arms = tuple(arms if arms is not None else default_arms())
    backends = tuple(backends if backends is not None else default_backends())
    models = {k: str(v) for k, v in (models or {}).items()}
    keys = [a.key for a in arms]
    if not arms or len(set(keys)) != len(keys):
        raise ValueError(f"arms {' '.join(keys) or '(none)'}: give one or more, each key once")
    for arm in arms:
        check_int(f"--steps-{arm.key}", arm.steps, 1, MAX_STEPS)
        if arm.init_from is not None and arm.init_from not in keys[: keys.index(arm.key)]:
            raise ValueError(
                f"arm {arm.key} fine-tunes arm {arm.init_from!r}, which is not an "
                f"arm before it ({', '.join(keys[: keys.index(arm.key)]) or 'none'})"
            )
    unknown = sorted(set(models) - set(keys))
    if unknown:
        raise ValueError(
            f"models for unknown arm(s) {', '.join(unknown)} (arms: {', '.join(keys)})"
        )
    check_episodes("--episodes", episodes)
    shipped = {str(k): str(v) for k, v in (shipped or {}).items()}
    if shipped:
        check_episodes("--shipped-episodes", shipped_episodes)
    for path in shipped.values():
        read_model_data(Path(path))  # the file checks of load_agent (one line each)
    check_test_seed("--test-seed", test_seed)
    if workers is not None:
        check_int("--workers", workers, 1, 4096, thousands=False)
    fixed = [k for k in PER_ARM_SETTINGS if getattr(base, k) != getattr(TrainConfig(), k)]
    if fixed:
        raise ValueError(
            f"training setting(s) {', '.join(fixed)}: the study sets them per arm "
            "(--steps-<arm>, the arm table, --model-<arm>); leave them unset"
        )
    check_eval_seed(base.eval_seed, test_seed)
    for key, path in models.items():
        data = read_model_data(Path(path))  # the file checks of load_agent (one line each)
        needed_by = [a.key for a in arms if a.init_from == key and a.key not in models]
        if needed_by:
            from fdm_explorer.learning.finetune import networks

            arch, act = networks(data.get("policy_kwargs") or {})
            if arch != list(base.net_arch) or act != base.activation:
                raise ValueError(
                    f"--model-{key} {path!r} has networks net_arch {arch}, "
                    f"activation {act}; arm {needed_by[0]} fine-tunes it with "
                    f"net_arch {list(base.net_arch)}, activation {base.activation}:"
                    " set net_arch / activation to the model's"
                )
    for arm in arms:
        if arm.key not in models:
            resolve(arm.dynamics, LEVEL, TARGET, None, arm.aircraft, arm.scenario, base.boundary)
        for b in backends:
            resolve(b.dynamics, LEVEL, TARGET, None, b.aircraft, arm.scenario, None)
    bl_scenario = baseline_scenario or next(
        (a.scenario for a in arms if a.dynamics == "jsbsim"), arms[0].scenario
    )
    if baselines:
        for b in backends:
            resolve(b.dynamics, LEVEL, TARGET, None, b.aircraft, bl_scenario, None)
    return Study(
        base=base,
        arms=arms,
        backends=backends,
        models=models,
        episodes=episodes,
        test_seed=test_seed,
        workers=workers,
        baselines=baselines,
        baseline_scenario=bl_scenario,
        shipped=shipped,
        shipped_episodes=shipped_episodes,
    )


def default_out_dir(root: Path = Path("runs")) -> Path:
    """``runs/transfer``, or ``runs/transfer-2``, ``-3``... when that one holds files."""
    return numbered_out_dir(root, "transfer")


def train_command(cfg: TrainConfig, run_dir: Path) -> list[str]:
    """The ``fdm-explorer train`` command line that trains ``cfg`` into ``run_dir`` (the
    values of ``--hyperparams`` as JSON, which TOML reads alike)."""
    default = TrainConfig().to_dict()
    argv = [
        "fdm-explorer",
        "train",
        "--dynamics",
        cfg.dynamics,
        "--aircraft",
        str(cfg.aircraft),
        "--scenario",
        cfg.scenario,
        "--level",
        str(cfg.level),
        *(["--target", str(cfg.target)] if cfg.target is not None else []),
        "--seed",
        str(cfg.seed),
        "--steps",
        str(cfg.steps),
        "--run-dir",
        str(run_dir),
    ]
    if cfg.init_model is not None:
        argv += ["--init-model", cfg.init_model]
    flagged = {"dynamics", "aircraft", "scenario", "level", "target", "seed", "steps", "init_model"}
    extra = [
        f"{k}={json.dumps(v, separators=(',', ':'))}"
        for k, v in cfg.to_dict().items()
        if k not in flagged and v is not None and v != default[k]
    ]
    return argv + (["--hyperparams", *extra] if extra else [])


# --------------------------------------------------------------------------- running


def agent_path(run_dir: Path) -> Path:
    best = run_dir / "best_model.zip"
    return best if best.is_file() else run_dir / "final_model.zip"


def reused_entry(arm: Arm, path: Path) -> dict[str, Any]:
    """The results entry of ``arm`` flying a given model: what the model's own run was
    trained on (:func:`model_provenance`; "unknown" without its run), not the arm's
    specification (kept as ``specified``), and the cost of that run."""
    prov = model_provenance(path)
    entry: dict[str, Any] = {
        **arm.__dict__,
        "evaluations": [],
        "trained": False,
        "run_dir": None,
        "train_command": None,
        "cost": model_cost(path),
        "specified": {
            k: getattr(arm, k) for k in ("dynamics", "aircraft", "scenario", "init_from")
        },
        "provenance": prov,
    }
    for key in ("dynamics", "aircraft", "scenario"):
        entry[key] = prov[key] if prov else "unknown"
    return entry


def _evaluate(
    study: Study,
    name: str,
    scenario: str,
    backend: Backend,
    path: Path | None = None,
    episodes: int | None = None,
) -> dict[str, Any]:
    """One evaluation on ``backend`` in the study's test scenario (``baseline_scenario``:
    the same map, initial states and rules for every agent and baseline); a trained agent
    sees the observation layout it was trained with (its model's observation size)."""
    from fdm_explorer.config import load_scenario
    from fdm_explorer.sim.task import OBS_SIZES

    test = load_scenario(scenario)
    if path is not None:
        from fdm_explorer.policies.agents import load_agent

        shape = load_agent(path).observation_space.shape
        assert shape is not None  # a Box
        size = int(shape[0])
        layout = next(k for k, v in OBS_SIZES.items() if v == size)
        test = test.replace(task={"observation": layout})
    s = evaluate_spec(
        EvalSpec(
            name,
            dynamics=backend.dynamics,
            level=LEVEL,
            target=TARGET,
            episodes=episodes or study.episodes,
            seed=study.test_seed,
            scenario=test,
            aircraft=backend.aircraft,
            model=None if path is None else str(path),
            workers=study.workers,
            keep_episodes=True,
        )
    )
    keys = (
        "scenario",
        "dynamics",
        "aircraft",
        "episodes",
        "seed",
        "capture_rate",
        "tracking_success_rate",
    )
    eps = s.pop("per_episode", None) or []  # (an evaluate that keeps none: no outcomes)
    return {
        "backend": backend.key,
        **{k: s[k] for k in keys},
        # each episode's outcome, for the paired comparisons of the report
        "outcomes": {
            "tracking_success": [int(e["tracking_success"]) for e in eps],
            "mean_reward": [e["mean_reward"] for e in eps],
        },
        "out_of_bounds": termination_share(s, "out_of_bounds"),
        "crashed": termination_share(s, "crashed"),
        "mean_distance_m": s["mean_distance_m"],
        "nz_max_abs": s["nz_max_abs"],
        "mar": s["mar"],
        "terminations": s["terminations"],
        "wall_s": s["wall_s"],
    }


def _sha256(path: Path) -> str:
    from fdm_explorer.learning.checkpoint import file_sha256

    return file_sha256(path)


def arm_agent(
    study: Study,
    arm: Arm,
    out: Path,
    paths: dict[str, Path],
    progress: bool,
    trainer: Callable[..., Any] | None = None,
) -> tuple[Path, dict[str, Any]]:
    """The agent of ``arm`` (its given model, else trained into ``OUT/arm-<key>/`` by
    ``trainer``, default :func:`~fdm_explorer.sweeps.trial.train_or_resume`: a completed
    training read back, an interrupted one resumed; from the agent of the arm it
    fine-tunes, in ``paths``) and its results entry so far."""
    from fdm_explorer.sweeps.trial import train_or_resume

    train = trainer or train_or_resume
    if arm.key in study.models:
        path = Path(study.models[arm.key])
        return path, reused_entry(arm, path)
    entry: dict[str, Any] = {**arm.__dict__, "evaluations": []}
    init = str(paths[arm.init_from].resolve()) if arm.init_from else None
    cfg = study.config(arm, init)
    run_dir = out / f"arm-{arm.key}"
    if init is not None:
        _check_same_start(run_dir, arm, Path(init))
    argv = train_command(cfg, run_dir)
    summary = train(cfg, run_dir, progress=progress, command=argv)
    entry.update(
        {
            "trained": True,
            "run_dir": run_dir.relative_to(out).as_posix(),
            "train_command": shlex.join(argv),
            "cost": {
                "timesteps": summary["timesteps"],
                "gradient_steps": summary["gradient_steps"],
                "train_s": summary["train_wall_s"] + summary["eval_wall_s"],
            },
        }
    )
    return agent_path(run_dir), entry


def _check_same_start(run_dir: Path, arm: Arm, init: Path) -> None:
    """A fine-tuning arm continued in its folder must start from the model it started
    from: one whose arm was trained again since is refused in one line."""
    try:
        started = json.loads((run_dir / "run.json").read_text()).get("init_model") or {}
    except (OSError, ValueError, AttributeError):
        return  # nothing trained yet (or no record): it starts from ``init`` now
    if isinstance(started, dict) and started.get("sha256") not in (None, _sha256(init)):
        raise ValueError(
            f"{run_dir}: arm {arm.key} was fine-tuned from another model of arm "
            f"{arm.init_from} (sha256 {started['sha256'][:12]}..., now "
            f"{_sha256(init)[:12]}...): remove {run_dir} to train it again "
            "from the new one"
        )


def transfer(
    study: Study,
    out_dir: str | Path,
    *,
    progress: bool = False,
    command: Sequence[str] | None = None,
    log: Callable[[str], None] | None = None,
    agents: Callable[[Study, Path], dict[str, tuple[Path, dict[str, Any]]]] | None = None,
) -> dict[str, Any]:
    """Run ``study`` into ``out_dir`` (new, empty, or this study's folder: continued);
    returns what ``results.json`` holds. ``log`` gets one line per trained arm and per
    evaluation. ``agents(study, out)``, when given, provides every arm's agent and results
    entry by arm key instead of training them here one after the other (e.g. as Ray tasks
    on a cluster: :func:`fdm_explorer.experiments.transfer_ray.arm_agents`); the
    evaluations follow here. On Ctrl-C ``log`` gets the command that continues."""
    out = on_ray.check_continue_dir(out_dir, study.to_dict())
    on_ray.start(out, study.to_dict())
    try:
        return _transfer(study, out, progress=progress, command=command, log=log, agents=agents)
    except KeyboardInterrupt:
        if log is not None:
            log(
                "interrupted; the finished arms and evaluations are kept, continue with: "
                f"{on_ray.continue_command(command or ['fdm-explorer', 'transfer'], out)}"
            )
        raise


def _transfer(
    study: Study,
    out: Path,
    *,
    progress: bool,
    command: Sequence[str] | None,
    log: Callable[[str], None] | None,
    agents: Callable[[Study, Path], dict[str, tuple[Path, dict[str, Any]]]] | None,
) -> dict[str, Any]:
    t0 = time.perf_counter()

    def flown(
        name: str, b: Backend, path: Path | None = None, episodes: int | None = None
    ) -> dict[str, Any]:
        """One evaluation, read back from its record if an earlier command on this folder
        flew it (the same policy, back end, test episodes and model file)."""
        key = {
            "policy": name,
            "backend": b.__dict__,
            "scenario": study.baseline_scenario,
            "episodes": episodes or study.episodes,
            "seed": study.test_seed,
            "model_sha256": None if path is None else _sha256(path),
        }
        return record_once(
            out,
            EVALUATIONS,
            key,
            lambda: _evaluate(study, name, study.baseline_scenario, b, path, episodes),
        )

    results: dict[str, Any] = {
        **run_header(command),
        "study": study.to_dict(),
        "complete": False,
        "arms": [],
        "baselines": [],
    }
    paths: dict[str, Path] = {}

    def save() -> None:
        results["wall_s"] = time.perf_counter() - t0
        results["finished"] = now_iso()
        write_outputs(results, out)

    given = agents(study, out) if agents is not None else None
    for arm in study.arms:
        path, entry = given[arm.key] if given else arm_agent(study, arm, out, paths, progress)
        paths[arm.key] = path
        entry["model"] = str(path)
        entry["model_sha256"] = _sha256(path)
        entry["cumulative_cost"] = _cumulative(results["arms"], entry)
        results["arms"].append(entry)
        if log is not None:
            log(f"arm {arm.key} ({arm.label}): " + cost_text(entry["cost"]) + f"; {path}")
        save()
    for entry in results["arms"]:
        for b in study.backends:
            e = flown("sac", b, Path(entry["model"]))
            entry["evaluations"].append(e)
            if log is not None:
                log(
                    f"arm {entry['key']} on {b.key}: tracking success "
                    f"{fmt('rate', e['tracking_success_rate'])}, capture "
                    f"{fmt('rate', e['capture_rate'])}"
                )
            save()
    if study.baselines:
        from fdm_explorer.policies.baselines import BASELINES

        for name in BASELINES:
            results["baselines"].append(
                {"policy": name, "evaluations": [flown(name, b) for b in study.backends]}
            )
            save()
    for label, model in study.shipped.items():
        path = Path(model)
        entry = {
            "label": label,
            "model": str(path),
            "model_sha256": _sha256(path),
            "cost": model_cost(path),
            "evaluations": [],
        }
        results.setdefault("shipped", []).append(entry)
        for b in study.backends:
            e = flown("sac", b, path, episodes=study.shipped_episodes)
            entry["evaluations"].append(e)
            if log is not None:
                log(
                    f"{label} on {b.key} ({e['episodes']:,} episodes): tracking success "
                    f"{fmt('rate', e['tracking_success_rate'])}"
                )
            save()
    results["complete"] = True
    results["figure"] = plot_transfer(results, out / "transfer.png").name
    save()
    return results


def _cumulative(done: list[dict[str, Any]], entry: dict[str, Any]) -> dict[str, Any] | None:
    """The arm's cost plus that of the arms it fine-tunes (None if any is unknown)."""
    cost, src = entry["cost"], entry["init_from"]
    if src is None or cost is None:
        return cost
    prev = next(e for e in done if e["key"] == src)["cumulative_cost"]
    if prev is None:
        return None
    return {
        "timesteps": cost["timesteps"] + prev["timesteps"],
        "gradient_steps": (
            None
            if None in (cost["gradient_steps"], prev["gradient_steps"])
            else cost["gradient_steps"] + prev["gradient_steps"]
        ),
        "train_s": cost["train_s"] + prev["train_s"],
    }


def write_outputs(results: dict[str, Any], out: Path) -> None:
    """``results.json`` and ``report.md`` into ``out`` (each replaced atomically), the
    paths under the working directory written relative to it
    (:func:`~fdm_explorer.portable.relative_paths`: shipped results name no machine's
    folders)."""
    from fdm_explorer.portable import relative_paths

    portable = relative_paths(results)
    write_results(portable, report_markdown(portable), out)
