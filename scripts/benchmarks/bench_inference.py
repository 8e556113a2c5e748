"""A trained agent against a guidance law, as a user runs them: whole ``fdm-explorer
evaluate`` processes, alternately, on the same 1000 episodes, quiet and under load.

    python scripts/benchmarks/bench_inference.py [--rounds 3] [--episodes 1000] [--load 2]

Each round runs ``evaluate --model data/agents/sac-kinematic-level3.zip`` and ``evaluate
--policy pursuit`` (same level, target, seed and episodes) one after the other and prints
their wall times; then the same with ``--load`` busy processes spinning beside them (what a
shared machine looks like). The last lines give the median ratio model / pursuit for each
condition (aim: within 2x, quiet and loaded).
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "data" / "agents" / "sac-kinematic-level3.zip"


def spin() -> None:
    """A busy process (the load)."""
    while True:
        pass


def run(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "fdm_explorer.cli", "evaluate", *args],
        check=True,
        stdout=subprocess.DEVNULL,
        cwd=ROOT,
    )
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--load", type=int, default=2, help="busy processes of the loaded runs")
    a = ap.parse_args()
    common = ["--level", "3", "--target", "random", "--episodes", str(a.episodes), "--seed", "0"]
    arms = {"model": ["--model", str(MODEL), *common], "pursuit": ["--policy", "pursuit", *common]}
    print(
        f"# bench_inference: evaluate, {a.episodes} episodes, level 3, random target, "
        f"{a.rounds} rounds alternately; {multiprocessing.cpu_count()} cores"
    )
    ratios = {}
    for cond, load in (("quiet", 0), (f"loaded ({a.load} busy processes)", a.load)):
        procs = [multiprocessing.Process(target=spin, daemon=True) for _ in range(load)]
        for p in procs:
            p.start()
        try:
            times = {k: [] for k in arms}
            for r in range(a.rounds):
                for k, args in arms.items():
                    times[k].append(run(args))
                print(
                    f"{cond:34s} round {r}: model {times['model'][-1]:6.2f} s, "
                    f"pursuit {times['pursuit'][-1]:6.2f} s",
                    flush=True,
                )
        finally:
            for p in procs:
                p.terminate()
        med = {k: statistics.median(v) for k, v in times.items()}
        ratios[cond] = med["model"] / med["pursuit"]
        print(
            f"{cond:34s} median: model {med['model']:.2f} s, pursuit {med['pursuit']:.2f} s,"
            f" ratio {ratios[cond]:.2f}x (aim <= 2x)"
        )


if __name__ == "__main__":
    main()
