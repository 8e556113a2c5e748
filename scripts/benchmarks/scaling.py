"""The scaling figures of docs/sweeps.md, measured on this machine.

``overhead``: a sweep of 8 trivial trials (64 env steps each, no validation, 4 test
episodes) run by :func:`fdm_explorer.sweeps.execute.run_sweep` on a local Ray of 1 and of
2 CPUs, against the same 8 trials run one after the other in this one process
(:func:`fdm_explorer.sweeps.trial.run_trial`); the wall times include Ray's start and stop.
``paper``: the ``paper`` preset (``fdm_explorer/sweeps/presets/paper.toml``) with
``--steps N`` on a local Ray of 1 and 2 CPUs (each in a fresh folder). Prints one JSON
object and writes it to ``--json-out``.

Usage::

    python scripts/benchmarks/scaling.py overhead [--json-out FILE]
    python scripts/benchmarks/scaling.py paper --steps 10000 [--cpus 1 2] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import tomllib
from pathlib import Path

from fdm_explorer.sweeps.execute import run_sweep
from fdm_explorer.sweeps.grid import load_sweep, parse_sweep, specs
from fdm_explorer.sweeps.shipped import PRESETS
from fdm_explorer.sweeps.table import prepare_out
from fdm_explorer.sweeps.trial import run_trial

TRIVIAL = """\
name = "trivial"
[axes]
seed = [0, 1, 2, 3, 4, 5, 6, 7]
[train]
level = 1
n_envs = 4
net_arch = [16, 16]
learning_starts = 32
batch_size = 32
buffer_size = 1000
eval_every = 0
checkpoint_every = 0
log_every = 64
[budget]
steps = 64
[test]
episodes = 4
"""
PAPER = PRESETS / "paper.toml"


def timed_sweep(sweep, out: Path, cpus: int) -> float:
    prepare_out(out, sweep, {})
    t0 = time.perf_counter()
    tally = run_sweep(sweep, out, cpus=cpus, dashboard=False)
    wall = time.perf_counter() - t0
    assert tally.failed == 0 and tally.done == tally.total, tally
    return wall


def overhead(root: Path) -> dict:
    sweep = parse_sweep(tomllib.loads(TRIVIAL), text=TRIVIAL, name="trivial")
    out = {"trials": len(sweep.trials), "steps_per_trial": 64}
    one = root / "one-process"
    (one / "records").mkdir(parents=True)
    t0 = time.perf_counter()
    for spec in specs(sweep):
        run_trial(spec, str(one))
    out["one_process_s"] = round(time.perf_counter() - t0, 1)
    for cpus in (1, 2):
        out[f"ray_{cpus}cpu_s"] = round(timed_sweep(sweep, root / f"ray{cpus}", cpus), 1)
    return out


def paper(root: Path, steps: int, cpus_list: list[int]) -> dict:
    sweep = load_sweep(PAPER, steps=steps)
    out = {"trials": len(sweep.trials), "tasks": len(specs(sweep)), "steps_per_trial": steps}
    for cpus in cpus_list:
        d = root / f"paper{cpus}"
        prepare_out(d, sweep, {"steps": steps})
        t0 = time.perf_counter()
        tally = run_sweep(sweep, d, cpus=cpus, dashboard=False)
        out[f"ray_{cpus}cpu_s"] = round(time.perf_counter() - t0, 1)
        out[f"ray_{cpus}cpu_failed"] = tally.failed
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=("overhead", "paper"))
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--cpus", type=int, nargs="+", default=[1, 2])
    p.add_argument("--keep", default=None, help="folder to keep the sweeps in")
    p.add_argument("--json-out", default=None)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.keep or tmp)
        res = overhead(root) if a.what == "overhead" else paper(root, a.steps, a.cpus)
    res["machine_cpus"] = os.cpu_count()
    text = json.dumps(res, indent=1)
    print(text)
    if a.json_out:
        Path(a.json_out).write_text(text + "\n")


if __name__ == "__main__":
    main()
