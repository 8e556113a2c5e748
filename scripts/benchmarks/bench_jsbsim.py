"""Benchmark the JSBSim back end against a bare ``fdm.run()`` loop (and jsbgym, if present).

Prints, in one run (each in-process figure the median of ``--rounds`` rounds that
alternate bare loop, dynamics, gym env and resets, so a drift of the machine's speed hits
all alike; per-step times are CPU time of this process, ``time.process_time``, so waiting
for a shared core does not count; every ratio is the median of the rounds' ratios):

1. the bare FDM: ``fdm.run()`` x 48 (tau = 0.4 s at 120 Hz) on a trimmed F-16, agent-steps/s
   of one core;
2. ``JsbsimDynamics.step`` (the autopilot's inner loops closed, no gym env) and its ratio
   to the bare loop; with ``--python-loop`` also the same with the autopilot's Python
   loop instead of the compiled one (the "before" of the compiled loop, same run);
3. the full gym env (``Explorer-v0``, jsbsim, level 3) under a gentle constant action and
   under uniform random actions: agent-steps/s and ratios to the bare loop (aim: 1.10x);
4. a reset of one aircraft at random starts of the F-16 task's band (250 m/s, random
   heading and height): JSBSim's full trim against the fast path (cached cell trims and
   Newton steps, :mod:`fdm_explorer.dynamics.jsbsim_trim`; its cells filled in the
   warm-up), ms each and their ratio (aim: <= 2 ms);
5. jsbgym's cost per FDM step, when a separate venv at ``/tmp/jsbgym-venv`` has it
   (run there as a subprocess; jsbgym is never a dependency of this project);
6. with ``--train-steps N`` (0: skipped): SAC training on JSBSim (``explorer-f16``, the
   project's settings, 32 envs, updates from step 1,000, no validation or checkpoints)
   for N env steps with each of ``--train-workers`` (e.g. ``1,2``) env process counts,
   ``collection`` serial and overlapped: env-steps/s of training wall-clock, its ratio to
   the bare loop's single-core wall-clock agent-step rate measured in this run (aim >=
   0.9x overlapped) and overlapped / serial; beside it the same on this machine's cores
   were they free, from CPU times (the critical path: serial, env steps then updates;
   overlapped, the longer of the main process's updates and the busiest worker's env
   steps; and at most all the processes' CPU over the cores), against the bare loop's
   CPU rate: on a shared machine the wall clock measures the load as much. Each
   ``--train-config NAME`` (e.g. ``fast``) times the same again with that hyper-parameter
   file over the project's settings, each ``--train-hyperparams NAME=VALUE`` (e.g.
   ``sac_update=lean``) with that one setting changed.

The load average is printed beside the figures. ``FDM_EXPLORER_PYTHON_LOOP=1`` makes the
whole run (training workers included) fly the Python loop.

Usage::

    python scripts/benchmarks/bench_jsbsim.py [--agent-steps N] [--rounds R] [--python-loop]
                                   [--train-steps N] [--train-workers 1,2]
                                   [--train-config fast] [--train-hyperparams sac_update=lean]
                                   [--jsbgym-python PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import OriginConfig, build_scenario, load_aircraft
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

TAU_S = 0.4
START_HEIGHT_M = 3000.0
#: The cores this process may use (the "free cores" estimate of the training figures).
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
#: Resets per round (at starts drawn as explorer-f16 draws them: its spawn box, 250 m/s).
RESETS = 20
START_SPEED_MPS = 250.0
JSBGYM_PYTHON = "/tmp/jsbgym-venv/bin/python"
# Run inside the jsbgym venv: per-FDM-step cost of its Simulation.run() on its F-16.
JSBGYM_SNIPPET = r"""
import sys, time
import jsbgym.aircraft as ac
from jsbgym.simulation import Simulation
n = int(sys.argv[1])
sim = Simulation(sim_frequency_hz=120.0, aircraft=ac.f16, init_conditions=None,
                 allow_flightgear_output=False)
sim.start_engines()
sim.raise_landing_gear()
for _ in range(120):
    sim.run()
t0 = time.perf_counter()
for _ in range(n):
    sim.run()
print((time.perf_counter() - t0) / n)
# its gym environment (heading task, F-16, no FlightGear): seconds per FDM step
import numpy as np
from jsbgym.environment import NoFGJsbSimEnv
from jsbgym.tasks import HeadingControlTask
env = NoFGJsbSimEnv(aircraft=ac.f16, task_type=HeadingControlTask, agent_interaction_freq=5)
env.reset(seed=0)
action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
steps = max(1, n // env.sim_steps_per_agent_step)
t0 = time.perf_counter()
for _ in range(steps):
    out = env.step(action)
    if out[2] or (len(out) > 4 and out[3]):
        env.reset()
print((time.perf_counter() - t0) / (steps * env.sim_steps_per_agent_step))
"""


class Rounds:
    """The in-process benchmarks, one round at a time: the bare loop, the dynamics (the
    compiled loop and, if asked, the Python loop) and the gym env, each over
    ``agent_steps`` agent steps; seconds per agent step (CPU and wall) per round."""

    def __init__(self, agent_steps: int, python_loop: bool) -> None:
        import gymnasium as gym

        import fdm_explorer  # noqa: F401  (registers the env)

        self.n = agent_steps
        profile = load_aircraft("f16")
        self.dyn = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
        self.craft = self.dyn._aircraft[0]
        self.native = self.craft.native
        self.steps = self.dyn.steps_per_agent_step
        self.pos = np.array([[0.0, 0.0, START_HEIGHT_M]])
        self.vel = np.array([[START_SPEED_MPS, 0.0, 0.0]])
        rng = np.random.default_rng(0)
        # a gently varying command, as a learner would give (level turns both ways)
        self.cmds = np.zeros((agent_steps, 1, 3))
        self.cmds[:, 0, :2] = rng.uniform(-5.0, 5.0, size=(agent_steps, 2))
        self.kinds = (
            ["bare", "dynamics"]
            + (["dynamics-python"] if python_loop else [])
            + ["env", "env-random", "reset-full", "reset-fast"]
        )
        self.env = gym.make("fdm_explorer/Explorer-v0", dynamics="jsbsim", level=3)
        self.action = np.array([0.2, 0.0, 0.3], dtype=np.float32)  # a gentle climbing turn
        self.random_actions = rng.uniform(-1.0, 1.0, size=(agent_steps, 3)).astype(np.float32)
        self.seed = 0
        # resets: the F-16 task's starts (its spawn band, 250 m/s, any heading)
        self.fast = JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True)
        m = build_scenario("explorer-f16", level=3, dynamics="jsbsim").map
        xy = m.half_width_m - m.spawn_margin_m
        heading = rng.uniform(-np.pi, np.pi, size=RESETS)
        self.starts = [
            (np.array([[x, y, h]]), START_SPEED_MPS * np.array([[math.sin(a), math.cos(a), 0.0]]))
            for x, y, h, a in zip(
                rng.uniform(-xy, xy, RESETS),
                rng.uniform(-xy, xy, RESETS),
                rng.uniform(m.h_min_m + m.spawn_margin_m, m.h_max_m - m.spawn_margin_m, RESETS),
                heading,
                strict=True,
            )
        ]
        self.times: dict[str, list[tuple[float, float]]] = {k: [] for k in self.kinds}
        self._warm_up()

    def _warm_up(self) -> None:
        """One of each (numba's kernels load or compile on their first call; an episode's
        end builds its metrics the first time)."""
        self.dyn.reset(self.pos, self.vel)
        self.dyn.step(np.zeros((1, 3)))
        self.env.reset(seed=0)
        for _ in range(2000):
            _, _, terminated, truncated, _ = self.env.step(self.action)
            if terminated or truncated:
                break
        c0 = time.process_time()
        for pos, vel in self.starts:  # fills the fast path's cells
            self.fast.reset(pos, vel)
        self.fill_s = time.process_time() - c0
        self.cells = len(self.fast._trim_cache.cells)

    def round(self) -> None:
        for kind in self.kinds:
            self.times[kind].append(getattr(self, "_" + kind.replace("-", "_"))())

    def _bare(self) -> tuple[float, float]:
        self.dyn.reset(self.pos, self.vel)
        run = self.craft.fdm.run
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(self.n):
            for _ in range(self.steps):
                run()
        return (time.process_time() - c0) / self.n, (time.perf_counter() - w0) / self.n

    def _fly(self, native: bool) -> tuple[float, float]:
        self.craft.native = self.native if native else None
        try:
            self.dyn.reset(self.pos, self.vel)
            step = self.dyn.step
            c0, w0 = time.process_time(), time.perf_counter()
            for k in range(self.n):
                step(self.cmds[k])
            return (time.process_time() - c0) / self.n, (time.perf_counter() - w0) / self.n
        finally:
            self.craft.native = self.native

    def _dynamics(self) -> tuple[float, float]:
        return self._fly(True)

    def _dynamics_python(self) -> tuple[float, float]:
        return self._fly(False)

    def _env(self, random: bool = False) -> tuple[float, float]:
        """``env.step()`` under a constant action (or ``random`` ones), resetting when an
        episode ends (reset time excluded)."""
        cpu = wall = 0.0
        done = True
        for k in range(self.n):
            if done:
                self.seed += 1
                self.env.reset(seed=self.seed)
            action = self.random_actions[k] if random else self.action
            c0, w0 = time.process_time(), time.perf_counter()
            _, _, terminated, truncated, _ = self.env.step(action)
            cpu += time.process_time() - c0
            wall += time.perf_counter() - w0
            done = terminated or truncated
        return cpu / self.n, wall / self.n

    def _env_random(self) -> tuple[float, float]:
        return self._env(random=True)

    def _resets(self, dyn: JsbsimDynamics) -> tuple[float, float]:
        """Seconds per reset (CPU, wall) over the starts."""
        c0, w0 = time.process_time(), time.perf_counter()
        for pos, vel in self.starts:
            dyn.reset(pos, vel)
        return (
            (time.process_time() - c0) / len(self.starts),
            (time.perf_counter() - w0) / len(self.starts),
        )

    def _reset_full(self) -> tuple[float, float]:
        return self._resets(self.dyn)

    def _reset_fast(self) -> tuple[float, float]:
        return self._resets(self.fast)

    def median(self, kind: str, wall: bool = False) -> float:
        return float(np.median([t[1 if wall else 0] for t in self.times[kind]]))

    def ratio(self, kind: str) -> float:
        """Median over the rounds of (this kind's CPU time / the bare loop's)."""
        return float(
            np.median(
                [a[0] / b[0] for a, b in zip(self.times[kind], self.times["bare"], strict=True)]
            )
        )


def install_jsbgym(python: str) -> None:
    """Create the separate venv of ``python`` and ``pip install jsbgym`` into it."""
    venv = Path(python).parent.parent
    print(f"installing jsbgym into {venv} (a separate venv; never a project dependency)")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", "jsbgym"], check=True)


def bench_jsbgym(python: str, fdm_steps: int) -> tuple[float, float | None] | None:
    """Seconds per FDM step of jsbgym's Simulation.run() and of its gym env's step (None
    where that part failed), or None when jsbgym is not available."""
    if not os.path.exists(python):
        return None
    with tempfile.TemporaryDirectory() as tmp:  # jsbgym may write files: keep them out
        proc = subprocess.run(
            [python, "-c", JSBGYM_SNIPPET, str(fdm_steps)],
            capture_output=True,
            text=True,
            cwd=tmp,
            timeout=300,
        )
    lines = [ln for ln in proc.stdout.strip().splitlines() if ln.strip()]
    values = []
    for ln in lines[-2:]:
        try:
            values.append(float(ln))
        except ValueError:
            pass
    if not values:
        print(f"jsbgym run failed: {proc.stderr.strip().splitlines()[-1:]}")
        return None
    if proc.returncode != 0:
        print(f"jsbgym env step failed: {proc.stderr.strip().splitlines()[-1:]}")
    return values[0], (values[1] if len(values) > 1 and proc.returncode == 0 else None)


def bench_training(
    steps: int,
    workers: int,
    collection: str = "serial",
    base: Any = None,
) -> tuple[float, float, float, int, float, float]:
    """A SAC training run of ``steps`` env steps on JSBSim (``explorer-f16``, level 3, the
    project's settings, or the ``TrainConfig`` ``base``) with ``workers`` env processes
    and ``collection``: ``(env-steps/s of training wall-clock, main-process CPU seconds in
    the vector env's steps (waiting for the workers included), in SAC's updates, env steps
    taken)``. Wall-clock: training only (no validation, no checkpoint but the last). CPU:
    of this process (serial with one worker: it steps the envs itself); and, last, the
    busiest worker process's and all workers' CPU seconds in their env steps (0 when the
    envs are in this process)."""
    from stable_baselines3 import SAC

    from fdm_explorer.envs.parallel import ParallelVectorEnv
    from fdm_explorer.learning.sb3_internals import LeanUpdates
    from fdm_explorer.learning.train import config_from, train
    from fdm_explorer.learning.vec_env import SB3VecEnv

    cpu = {"env": 0.0, "update": 0.0}
    calls = [0]

    def timed(fn: Any, key: str) -> Any:
        def run(*args: Any, **kwargs: Any) -> Any:
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                cpu[key] += time.process_time() - c0
                calls[0] += key == "env"

        return run

    cfg = config_from(
        base,
        dynamics="jsbsim",
        aircraft="f16",
        scenario="explorer-f16",
        level=3,
        steps=steps,
        learning_starts=1000,
        eval_every=0,
        checkpoint_every=0,
        log_every=steps,
        workers=workers,
        collection=collection,
    )
    worker_cpu = [0.0, 0.0]  # the busiest worker's, all workers'
    close = ParallelVectorEnv.close

    def close_counted(self: Any, **kwargs: Any) -> None:
        if not self.closed:
            per_worker = self.step_cpu_s()
            worker_cpu[:] = [max(per_worker), sum(per_worker)]
        close(self, **kwargs)

    ParallelVectorEnv.close = close_counted  # type: ignore[method-assign]
    step_wait, update, lean = SB3VecEnv.step_wait, SAC.train, LeanUpdates.train
    SB3VecEnv.step_wait = timed(step_wait, "env")  # type: ignore[method-assign]
    SAC.train = timed(update, "update")  # type: ignore[method-assign] (overlapped: its super)
    LeanUpdates.train = timed(lean, "update")  # type: ignore[method-assign] (never calls SAC's)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            result = train(cfg, Path(tmp) / "run")
    finally:
        SB3VecEnv.step_wait, SAC.train = step_wait, update  # type: ignore[method-assign]
        LeanUpdates.train = lean  # type: ignore[method-assign]
        ParallelVectorEnv.close = close  # type: ignore[method-assign]
    return (
        result["timesteps"] / result["train_wall_s"],
        cpu["env"],
        cpu["update"],
        calls[0] * cfg.n_envs,
        *worker_cpu,
    )


def train_variants(configs: list[str], overrides: list[str]) -> list[tuple[str, Any]]:
    """The settings the training is timed with: the project's, then each hyper-parameter
    file of ``configs`` and each ``name=value`` of ``overrides`` over them, as (label,
    ``TrainConfig`` or None for the project's)."""
    from fdm_explorer.learning.settings import config_from, load_config, parse_override

    variants: list[tuple[str, Any]] = [("the project's settings", None)]
    variants += [(f"--config {name}", load_config(name)) for name in configs]
    for text in overrides:
        name, value = parse_override(text)
        variants.append((text, config_from(**{name: value})))
    return variants


def print_training(
    steps: int,
    workers: list[int],
    bare_wall: float,
    t_bare: float,
    variant: tuple[str, Any] = ("the project's settings", None),
) -> None:
    """The training figures of :func:`bench_training`, serial then overlapped for each
    worker count, with their ratios to the bare loop (wall-clock, one core)."""
    settings, base = variant
    for w in workers:
        rates, free = {}, {}
        for collection in ("serial", "overlapped"):
            rate, cpu_env, cpu_update, n, cpu_worker, cpu_workers = bench_training(
                steps, w, collection, base
            )
            rates[collection] = rate
            # on this machine's cores, free, from CPU times (what the load average hides in
            # the wall clock): the critical path (serial: the main process's env steps, in
            # it or by the busiest worker, then its updates; overlapped: the longer of the
            # two), and no faster than all processes' CPU spread over the cores
            main = cpu_env + cpu_update
            path = main + cpu_worker if collection == "serial" else max(main, cpu_worker)
            free[collection] = n / max(path, (main + cpu_workers) / CORES)
            aim = " (aim >= 0.9x)" if collection == "overlapped" else ""
            print(
                f"SAC training on JSBSim ({settings}), {w} env worker(s), {collection:10s} "
                f"({steps} env steps): {rate:7.1f} env-steps/s wall clock = "
                f"{rate * bare_wall:.2f}x the bare loop's {1.0 / bare_wall:.1f} "
                f"agent-steps/s of one core{aim}; {load()}"
            )
            line = (
                f"{'':4s}main process CPU per env step: {cpu_env / n * 1e3:.3f} ms in the "
                f"vector env's steps, {cpu_update / n * 1e3:.3f} ms in SAC's updates"
            )
            if cpu_worker:
                line += f"; busiest worker {cpu_worker / n * 1e3:.3f} ms in its env steps"
            print(line)
            print(
                f"{'':4s}on {CORES} free cores (from CPU times): {free[collection]:7.1f} "
                f"env-steps/s = {free[collection] * t_bare:.2f}x the bare loop's "
                f"{1.0 / t_bare:.1f} agent-steps per CPU-second"
            )
        print(
            f"{'':4s}overlapped / serial, {w} worker(s): wall clock "
            f"{rates['overlapped'] / rates['serial']:.2f}x, on {CORES} free cores "
            f"{free['overlapped'] / free['serial']:.2f}x"
        )


def load() -> str:
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent-steps", type=int, default=500)
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="alternating rounds of the in-process benchmarks (median)",
    )
    parser.add_argument(
        "--python-loop",
        action="store_true",
        help="also time the dynamics with the autopilot's Python loop",
    )
    parser.add_argument("--jsbgym-python", default=JSBGYM_PYTHON)
    parser.add_argument(
        "--train-steps",
        type=int,
        default=0,
        help="also time SAC training on JSBSim for this many env steps",
    )
    parser.add_argument(
        "--train-workers",
        default="1",
        help="env process counts of that training, comma-separated (default: 1, in-process)",
    )
    parser.add_argument(
        "--train-config",
        action="append",
        default=[],
        metavar="NAME",
        help="also time that training with this hyper-parameter file (fdm-explorer train "
        "--config NAME, e.g. fast) over the project's settings; repeatable",
    )
    parser.add_argument(
        "--train-hyperparams",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="also time that training with this one setting changed (e.g. sac_update=lean); "
        "repeatable, one variant each",
    )
    parser.add_argument(
        "--install-jsbgym",
        action="store_true",
        help="pip install jsbgym into the --jsbgym-python venv if missing",
    )
    args = parser.parse_args(argv)
    try:
        workers = [int(w) for w in args.train_workers.split(",")]
    except ValueError:
        parser.error(f"--train-workers {args.train_workers!r}: expected counts like 1,2")
    if args.agent_steps < 1 or args.rounds < 1 or min(workers) < 1:
        parser.error("--agent-steps, --rounds and --train-workers must be >= 1")
    try:
        variants = train_variants(args.train_config, args.train_hyperparams)
    except ValueError as exc:
        parser.error(str(exc))
    if args.install_jsbgym and not os.path.exists(args.jsbgym_python):
        install_jsbgym(args.jsbgym_python)
    from fdm_explorer.dynamics.jsbsim_native import native_available

    ok, why = native_available()
    print(f"autopilot loop: {'compiled' if ok else 'Python (' + why + ')'}; {load()}")
    bench = Rounds(args.agent_steps, args.python_loop)
    for _ in range(args.rounds):
        bench.round()
    steps = bench.steps
    t_bare = bench.median("bare")
    print(f"{args.rounds} rounds of {args.agent_steps} agent steps, CPU time, medians; {load()}")
    print(
        f"bare fdm.run() x {steps}:{'':17s}{1.0 / t_bare:8.1f} agent-steps/s"
        f"  ({t_bare * 1e3:.3f} ms/agent-step, {t_bare / steps * 1e6:.1f} us/FDM step)"
    )
    names = {
        "dynamics": f"JsbsimDynamics.step tau={TAU_S} s:",
        "dynamics-python": "... with the Python loop:",
        "env": "gym env step, gentle action:",
        "env-random": "gym env step, random actions:",
    }
    for kind in bench.kinds[1:]:
        if kind.startswith("reset"):
            continue
        t = bench.median(kind)
        aim = " (aim <= 1.10x)" if kind.startswith("env") else ""
        print(
            f"{names[kind]:37s}{1.0 / t:8.1f} agent-steps/s  ({t * 1e3:.3f} ms/agent-step; "
            f"{bench.ratio(kind):.2f}x the bare loop{aim})"
        )
    t_full, t_fast = bench.median("reset-full"), bench.median("reset-fast")
    ratio = float(
        np.median(
            [
                a[0] / b[0]
                for a, b in zip(bench.times["reset-fast"], bench.times["reset-full"], strict=True)
            ]
        )
    )
    cache = bench.fast._trim_cache
    print(
        f"reset, JSBSim's full trim:{'':11s}{t_full * 1e3:8.3f} ms  "
        f"({t_full / t_bare:.1f} bare agent steps)"
    )
    print(
        f"reset, fast path:{'':20s}{t_fast * 1e3:8.3f} ms  ({t_fast / t_bare:.1f} bare agent "
        f"steps; {ratio:.3f}x the full trim, aim <= 2 ms; {cache.fast} fast, {cache.full} "
        f"full; its {bench.cells} cells filled in {bench.fill_s:.2f} s of warm-up)"
    )
    bench.env.close()
    jsbgym = bench_jsbgym(args.jsbgym_python, args.agent_steps * steps)
    if jsbgym is None:
        print(f"jsbgym: not available (no {args.jsbgym_python}; --install-jsbgym makes it)")
    else:
        t_sim, t_genv = jsbgym
        print(
            f"jsbgym Simulation.run(): {t_sim * 1e6:.1f} us/FDM step "
            f"({t_sim / (t_bare / steps):.2f}x our bare loop)"
        )
        if t_genv is not None:
            print(
                f"jsbgym env step (F-16 heading task): {t_genv * 1e6:.1f} us/FDM step "
                f"({t_genv / (t_bare / steps):.2f}x our bare loop)"
            )
    if args.train_steps:
        for variant in variants:
            print_training(
                args.train_steps, workers, bench.median("bare", wall=True), t_bare, variant
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
