"""Benchmark the JSBSim back end against a bare ``fdm.run()`` loop (and jsbgym, if present).

Prints, in one run:

1. ``JsbsimDynamics.step`` agent-steps/s at tau = 0.4 s (48 FDM steps at 120 Hz), the
   autopilot's inner loops closed, no gym env;
2. the cost of the same number of bare ``fdm.run()`` calls on a trimmed F-16;
3. their ratio (aim: <= 1.3x);
4. jsbgym's cost per FDM step, when a separate venv at ``/tmp/jsbgym-venv`` has it
   (run there as a subprocess; jsbgym is never a dependency of this project);
5. the full gym env (``Explorer-v0``, jsbsim, level 3) under a constant action:
   agent-steps/s and its ratio to the bare loop;
6. with ``--train-steps N`` (0: skipped): SAC training on JSBSim (``explorer-f16``, the
   project's settings, 32 envs, updates from step 1,000, no validation or checkpoints)
   for N env steps with ``--train-workers`` env processes: env-steps/s and its ratio to
   the bare loop's agent-step rate of one core measured in this run.

Usage::

    python scripts/bench_jsbsim.py [--agent-steps N] [--jsbgym-python PATH]
                                   [--train-steps N] [--train-workers W]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fdm_explorer.config import OriginConfig, load_aircraft
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

TAU_S = 0.4
START_HEIGHT_M = 3000.0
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


def bench_dynamics(agent_steps: int) -> tuple[float, float, int]:
    """Returns (seconds per agent step through JsbsimDynamics.step, seconds per bare
    fdm.run() x 48, FDM steps per agent step)."""
    profile = load_aircraft("f16")
    dyn = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    pos = np.array([[0.0, 0.0, START_HEIGHT_M]])
    vel = np.array([[START_SPEED_MPS, 0.0, 0.0]])
    rng = np.random.default_rng(0)
    # a gently varying command, as a learner would give (level turns both ways)
    cmds = np.zeros((agent_steps, 1, 3))
    cmds[:, 0, :2] = rng.uniform(-5.0, 5.0, size=(agent_steps, 2))
    dyn.reset(pos, vel)
    dyn.step(np.zeros((1, 3)))  # warm up
    t0 = time.perf_counter()
    for k in range(agent_steps):
        dyn.step(cmds[k])
    t_dyn = (time.perf_counter() - t0) / agent_steps

    steps = dyn.steps_per_agent_step
    dyn.reset(pos, vel)
    fdm = dyn._fdm(0)
    run = fdm.run
    t0 = time.perf_counter()
    for _ in range(agent_steps):
        for _ in range(steps):
            run()
    t_bare = (time.perf_counter() - t0) / agent_steps
    return t_dyn, t_bare, steps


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
            capture_output=True, text=True, cwd=tmp, timeout=300,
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


def bench_env(agent_steps: int) -> float | None:
    """Seconds per ``env.step()`` of ``fdm_explorer/Explorer-v0`` (jsbsim, level 3) under a
    constant action, resetting when an episode ends (reset time excluded)."""
    import gymnasium as gym

    import fdm_explorer  # noqa: F401  (registers the env)

    env = gym.make("fdm_explorer/Explorer-v0", dynamics="jsbsim", level=3)
    try:
        action = np.array([0.2, 0.0, 0.3], dtype=np.float32)  # a gentle climbing right turn
        env.reset(seed=0)
        env.step(action)  # warm up
        total = 0.0
        for _ in range(agent_steps):
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            total += time.perf_counter() - t0
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return total / agent_steps


def bench_training(steps: int, workers: int) -> float:
    """Env-steps/s of a SAC training run of ``steps`` env steps on JSBSim (``explorer-f16``,
    level 3, the project's settings) with ``workers`` env processes: training wall-clock
    only (no validation, no checkpoint but the last)."""
    from fdm_explorer.learning.train import config_from, train

    cfg = config_from(dynamics="jsbsim", aircraft="f16", scenario="explorer-f16", level=3,
                      steps=steps, learning_starts=1000, eval_every=0, checkpoint_every=0,
                      log_every=steps, workers=workers)
    with tempfile.TemporaryDirectory() as tmp:
        result = train(cfg, Path(tmp) / "run")
    return result["timesteps"] / result["train_wall_s"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent-steps", type=int, default=500)
    parser.add_argument("--jsbgym-python", default=JSBGYM_PYTHON)
    parser.add_argument("--train-steps", type=int, default=0,
                        help="also time SAC training on JSBSim for this many env steps")
    parser.add_argument("--train-workers", type=int, default=1,
                        help="env processes of that training (default: 1, in-process)")
    parser.add_argument("--install-jsbgym", action="store_true",
                        help="pip install jsbgym into the --jsbgym-python venv if missing")
    args = parser.parse_args(argv)
    if args.install_jsbgym and not os.path.exists(args.jsbgym_python):
        install_jsbgym(args.jsbgym_python)
    t_dyn, t_bare, steps = bench_dynamics(args.agent_steps)
    print(f"JsbsimDynamics.step  tau={TAU_S} s ({steps} FDM steps): "
          f"{1.0 / t_dyn:8.1f} agent-steps/s"
          f"  ({t_dyn * 1e3:.3f} ms/agent-step, {t_dyn / steps * 1e6:.1f} us/FDM step)")
    print(f"bare fdm.run() x {steps}:{'':17s}{1.0 / t_bare:8.1f} agent-steps/s"
          f"  ({t_bare * 1e3:.3f} ms/agent-step, {t_bare / steps * 1e6:.1f} us/FDM step)")
    print(f"ratio dynamics / bare loop: {t_dyn / t_bare:.2f}x (aim <= 1.3x)")
    jsbgym = bench_jsbgym(args.jsbgym_python, args.agent_steps * steps)
    if jsbgym is None:
        print(f"jsbgym: not available (no {args.jsbgym_python}; --install-jsbgym makes it)")
    else:
        t_sim, t_genv = jsbgym
        print(f"jsbgym Simulation.run(): {t_sim * 1e6:.1f} us/FDM step "
              f"({t_sim / (t_bare / steps):.2f}x our bare loop)")
        if t_genv is not None:
            print(f"jsbgym env step (F-16 heading task): {t_genv * 1e6:.1f} us/FDM step "
                  f"({t_genv / (t_bare / steps):.2f}x our bare loop; ours: "
                  f"{t_dyn / steps * 1e6:.1f} us/FDM step through JsbsimDynamics)")
    t_env = bench_env(args.agent_steps)
    if t_env is None:
        print("gym env: not benchmarked yet (bench_env hook)")
    else:
        print(f"gym env step (jsbsim, level 3): {1.0 / t_env:8.1f} agent-steps/s "
              f"({t_env * 1e3:.3f} ms/agent-step; {t_env / t_bare:.2f}x the bare loop, "
              f"{t_env / t_dyn:.2f}x the dynamics)")
    if args.train_steps:
        rate = bench_training(args.train_steps, args.train_workers)
        print(f"SAC training on JSBSim ({args.train_steps} env steps, {args.train_workers} env "
              f"worker(s)): {rate:8.1f} env-steps/s = {rate * t_bare:.2f}x the bare loop's "
              f"{1.0 / t_bare:.1f} agent-steps/s of one core (aim >= 0.6x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
