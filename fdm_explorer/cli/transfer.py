"""``fdm-explorer transfer``: the transfer study at level 3 (SAC trained on the paper's
kinematic model, on the F-16's kinematic twin, on JSBSim, and the twin's agent fine-tuned
on JSBSim, each flown on the twin and on JSBSim), in one Markdown report
(:mod:`fdm_explorer.experiments.transfer`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fdm_explorer.cli.common import check_output, experiment_config
from fdm_explorer.cli.options import add_command, command_line, int_in, progress_bars, say


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``transfer`` subcommand and its options."""
    p = add_command(
        subparsers,
        "transfer",
        "the transfer study at level 3, each scenario's "
        "own target: SAC trained on the paper's kinematic model, on the F-16's "
        "kinematic twin, on JSBSim, and the twin's agent fine-tuned on JSBSim, "
        "each flown on the twin and on JSBSim; one Markdown report",
    )
    transfer_flags(p)
    p.set_defaults(func=run, argv=None)
    return p


def transfer_flags(p: argparse.ArgumentParser) -> None:
    """The flags of ``transfer``: per arm its steps and a model to reuse, then the
    study's."""
    from fdm_explorer.experiments import reproduce as rep
    from fdm_explorer.experiments import transfer as tr

    arms = {a.key: a for a in tr.default_arms()}
    for key, arm in arms.items():
        p.add_argument(
            f"--steps-{key}",
            type=int_in(1, 10**9),
            default=None,
            metavar="STEPS",
            help=f"environment steps of arm {key}, {arm.label} (default: {arm.steps:,})",
        )
    for key in arms:
        p.add_argument(
            f"--model-{key}",
            default=None,
            metavar="PATH",
            help=f"reuse this SAC model .zip as arm {key}'s agent instead of "
            "training it (its cost from the run.json beside it)"
            + (
                f"; arm {[a.key for a in arms.values() if a.init_from == key][0]} fine-tunes it"
                if any(a.init_from == key for a in arms.values())
                else ""
            )
            + " (default: train)",
        )
    p.add_argument(
        "--episodes",
        type=int_in(1, rep.MAX_EPISODES),
        default=tr.DEFAULT_EPISODES,
        help="held-out test episodes per agent and back end (default: "
        "%(default)s; JSBSim flies ~1,400 agent steps/s)",
    )
    p.add_argument(
        "--test-seed",
        type=int_in(0, rep.MAX_TEST_SEED),
        default=0,
        help="seed of the test episodes (default: %(default)s)",
    )
    p.add_argument(
        "--workers",
        type=int_in(1, 4096),
        default=None,
        help="parallel JSBSim workers for training and evaluation, where the "
        "installed version has them (default: none)",
    )
    p.add_argument(
        "--baselines",
        action="store_true",
        help="also fly the guidance baselines on both back ends (default: off)",
    )
    p.add_argument(
        "--shipped",
        action="append",
        default=None,
        metavar="[LABEL=]PATH",
        help="also fly this trained agent (e.g. data/agents/sac-jsbsim-level3.zip) "
        "on both back ends, on --shipped-episodes episodes; repeatable "
        "(default: none)",
    )
    p.add_argument(
        "--shipped-episodes",
        type=int_in(1, rep.MAX_EPISODES),
        default=tr.DEFAULT_SHIPPED_EPISODES,
        metavar="N",
        help="test episodes of each --shipped agent (default: %(default)s)",
    )
    p.add_argument(
        "--paper-scenario",
        default="explorer",
        metavar="NAME_OR_TOML",
        help="scenario of arm a (default: %(default)s)",
    )
    p.add_argument(
        "--paper-aircraft",
        default="paper-ucav",
        metavar="NAME_OR_TOML",
        help="aircraft of arm a (default: %(default)s)",
    )
    p.add_argument(
        "--f16-scenario",
        default="explorer-f16",
        metavar="NAME_OR_TOML",
        help="scenario of arms b, c, d and the baselines (default: %(default)s)",
    )
    p.add_argument(
        "--twin-aircraft",
        default="f16-twin",
        metavar="NAME_OR_TOML",
        help="the F-16's kinematic twin: arm b's aircraft and the kinematic back "
        "end's (default: %(default)s)",
    )
    p.add_argument(
        "--jsbsim-aircraft",
        default="f16",
        metavar="NAME_OR_TOML",
        help="JSBSim aircraft of arms c, d and the JSBSim back end (default: %(default)s)",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="TOML_OR_NAME",
        help="hyper-parameter file for every arm, as train's (default: the "
        "project's settings); dynamics, aircraft, scenario, level, target and "
        "steps are the arm's",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="NAME=VALUE",
        help="override settings of every arm, as train's (after --config; default: none)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="train the arms as Ray tasks on this running cluster (auto, "
        "HOST:PORT, ray://HOST:PORT): a, b, c at once, d once b is done; "
        "--out-dir on a file system every node reaches; needs pip install "
        "fdm-explorer[sweep] (default: this machine, one arm after the other)",
    )
    p.add_argument(
        "--retries",
        type=int_in(0, 100),
        default=2,
        metavar="K",
        help="with --address: attempts after an arm's first failure, each "
        "resuming from its last checkpoint (default: %(default)s)",
    )
    p.add_argument(
        "--out-dir",
        default=None,
        metavar="DIR",
        help="folder of the runs and report.md: new, empty, or this study's "
        "(continued: finished arms and evaluations kept, an interrupted "
        "training resumed) (default: runs/transfer, numbered if taken)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="training progress bars on stderr (default: when stderr is a terminal)",
    )


def labelled(items: list[str]) -> dict[str, str]:
    """``LABEL=PATH`` or ``PATH`` (labelled by its file name) -> {label: path}."""
    out: dict[str, str] = {}
    for item in items:
        label, sep, path = item.partition("=")
        label, path = (
            (label, path) if sep and not label.endswith((".zip", "/")) else (Path(item).stem, item)
        )
        if label in out:
            raise ValueError(f"--shipped {item!r}: the label {label!r} is given twice")
        out[label] = path
    return out


def run(args: argparse.Namespace) -> int:
    """Check the study and the folder, train and fly every arm, print the rates."""
    from fdm_explorer.experiments import transfer as tr
    from fdm_explorer.experiments.on_ray import check_continue_dir
    from fdm_explorer.experiments.reproduce import fmt

    cfg = experiment_config(
        args,
        tr.PER_ARM_SETTINGS,
        "the study sets these per arm "
        "(--steps-<arm>, --model-<arm>, the scenario and aircraft options)",
    )
    keys = ("a", "b", "c", "d")
    steps = {k: getattr(args, f"steps_{k}") for k in keys if getattr(args, f"steps_{k}")}
    models = {k: getattr(args, f"model_{k}") for k in keys if getattr(args, f"model_{k}")}
    arms = tr.default_arms(
        steps,
        paper_scenario=args.paper_scenario,
        paper_aircraft=args.paper_aircraft,
        f16_scenario=args.f16_scenario,
        twin_aircraft=args.twin_aircraft,
        jsbsim_aircraft=args.jsbsim_aircraft,
    )
    backends = tr.default_backends(
        twin_aircraft=args.twin_aircraft, jsbsim_aircraft=args.jsbsim_aircraft
    )
    study = tr.make_study(
        cfg,
        arms=arms,
        backends=backends,
        models=models,
        episodes=args.episodes,
        test_seed=args.test_seed,
        workers=args.workers,
        baselines=args.baselines,
        baseline_scenario=args.f16_scenario,
        shipped=labelled(args.shipped or []),
        shipped_episodes=args.shipped_episodes,
    )
    if args.address is not None:
        from fdm_explorer.sweeps.execute import require

        require("ray")
    out = (
        check_continue_dir(args.out_dir, study.to_dict()) if args.out_dir else tr.default_out_dir()
    )
    check_output(str(out / "report.md"), "--out-dir")
    trained = [a for a in study.arms if a.key not in study.models]
    to_train = (
        f"{len(trained)} arm(s) to train ("
        + ", ".join(f"{a.key} {a.steps:,}" for a in trained)
        + " env steps)"
        if trained
        else "every arm's model given, none to train"
    )
    say(
        f"{to_train}, {len(study.arms)} agents x {len(study.backends)} back ends x "
        f"{study.episodes:,} test episodes; writing {out}",
        prefix="transfer",
    )
    progress = progress_bars(args)
    command = command_line(args)
    log = lambda line: say(line, prefix="transfer")  # noqa: E731
    agents = None
    if args.address is not None:  # the arms as Ray tasks on the cluster
        from functools import partial

        from fdm_explorer.experiments.transfer_ray import arm_agents

        agents = partial(arm_agents, address=args.address, retries=args.retries, log=log)
    res = tr.transfer(
        study,
        out,
        progress=progress and args.address is None,
        command=command,
        log=log,
        agents=agents,
    )
    for a in res["arms"]:
        print(
            f"arm {a['key']} ({a['label']}): "
            + ", ".join(
                f"{e['backend']} {fmt('rate', e['tracking_success_rate'])}"
                for e in a["evaluations"]
            )
            + " tracking success"
        )
    for a in res.get("shipped", []):
        print(
            f"{a['label']}: "
            + ", ".join(
                f"{e['backend']} {fmt('rate', e['tracking_success_rate'])}"
                for e in a["evaluations"]
            )
            + f" tracking success ({study.shipped_episodes:,} "
            "episodes)"
        )
    print(
        f"report: {out / 'report.md'} (results.json, transfer.png beside it; {res['wall_s']:.0f} s)"
    )
    return 0
