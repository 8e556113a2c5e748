"""The RL Zoo against ``fdm-explorer train``, in one run: the same SAC settings
(``fdm_explorer/learning/hyperparams/zoo-sac.yml``, the project's), the same step budget
and seed, one torch thread each; then both final models flown by ``fdm-explorer evaluate``
on the same held-out episodes.

Prints, for each: the training wall-clock and env-steps/s, and the evaluation's tracking
success, capture rate, MAR and episode return; and the Zoo's wall-clock as a ratio to
``fdm-explorer train``'s. The Zoo steps ``n_envs`` copies of the env (DummyVecEnv); the
project's trainer steps one batched vector env.

Usage: ``python scripts/benchmarks/bench_zoo.py [--steps 30000] [--episodes 200] [--keep DIR]``
(``--steps 400000``: the shipped level-3 agent's budget, the paper's level).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "fdm_explorer" / "learning" / "hyperparams" / "zoo-sac.yml"
ENV_ID = "fdm_explorer/Explorer-v0"


def timed(argv: list[str], cwd: Path) -> float:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
    }
    t0 = time.perf_counter()
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(
            f"{' '.join(argv[:4])} ... failed ({out.returncode}): "
            f"{out.stderr.strip().splitlines()[-1:]}"
        )
    return wall


def evaluate(model: Path, episodes: int, cwd: Path) -> dict:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "evaluate",
            "--model",
            str(model),
            "--episodes",
            str(episodes),
            "--seed",
            "1",
            "--json",
        ],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    if out.returncode != 0:
        raise SystemExit(f"evaluate {model} failed: {out.stderr.strip()}")
    return json.loads(out.stdout)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--keep", default=None, help="keep the runs in this folder")
    args = p.parse_args()
    work = Path(args.keep or tempfile.mkdtemp(prefix="bench-zoo-"))
    work.mkdir(parents=True, exist_ok=True)
    ours = timed(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--level",
            "3",
            "--steps",
            str(args.steps),
            "--seed",
            "0",
            "--eval-every",
            "0",
            "--checkpoint-every",
            "0",
            "--run-dir",
            "ours",
            "--no-progress",
        ],
        work,
    )
    zoo = timed(
        [
            sys.executable,
            "-m",
            "rl_zoo3.train",
            "--algo",
            "sac",
            "--env",
            ENV_ID,
            "--gym-packages",
            "fdm_explorer",
            "--conf-file",
            str(CONF),
            "--num-threads",
            "1",
            "-n",
            str(args.steps),
            "--seed",
            "0",
            "--eval-freq",
            "-1",
            "-f",
            "zoo",
        ],
        work,
    )
    zoo_model = next((work / "zoo" / "sac").rglob("*Explorer-v0.zip"))
    rows = [
        ("fdm-explorer train", ours, work / "ours" / "final_model.zip"),
        ("rl_zoo3.train", zoo, zoo_model),
    ]
    print(
        f"{args.steps:,} env steps each (level 3, seed 0, 1 torch thread), then "
        f"{args.episodes} held-out episodes (seed 1)"
    )
    for name, wall, model in rows:
        s = evaluate(model, args.episodes, work)
        print(
            f"{name}: {wall:.1f} s ({args.steps / wall:,.0f} env-steps/s, start-up "
            f"included); tracking success {s['tracking_success_rate']:.1%}, capture "
            f"{s['capture_rate']:.1%}, MAR {s['mar']:.3f}, episode return "
            f"{s['episode_return']:.1f}"
        )
    print(f"rl_zoo3.train / fdm-explorer train wall-clock: x{zoo / ours:.2f}")
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
