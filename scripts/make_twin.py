"""Measure the JSBSim F-16's envelope and write its kinematic twin ``aircraft/f16-twin.toml``.

The twin is a point-mass profile for the kinematic back end (``KinematicEnvelope``): the
F-16 profile's limits and speeds, plus what the F-16 flown by the project's autopilot
actually does, measured here on JSBSim (``aircraft/f16.toml``):

1. ``n_max_g``: the load factor a sustained full pull reaches at each speed (a level turn
   commanded at n_f; the mean of the measured peaks after the roll-in);
2. ``f_tan_max_mps2`` / ``f_tan_min_mps2``: the tangential specific force (thrust minus
   drag, i.e. dv/dt in level flight) with the full forward / full backward tangential
   command, at each speed and load factor, measured at the map's middle altitude;
3. ``response_lag_s``: the first-order lag on the acceleration that best matches JSBSim's
   velocity under random held commands (the mean velocity error over ``--sequences``
   10 s sequences, for each lag in ``--lags``).

Usage::

    python scripts/make_twin.py [--out aircraft/f16-twin.toml] [--altitude 4250]

The file it writes says the command and the figures it measured. Thrust and drag vary
with altitude (at 1 km the F-16 accelerates ~20 % harder than at 4 km, at 7.5 km ~25 %
less); the twin holds the middle altitude's values everywhere.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fdm_explorer.command import AccelerationCommand  # noqa: E402
from fdm_explorer.config import G_MPS2, load_aircraft, load_scenario  # noqa: E402
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics  # noqa: E402
from fdm_explorer.dynamics.kinematic import KinematicDynamics  # noqa: E402

TAU_S = 0.4
SPEEDS = tuple(float(v) for v in range(120, 401, 20))
LOADS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
SETTLE_STEPS = 4   # agent steps before measuring (roll-in, throttle and nz build-up)
MEASURE_STEPS = 6  # agent steps averaged


def _lateral(vel: np.ndarray) -> np.ndarray:
    """Unit horizontal vector to the right of each velocity (n, 3)."""
    lat = np.stack([vel[:, 1], -vel[:, 0], np.zeros(len(vel))], axis=1)
    return lat / np.linalg.norm(lat, axis=1, keepdims=True)


def measure_envelope(profile, origin, altitude_m: float) -> dict[str, list]:
    """n_max(v) and f_tan_max/min(v, n) from level turns at each (speed, load, sign)."""
    k = len(SPEEDS)
    f_max = np.zeros((k, len(LOADS)))
    f_min = np.zeros((k, len(LOADS)))
    n_reached = np.zeros((k, len(LOADS)))
    for sign, table in ((1.0, f_max), (-1.0, f_min)):
        for j, n in enumerate(LOADS):
            d = JsbsimDynamics(k, TAU_S, profile, origin)
            pos = np.tile([0.0, 0.0, altitude_m], (k, 1))
            vel = np.zeros((k, 3))
            vel[:, 1] = SPEEDS
            d.reset(pos, vel)
            dv, nz = [], []
            for step in range(SETTLE_STEPS + MEASURE_STEPS):
                v0 = d.vel_mps.copy()
                s0 = np.linalg.norm(v0, axis=1)
                u = v0 / s0[:, None]
                cmd = (_lateral(v0) * G_MPS2 * math.sqrt(n * n - 1.0)
                       + u * sign * profile.n_g * G_MPS2)
                d.step(cmd)
                if step >= SETTLE_STEPS:
                    dv.append((np.linalg.norm(d.vel_mps, axis=1) - s0) / TAU_S)
                    nz.append(d.nz.copy())
            table[:, j] = np.mean(dv, axis=0)
            n_reached[:, j] = np.mean(nz, axis=0)
    # the load factor reached under the full pull, then f(v, n) only up to it
    n_max = np.minimum(n_reached[:, -1], profile.n_f)
    return {"n_max_g": n_max, "f_tan_max_mps2": f_max, "f_tan_min_mps2": f_min,
            "n_reached": n_reached}


def fit_lag(profile, twin_table: dict, scenario, lags: list[float], sequences: int,
            seed: int) -> tuple[float, dict[float, float]]:
    """The lag whose twin best follows JSBSim under random held commands."""
    from fdm_explorer.config import KinematicEnvelope

    rng = np.random.default_rng(seed)
    steps = 25  # 10 s at tau = 0.4 s
    k = sequences
    pos = np.column_stack([rng.uniform(-3000, 3000, k), rng.uniform(-3000, 3000, k),
                           rng.uniform(2500, 6000, k)])
    heading = rng.uniform(-np.pi, np.pi, k)
    speed = rng.uniform(200.0, 330.0, k)
    vel = np.column_stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(k)])
    # actions held for 1-3 s, as a policy's manoeuvres
    actions = np.zeros((steps, k, 3))
    for i in range(k):
        t = 0
        while t < steps:
            hold = int(rng.integers(3, 8))
            actions[t:t + hold, i] = rng.uniform(-1.0, 1.0, 3)
            t += hold
    cmd_layer = AccelerationCommand(profile.n_f, profile.n_g)
    jsb = JsbsimDynamics(k, TAU_S, profile, scenario.origin)
    jsb.reset(pos, vel)
    ref = []
    for t in range(steps):
        jsb.step(cmd_layer.to_enu(actions[t], jsb.vel_mps))
        ref.append(jsb.vel_mps.copy())
    ok = jsb.status == 0
    errors: dict[float, float] = {}
    for lag in lags:
        env = KinematicEnvelope.from_table({**twin_table, "response_lag_s": lag}, "twin:")
        kin = KinematicDynamics(k, TAU_S, v_max_mps=profile.v_max_mps,
                                v_min_mps=profile.v_min_mps, map_cfg=scenario.map,
                                clip=False, envelope=env)
        kin.reset(pos, vel)
        err = []
        for t in range(steps):
            kin.step(cmd_layer.to_enu(actions[t], kin.vel_mps))
            err.append(np.linalg.norm(kin.vel_mps - ref[t], axis=1)[ok])
        errors[lag] = float(np.mean(err))
    best = min(errors, key=errors.get)
    return best, errors


def _row(values) -> str:
    return "[" + ", ".join(f"{float(x):.2f}" for x in values) + "]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "aircraft" / "f16-twin.toml")
    ap.add_argument("--altitude", type=float, default=4250.0,
                    help="altitude of the envelope measurements [m] (default: the map's middle)")
    ap.add_argument("--lags", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.6,
                                                              0.8, 1.0, 1.2, 1.5])
    ap.add_argument("--sequences", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    profile = load_aircraft("f16")
    scenario = load_scenario("explorer").replace(map={"boundary": "terminate"})
    env = measure_envelope(profile, scenario.origin, args.altitude)
    table = {"speed_mps": list(SPEEDS), "load_g": list(LOADS),
             "n_max_g": [round(float(x), 2) for x in env["n_max_g"]],
             "f_tan_max_mps2": [[round(float(x), 2) for x in r] for r in env["f_tan_max_mps2"]],
             "f_tan_min_mps2": [[round(float(x), 2) for x in r] for r in env["f_tan_min_mps2"]]}
    table["f_tan_min_mps2"] = [[min(lo, hi) for lo, hi in zip(rlo, rhi, strict=True)]
                               for rlo, rhi in zip(table["f_tan_min_mps2"],
                                                   table["f_tan_max_mps2"], strict=True)]
    lag, errors = fit_lag(profile, table, scenario, args.lags, args.sequences, args.seed)
    wall = time.perf_counter() - t0
    fit = ", ".join(f"{k:g} s: {v:.1f}" for k, v in errors.items())
    lines = [
        "# The JSBSim F-16's kinematic twin: a point mass with the F-16's measured envelope.",
        f"# Made by `python scripts/make_twin.py` ({wall:.0f} s): JSBSim's F-16 flown by the",
        "# autopilot of aircraft/f16.toml, level turns at each speed and load factor at",
        f"# {args.altitude:g} m (the map's middle altitude). Rerun it when the autopilot changes.",
        f"# response_lag_s: mean velocity error [m/s] against JSBSim over {args.sequences} random",
        f"# 10 s command sequences, per lag: {fit}.",
        'name = "f16-twin"',
        'description = "Kinematic twin of the JSBSim F-16: its load factor, thrust and drag '
        'envelope and response lag"',
        f"n_f = {profile.n_f:g}",
        f"n_g = {profile.n_g:g}",
        f"v_max_mps = {profile.v_max_mps:g}",
        f"v_min_mps = {profile.v_min_mps:g}",
        f"initial_speed_mps = {profile.initial_speed_mps:g}",
        "",
        "[kinematic]",
        f"response_lag_s = {lag:g}   # first-order lag of the acceleration [s]",
        f"speed_mps = {_row(table['speed_mps'])}",
        f"load_g = {_row(table['load_g'])}",
        "# load factor a sustained full pull reaches, per speed [g]",
        f"n_max_g = {_row(table['n_max_g'])}",
        "# tangential specific force (thrust - drag) [m/s^2], full forward command, [speed][load]",
        "f_tan_max_mps2 = [",
        *(f"  {_row(r)},  # {v:g} m/s" for v, r in zip(SPEEDS, table["f_tan_max_mps2"],
                                                      strict=True)),
        "]",
        "# the same with the full backward command (idle, speed brake)",
        "f_tan_min_mps2 = [",
        *(f"  {_row(r)},  # {v:g} m/s" for v, r in zip(SPEEDS, table["f_tan_min_mps2"],
                                                      strict=True)),
        "]",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out} in {wall:.0f} s; response lag {lag:g} s ({fit})")
    print("n_max_g:", _row(table["n_max_g"]))


if __name__ == "__main__":
    main()
