"""Measure the JSBSim F-16's envelope and write its kinematic twin ``aircraft/f16-twin.toml``.

The twin is a point-mass profile for the kinematic back end (``KinematicEnvelope``): the
F-16 profile's limits and speeds, plus what the F-16 flown by the project's autopilot
does, measured here on JSBSim (``aircraft/f16.toml``), at each of ``--altitudes``:
``n_max_g``, the load factor a sustained full pull reaches at each speed;
``f_tan_max_mps2`` / ``f_tan_min_mps2``, the tangential specific force (dv/dt in level
flight) under the full forward / backward tangential command, at each speed and load
factor; the roll-before-pull response keys, fitted by coordinate descent on the mean
velocity error against JSBSim under ``--sequences`` random ``--seconds`` command
sequences (the whole-vector lag's errors for each of ``--lags`` written beside them);
``response_lag_s``, JSBSim's turn onset as a first-order lag; and the energy protection
keys, the autopilot's gains of those names, copied. The file it writes says the command
and the figures it measured (docs/f16-task.md). Usage::

    python -m fdm_explorer.studies.make_twin [--out aircraft/f16-twin.toml]
        [--altitudes 1000 ... 7500]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import (
    G_MPS2,
    PROTECTION_KEYS,
    ROLL_PULL_KEYS,
    load_aircraft,
    load_scenario,
)
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.dynamics.autopilot import AutopilotGains
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics
from fdm_explorer.dynamics.kinematic import KinematicDynamics
from fdm_explorer.files import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
TAU_S = 0.4
SPEEDS = tuple(float(v) for v in range(120, 401, 20))
LOADS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
SETTLE_STEPS = 4  # agent steps before measuring (roll-in, throttle and nz build-up)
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
                cmd = (
                    _lateral(v0) * G_MPS2 * math.sqrt(n * n - 1.0) + u * sign * profile.n_g * G_MPS2
                )
                d.step(cmd)
                if step >= SETTLE_STEPS:
                    dv.append((np.linalg.norm(d.vel_mps, axis=1) - s0) / TAU_S)
                    nz.append(d.nz.copy())
            table[:, j] = np.mean(dv, axis=0)
            if sign > 0.0:  # (at idle and speed brake the speed, and so nz, falls away)
                n_reached[:, j] = np.mean(nz, axis=0)
    # the load factor reached under the full pull at full thrust, then f(v, n) only up to it
    n_max = np.minimum(n_reached[:, -1], profile.n_f)
    return {
        "n_max_g": n_max,
        "f_tan_max_mps2": f_max,
        "f_tan_min_mps2": f_min,
        "n_reached": n_reached,
    }


def fly_reference(
    profile, scenario, sequences: int, seed: int, steps: int = 25
) -> dict[str, np.ndarray]:
    """JSBSim's F-16 under random command sequences (``steps`` agent steps each): half of
    them actions held for 1-3 s (a policy's manoeuvres), half small corrections about a
    held action (a random walk of 0.15 per step: tracking). Returns the starts, actions,
    JSBSim's velocities per step and which sequences flew through."""
    rng = np.random.default_rng(seed)
    k = sequences
    pos = np.column_stack(
        [rng.uniform(-3000, 3000, k), rng.uniform(-3000, 3000, k), rng.uniform(2500, 6000, k)]
    )
    heading = rng.uniform(-np.pi, np.pi, k)
    speed = rng.uniform(200.0, 330.0, k)
    vel = np.column_stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(k)])
    actions = np.zeros((steps, k, 3))
    for i in range(k):
        t = 0
        if i % 2 == 0:
            while t < steps:
                hold = int(rng.integers(3, 8))
                actions[t : t + hold, i] = rng.uniform(-1.0, 1.0, 3)
                t += hold
        else:
            a = rng.uniform(-1.0, 1.0, 3) * np.array([1.0, 1.0, 0.5])
            for t in range(steps):
                a = np.clip(a + rng.normal(0.0, 0.15, 3), -1.0, 1.0)
                actions[t, i] = a
    cmd_layer = AccelerationCommand(profile.n_f, profile.n_g)
    jsb = JsbsimDynamics(k, TAU_S, profile, scenario.origin)
    jsb.reset(pos, vel)
    ref, nz = [], []
    for t in range(steps):
        jsb.step(cmd_layer.to_enu(actions[t], jsb.vel_mps))
        ref.append(jsb.vel_mps.copy())
        nz.append(jsb.nz.copy())
    return {
        "pos": pos,
        "vel": vel,
        "actions": actions,
        "ref": np.array(ref),
        "nz": np.array(nz),
        "ok": jsb.status == 0,
    }


def twin_error(profile, scenario, table: dict, flown: dict) -> float:
    """Mean velocity error [m/s] of the twin ``table`` against JSBSim's ``flown``."""
    cmd_layer = AccelerationCommand(profile.n_f, profile.n_g)
    kin = twin_dynamics(profile, scenario, table, flown["pos"].shape[0])
    kin.reset(flown["pos"], flown["vel"])
    ok = flown["ok"]
    err = []
    for t, action in enumerate(flown["actions"]):
        kin.step(cmd_layer.to_enu(action, kin.vel_mps))
        err.append(np.linalg.norm(kin.vel_mps - flown["ref"][t], axis=1)[ok])
    return float(np.mean(err))


def fit_lag(
    profile, twin_table: dict, scenario, lags: list[float], flown: dict
) -> tuple[float, dict[float, float]]:
    """The whole-vector lag whose twin best follows JSBSim (no roll before pull)."""
    plain = {k: v for k, v in twin_table.items() if k not in ROLL_PULL_KEYS}
    errors = {
        lag: twin_error(profile, scenario, {**plain, "response_lag_s": lag}, flown) for lag in lags
    }
    best = min(errors, key=errors.__getitem__)
    return best, errors


#: Roll-before-pull parameters: the autopilot's values as the start of the fit (FBW roll
#: command 1 = 180 deg/s, 0.3 of it at n_f, bank gain pi/s, unload power 3, nz slew
#: 10 g/s, pushes to -2 g), and the values each coordinate of the fit tries.
ROLL_START = {
    "roll_rate_dps": 180.0,
    "roll_rate_at_n_max_dps": 54.0,
    "roll_gain_per_s": 3.0,
    "roll_unload_power": 3.0,
    "nz_lag_s": 0.3,
    "nz_rate_gps": 10.0,
    "push_max_g": 2.0,
    "tangential_lag_s": 1.0,
}
ROLL_GRID: dict[str, list[float]] = {
    "roll_rate_dps": [60, 80, 100, 120, 150, 180, 240],
    "roll_rate_at_n_max_dps": [0, 5, 10, 15, 20, 30, 45],
    "roll_gain_per_s": [1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0],
    "roll_unload_power": [0.0, 1.0, 2.0, 3.0, 5.0],
    "nz_lag_s": [0.05, 0.1, 0.15, 0.2, 0.3, 0.45, 0.6],
    "nz_rate_gps": [3.0, 5.0, 7.5, 10.0, 15.0, 30.0],
    "push_max_g": [0.0, 1.0, 2.0, 3.0],
    "tangential_lag_s": [0.0, 0.1, 0.2, 0.4, 0.7, 1.0, 1.5],
}


def fit_roll_pull(
    profile, twin_table: dict, scenario, flown: dict, rounds: int = 2
) -> tuple[dict[str, float], float]:
    """Coordinate descent of the roll-before-pull parameters on the velocity error."""
    best = dict(ROLL_START)
    err = twin_error(profile, scenario, {**twin_table, **best}, flown)
    for _ in range(rounds):
        for key, values in ROLL_GRID.items():
            for value in values:
                trial = {**best, key: float(value)}
                if trial["roll_rate_at_n_max_dps"] > trial["roll_rate_dps"]:
                    continue
                e = twin_error(profile, scenario, {**twin_table, **trial}, flown)
                if e < err:
                    best, err = trial, e
    return best, err


def turn_onset_lag(dyn, speed_mps: float = 300.0, n_g: float = 7.0) -> float:
    """A turn's onset as a first-order lag [s], of the one-aircraft dynamics ``dyn`` (JSBSim
    or the twin): from straight and level flight at ``speed_mps`` and 4250 m, a level
    turn at ``n_g`` commanded (a 90 deg roll, then the pull); the time the lateral
    acceleration takes to reach 1 - 1/e of the command's. What ``pursuit-bound`` plans
    with (the twin's ``response_lag_s``)."""
    dyn.reset(np.array([[0.0, 0.0, 4250.0]]), np.array([[0.0, speed_mps, 0.0]]))
    want = G_MPS2 * math.sqrt(n_g * n_g - 1.0)
    goal = (1.0 - math.exp(-1.0)) * want
    lat_prev = 0.0
    for step in range(1, 60):
        v = dyn.vel_mps.copy()
        side = _lateral(v)
        dyn.step(side * want)
        lat = float(np.dot(dyn.vel_mps[0] - v[0], side[0])) / TAU_S
        if lat >= goal:  # interpolate inside the step (the acceleration is its mean)
            frac = (goal - lat_prev) / (lat - lat_prev) if lat > lat_prev else 1.0
            return (step - 1 + frac) * TAU_S
        lat_prev = lat
    return 60 * TAU_S


def twin_dynamics(profile, scenario, table: dict, n: int = 1) -> KinematicDynamics:
    """``n`` twins of the ``[kinematic]`` ``table``, no map rule."""
    from fdm_explorer.config import KinematicEnvelope

    return KinematicDynamics(
        n,
        TAU_S,
        v_max_mps=profile.v_max_mps,
        v_min_mps=profile.v_min_mps,
        map_cfg=scenario.map,
        clip=False,
        envelope=KinematicEnvelope.from_table(table, "twin:"),
    )


def _row(values) -> str:
    return "[" + ", ".join(f"{float(x):.2f}" for x in values) + "]"


def _tables(env: dict) -> dict[str, list]:
    """Rounded tables of one altitude's measurement (f_min held at or below f_max)."""
    f_max = [[round(float(x), 2) for x in r] for r in env["f_tan_max_mps2"]]
    f_min = [
        [min(round(float(x), 2), hi) for x, hi in zip(r, rhi, strict=True)]
        for r, rhi in zip(env["f_tan_min_mps2"], f_max, strict=True)
    ]
    return {
        "n_max_g": [round(float(x), 2) for x in env["n_max_g"]],
        "f_tan_max_mps2": f_max,
        "f_tan_min_mps2": f_min,
    }


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "aircraft" / "f16-twin.toml")
    ap.add_argument(
        "--altitudes",
        type=float,
        nargs="+",
        default=[1000.0, 2500.0, 4250.0, 6000.0, 7500.0],
        help="altitudes of the envelope measurements [m] (default: 1-7.5 km; "
        "the one nearest the map's middle, 4250 m, also gives the "
        "whole-vector lag's tables)",
    )
    ap.add_argument(
        "--lags", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.5]
    )
    ap.add_argument("--sequences", type=int, default=128)
    ap.add_argument(
        "--seconds",
        type=float,
        default=20.0,
        help="length of each command sequence [s] (default 20)",
    )
    ap.add_argument("--seed", type=int, default=0)
    return ap


def measure_twin(args: argparse.Namespace) -> dict:
    """Everything the twin's file says, measured on JSBSim (see the module's steps 1-5):
    the tables, the fitted response keys and their errors, the turn onsets, the wall time."""
    t0 = time.perf_counter()
    profile = load_aircraft("f16")
    scenario = load_scenario("explorer").replace(map={"boundary": "terminate"})
    alts = sorted(args.altitudes)
    per = [_tables(measure_envelope(profile, scenario.origin, h)) for h in alts]
    grids = {"speed_mps": list(SPEEDS), "load_g": list(LOADS)}
    mid = min(range(len(alts)), key=lambda a: abs(alts[a] - 4250.0))
    plain = {**grids, **per[mid]}
    table: dict[str, Any] = {
        **grids,
        **({"altitude_m": alts} if len(alts) > 1 else {}),
        **{k: ([p[k] for p in per] if len(alts) > 1 else per[0][k]) for k in per[0]},
    }
    # the autopilot's energy protection, as it is (the same law on the twin)
    gains = AutopilotGains.from_mapping(profile.autopilot, profile.name, n_f=profile.n_f)
    table.update({k: float(getattr(gains, k)) for k in PROTECTION_KEYS})
    flown = fly_reference(
        profile, scenario, args.sequences, args.seed, steps=round(args.seconds / TAU_S)
    )
    lag, errors = fit_lag(profile, plain, scenario, args.lags, flown)
    roll, roll_err = fit_roll_pull(profile, {**table, "response_lag_s": lag}, scenario, flown)
    onset_jsb = turn_onset_lag(JsbsimDynamics(1, TAU_S, profile, scenario.origin))
    onset_twin = turn_onset_lag(
        twin_dynamics(profile, scenario, {**table, **roll, "response_lag_s": lag})
    )
    onset = round(onset_jsb, 1)
    wall = time.perf_counter() - t0
    fit = ", ".join(f"{k:g} s: {v:.1f}" for k, v in errors.items())
    heights = ", ".join(f"{h:g}" for h in alts)
    return {
        "profile": profile,
        "alts": alts,
        "mid": mid,
        "table": table,
        "lag": lag,
        "roll": roll,
        "roll_err": roll_err,
        "onset_jsb": onset_jsb,
        "onset_twin": onset_twin,
        "onset": onset,
        "wall": wall,
        "fit": fit,
        "heights": heights,
    }


def twin_toml(args: argparse.Namespace, m: dict) -> str:
    """The text of ``aircraft/f16-twin.toml`` from :func:`measure_twin`'s ``m``."""
    profile, alts, mid, table, roll = m["profile"], m["alts"], m["mid"], m["table"], m["roll"]
    wall, fit, heights, roll_err = m["wall"], m["fit"], m["heights"], m["roll_err"]
    onset_jsb, onset_twin, onset = m["onset_jsb"], m["onset_twin"], m["onset"]

    def block(key: str, what: str) -> list[str]:
        if len(alts) == 1:
            return [
                f"{key} = [",
                *(f"  {_row(r)},  # {v:g} m/s" for v, r in zip(SPEEDS, table[key], strict=True)),
                "]",
            ]
        out = [f"{key} = [  # {what}, per altitude"]
        for h, t in zip(alts, table[key], strict=True):
            out += [
                f"  [  # {h:g} m",
                *(f"    {_row(r)},  # {v:g} m/s" for v, r in zip(SPEEDS, t, strict=True)),
                "  ],",
            ]
        return out + ["]"]

    n_rows = (
        [f"n_max_g = {_row(table['n_max_g'])}"]
        if len(alts) == 1
        else [
            "n_max_g = [",
            *(f"  {_row(r)},  # {h:g} m" for h, r in zip(alts, table["n_max_g"], strict=True)),
            "]",
        ]
    )
    lines = [
        "# The JSBSim F-16's kinematic twin: a point mass with the F-16's measured envelope.",
        f"# Made by `python -m fdm_explorer.studies.make_twin` ({wall:.0f} s): "
        "JSBSim's F-16 flown by the",
        "# autopilot of aircraft/f16.toml, level turns at each speed and load factor at",
        f"# {heights} m. Rerun it when the autopilot changes.",
        "# Response: mean velocity error [m/s] against JSBSim over "
        f"{args.sequences} random {args.seconds:g} s",
        "# command sequences (half held 1-3 s, half small corrections), of a whole-vector lag",
        f"# (the {alts[mid]:g} m tables) per lag: {fit}; of roll before pull (the keys after",
        "# f_tan_min_mps2, fitted by coordinate descent, flown instead of the lag): "
        f"{roll_err:.1f}.",
        "# response_lag_s is the F-16's turn onset as a first-order lag (turn_onset_lag:",
        f"# 300 m/s, a 7 g level turn from wings level; JSBSim {onset_jsb:.2f} s, the twin",
        f"# {onset_twin:.2f} s): what pursuit-bound plans with.",
        'name = "f16-twin"',
        'description = "Kinematic twin of the JSBSim F-16: its load factor, thrust and drag '
        'envelope and response"',
        f"n_f = {profile.n_f:g}",
        f"n_g = {profile.n_g:g}",
        f"v_max_mps = {profile.v_max_mps:g}",
        f"v_min_mps = {profile.v_min_mps:g}",
        f"initial_speed_mps = {profile.initial_speed_mps:g}",
        "",
        "[kinematic]",
        f"response_lag_s = {onset:g}   # a turn's onset as a first-order lag [s]",
        f"speed_mps = {_row(table['speed_mps'])}",
        f"load_g = {_row(table['load_g'])}",
        *([f"altitude_m = {_row(alts)}"] if len(alts) > 1 else []),
        "# load factor a sustained full pull reaches, per speed [g]",
        *n_rows,
        "# tangential specific force (thrust - drag) [m/s^2], full forward command, [speed][load]",
        *block("f_tan_max_mps2", "full forward"),
        "# the same with the full backward command (idle, speed brake)",
        *block("f_tan_min_mps2", "full backward"),
        "# roll before pull: the lift direction rolls onto the command's, then the load builds",
        *(f"{k} = {roll[k]:g}" for k in ROLL_PULL_KEYS),
        "# the autopilot's energy protection (aircraft/f16.toml [autopilot], as it is)",
        *(f"{k} = {table[k]:g}" for k in PROTECTION_KEYS),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    args = _parser().parse_args()
    m = measure_twin(args)
    atomic_write_text(args.out, twin_toml(args, m))
    print(
        f"wrote {args.out} in {m['wall']:.0f} s; whole-vector lag {m['lag']:g} s "
        f"({m['fit']}); roll before pull {m['roll_err']:.1f} m/s: {m['roll']}; turn onset "
        f"JSBSim {m['onset_jsb']:.2f} s, twin {m['onset_twin']:.2f} s"
    )


if __name__ == "__main__":
    main()
