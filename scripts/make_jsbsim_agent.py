"""Ship the JSBSim agent ``data/agents/sac-jsbsim-level3.zip`` from a transfer study and
write its held-out evaluation beside every guidance baseline.

The transfer study (``fdm-explorer transfer --out-dir DIR ...``) has two arms that learn
on JSBSim: ``c`` (from scratch) and ``d`` (the F-16 twin's agent fine-tuned on JSBSim).
This script picks, of those, the one with the higher tracking success (then capture,
then MAR) on its own *validation* episodes (written by training: ``best_model.json`` for
a run's best model, the last periodic evaluation for its final model; never the test
episodes), copies that agent to ``data/agents/sac-jsbsim-level3.zip`` and
flies it and every baseline on ``--episodes`` held-out test episodes (seed ``--seed``) of
the ``explorer-f16`` scenario on JSBSim, all on the same initial states.
``data/agents/sac-jsbsim-level3.json`` holds the training summary and those evaluations
(with each policy's worst ``nz_max_abs``); ``data/agents/REPORT.md`` is rewritten with
every shipped agent's tables.

Usage: ``python scripts/make_jsbsim_agent.py --from runs/transfer [--episodes 1000]
[--workers 2]``. The baselines' evaluations are kept in ``--cache`` (a JSON file, reused
when its episodes, seed and scenario match): ``--baselines-only`` fills it first, e.g.
while the study is still training.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import shlex
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from make_agents import write_report  # noqa: E402

from fdm_explorer.agents import AgentPolicy, load_agent  # noqa: E402
from fdm_explorer.evaluate import evaluate, resolve, run_episodes  # noqa: E402
from fdm_explorer.policies import BASELINES  # noqa: E402

SCENARIO = "explorer-f16"
JSBSIM_ARMS = ("c", "d")
#: Test episodes whose metrics the report keeps one by one (the tests fly them again).
FIRST_EPISODES = 8
FIRST_KEYS = ("captured", "termination", "steps", "hold_ratio", "mean_distance_m",
              "final_distance_m", "nz_max_abs")


def _validation(model: Path) -> dict:
    """The validation record of a run's model: ``best_model.json`` for its best model,
    the last periodic evaluation (``evaluations.json``) for its final one; {} if none."""
    try:
        if model.name == "best_model.zip":
            return json.loads(model.with_name("best_model.json").read_text())
        history = json.loads(model.with_name("evaluations.json").read_text())["history"]
    except (OSError, ValueError, KeyError):
        return {}
    last = history[-1] if history else {}
    return {k: last[k] for k in ("timesteps", "tracking_success_rate", "capture_rate", "mar",
                                 "hold_ratio", "terminations") if k in last}


def _sha256(path: Path) -> str:
    from fdm_explorer.finetune import file_sha256

    return file_sha256(path)


def _evaluate(name: str, agent: Path | None, args: argparse.Namespace) -> dict:
    """One policy on the held-out JSBSim episodes, printed as it ends."""
    t0 = time.perf_counter()
    s = evaluate(name, dynamics="jsbsim", level=3, target="random", episodes=args.episodes,
                 seed=args.seed, scenario=SCENARIO,
                 model=None if agent is None else str(agent), workers=args.workers)
    s["wall_s"] = round(time.perf_counter() - t0, 1)
    print(f"{name}: tracking success {s['tracking_success_rate']:.1%}, capture "
          f"{s['capture_rate']:.1%}, terminations {s['terminations']}, worst |nz| "
          f"{s['nz_max_abs']:.2f} g ({s['wall_s']:.0f} s)", flush=True)
    return s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="study", required=True,
                    help="output folder of `fdm-explorer transfer`")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="held-out test seed")
    ap.add_argument("--workers", type=int, default=None,
                    help="evaluation processes (default: all cores)")
    ap.add_argument("--out", default=str(ROOT / "data" / "agents"))
    ap.add_argument("--cache", default=str(ROOT / "runs" / "jsbsim-baselines.json"),
                    help="the baselines' evaluations, reused when they match")
    ap.add_argument("--baselines-only", action="store_true",
                    help="evaluate the baselines into --cache and stop")
    ap.add_argument("--agent-only", metavar="MODEL", default=None,
                    help="evaluate this model (before it is picked and copied) into --cache "
                         "and stop")
    args = ap.parse_args()
    key = {"episodes": args.episodes, "seed": args.seed, "scenario": SCENARIO}
    cache = Path(args.cache)
    cached = json.loads(cache.read_text()) if cache.is_file() else {}
    if cached.get("key") != key:
        cached = {"key": key, "rows": {}}
    for name in BASELINES if not args.agent_only else ():
        if name not in cached["rows"]:
            cached["rows"][name] = _evaluate(name, None, args)
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps(cached, indent=1) + "\n")
    if args.baselines_only:
        return 0
    agent_cache = cache.with_suffix(".agent.json")  # (its own file: may run beside the above)
    agents = json.loads(agent_cache.read_text()) if agent_cache.is_file() else {}
    if agents.get("key") != key:
        agents = {"key": key, "rows": {}}
    if args.agent_only:  # the given agent's evaluation, keyed by its sha256
        agent = Path(args.agent_only)
        agents["rows"][_sha256(agent)] = _evaluate("sac-jsbsim-level3", agent, args)
        agent_cache.write_text(json.dumps(agents, indent=1) + "\n")
        return 0
    study = Path(args.study)
    results = json.loads((study / "results.json").read_text())
    arms = {a["key"]: a for a in results["arms"] if a["key"] in JSBSIM_ARMS}
    if not arms:
        raise SystemExit(f"{study}/results.json has no JSBSim arm ({', '.join(JSBSIM_ARMS)})")
    validation = {key: _validation(Path(arm["model"])) for key, arm in arms.items()}
    pick = max(arms, key=lambda k: (validation[k].get("tracking_success_rate", -1.0),
                                    validation[k].get("capture_rate", -1.0),
                                    validation[k].get("mar", -1e9)))
    arm = arms[pick]
    out = Path(args.out)
    agent = out / "sac-jsbsim-level3.zip"
    shutil.copyfile(arm["model"], agent)
    command = shlex.join(["python", "scripts/make_jsbsim_agent.py", *sys.argv[1:]])
    t0 = time.perf_counter()
    sac = agents["rows"].get(_sha256(agent))
    if sac is None:
        sac = _evaluate(agent.stem, agent, args)
    sac["model"] = str(agent.relative_to(ROOT))
    # the first test episodes one by one, for tests/test_shipped_agents.py to fly again
    sc, prof = resolve("jsbsim", level=3, target="random", scenario=SCENARIO)
    eps, _ = run_episodes(AgentPolicy(load_agent(agent)), sc, prof, "jsbsim", FIRST_EPISODES,
                          args.seed)
    first = [{k: e[k] for k in FIRST_KEYS} for e in eps]
    rows = [cached["rows"][name] for name in BASELINES] + [sac]
    report = {
        "agent": agent.name, "command": command,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "picked_arm": pick, "arm_label": arm["label"],
        "validation": validation, "study": str(study),
        "config": {"dynamics": "jsbsim", "level": 3, "scenario": SCENARIO,
                   "train_command": arm.get("train_command")},
        "best_model": validation[pick],
        "training": arm.get("cost", {}), "cumulative_training": arm.get("cumulative_cost"),
        "training_process_wall_s": (arm.get("cumulative_cost") or arm.get("cost") or {}
                                    ).get("train_s"),
        "test_episodes": args.episodes, "test_seed": args.seed,
        "evaluation_wall_s": round(time.perf_counter() - t0, 1),
        "evaluations": {"random": rows}, "first_episodes": first,
    }
    (out / "sac-jsbsim-level3.json").write_text(json.dumps(report, indent=1) + "\n")
    write_report(out)
    sac = rows[-1]
    print(f"shipped {agent} (arm {pick}: {arm['label']}): on {args.episodes} JSBSim test "
          f"episodes tracking success {sac['tracking_success_rate']:.1%}, capture "
          f"{sac['capture_rate']:.1%}, out of bounds "
          f"{sac['terminations'].get('out_of_bounds', 0) / args.episodes:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
