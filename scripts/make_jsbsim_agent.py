"""Ship the JSBSim agent ``data/agents/sac-jsbsim-level3.zip`` from a transfer study and
write its held-out evaluation beside every guidance baseline.

The transfer study (``fdm-explorer transfer --out-dir DIR ...``) trains the two arms that
learn on JSBSim: ``c`` (from scratch) and ``d`` (the F-16 twin's agent fine-tuned on
JSBSim). This script picks, of those, the one with the higher tracking success on its own
*validation* episodes (``arm-<k>/best_model.json``, written by training; never the test
episodes), copies its ``best_model.zip`` to ``data/agents/sac-jsbsim-level3.zip`` and
flies it and every baseline on ``--episodes`` held-out test episodes (seed ``--seed``) of
the ``explorer-f16`` scenario on JSBSim, all on the same initial states.
``data/agents/sac-jsbsim-level3.json`` holds the training summary and those evaluations
(with each policy's worst ``nz_max_abs``); ``data/agents/REPORT.md`` is rewritten with
every shipped agent's tables.

Usage: ``python scripts/make_jsbsim_agent.py --from runs/transfer [--episodes 1000]
[--workers 2]``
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

from fdm_explorer.evaluate import evaluate  # noqa: E402
from fdm_explorer.policies import BASELINES  # noqa: E402

SCENARIO = "explorer-f16"
JSBSIM_ARMS = ("c", "d")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="study", required=True,
                    help="output folder of `fdm-explorer transfer`")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="held-out test seed")
    ap.add_argument("--workers", type=int, default=None,
                    help="evaluation processes (default: all cores)")
    ap.add_argument("--out", default=str(ROOT / "data" / "agents"))
    args = ap.parse_args()
    study = Path(args.study)
    results = json.loads((study / "results.json").read_text())
    arms = {a["key"]: a for a in results["arms"] if a["key"] in JSBSIM_ARMS}
    if not arms:
        raise SystemExit(f"{study}/results.json has no JSBSim arm ({', '.join(JSBSIM_ARMS)})")
    validation = {}
    for key, arm in arms.items():
        best = Path(arm["model"]).with_name("best_model.json")
        validation[key] = json.loads(best.read_text()) if best.is_file() else {}
    pick = max(arms, key=lambda k: (validation[k].get("tracking_success_rate", -1.0),
                                    validation[k].get("capture_rate", -1.0),
                                    validation[k].get("mar", -1e9)))
    arm = arms[pick]
    out = Path(args.out)
    agent = out / "sac-jsbsim-level3.zip"
    shutil.copyfile(arm["model"], agent)
    command = shlex.join(["python", "scripts/make_jsbsim_agent.py", *sys.argv[1:]])
    t0 = time.perf_counter()
    rows = []
    for name in (*BASELINES, agent.stem):
        model = str(agent) if name == agent.stem else None
        s = evaluate(name, dynamics="jsbsim", level=3, target="random",
                     episodes=args.episodes, seed=args.seed, scenario=SCENARIO, model=model,
                     workers=args.workers)
        if model is not None:
            s["model"] = str(agent.relative_to(ROOT))
        rows.append(s)
        print(f"{name}: tracking success {s['tracking_success_rate']:.1%}, capture "
              f"{s['capture_rate']:.1%}, terminations {s['terminations']}, worst |nz| "
              f"{s['nz_max_abs']:.2f} g ({s['wall_s']:.0f} s)", flush=True)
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
        "evaluations": {"random": rows},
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
