"""How much does fidelity change the result? The same policies, the same initial states,
through the kinematic point mass and the JSBSim F-16, side by side.

Both back ends fly the same scenario and aircraft profile (limits n_f, n_g, v_min,
v_max; the kinematic model ignores the profile's JSBSim part), the same map rule
(``terminate``: a real aircraft cannot be clipped, so ``clip`` is rejected), the same
initial states and the same target random
stream (episodes are stepped in chunks of the same size, so a ``random`` target draws
the same actions in both). Reported per back end: capture and tracking-success rates,
mean distance, commanded-vs-achieved acceleration (RMS error per constraint-frame axis),
max |n_z|, and how far the two UCAV trajectories of the same episode drift apart over
time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.core.geometry import frame_angles, local_to_constraint
from fdm_explorer.dynamics import make_dynamics
from fdm_explorer.evaluation.runner import (
    PolicySource,
    Trajectory,
    default_workers,
    resolve,
    run_episodes,
)
from fdm_explorer.sim.metrics import summarize

BACKENDS = ("kinematic", "jsbsim")
#: Times [s] at which the trajectory divergence is reported.
DIVERGENCE_TIMES_S = (10.0, 30.0, 60.0, 120.0, 240.0, 400.0)
#: Episodes stepped together; the same for both back ends (same target random stream).
COMPARE_CHUNK = 8


def accel_error_rms(tr: Trajectory) -> np.ndarray:
    """RMS of (achieved - commanded) acceleration per axis (lateral, tangential, normal)
    [m/s^2], both projected on the constraint frame of the velocity at command time."""
    pos = np.asarray(tr.ucav_pos_m)
    if len(pos) < 2:
        return np.zeros(3)
    cmd = np.asarray(tr.accel_cmd_enu)
    ach = np.asarray(tr.accel_enu)
    vel = np.asarray(tr.vel_before_mps)
    st, ct, sp, cp = frame_angles(vel)
    err = local_to_constraint(ach - cmd, st, ct, sp, cp)
    return np.sqrt(np.mean(err**2, axis=0))


def divergence(a: Trajectory, b: Trajectory, times_s: tuple[float, ...]) -> list[float | None]:
    """Distance [m] between the two UCAV positions at each time (None once either ended)."""
    pa, pb = np.asarray(a.ucav_pos_m), np.asarray(b.ucav_pos_m)
    ta = np.asarray(a.time_s)
    out: list[float | None] = []
    for t in times_s:
        k = int(np.searchsorted(ta, t - 1e-9))
        out.append(float(np.linalg.norm(pa[k] - pb[k])) if k < min(len(pa), len(pb)) else None)
    return out


def setups(
    *,
    scenario: str | Scenario = "explorer",
    level: int | None = None,
    target: str | None = None,
    tau: float | None = None,
    aircraft: str = "f16",
    boundary: str = "terminate",
) -> dict[str, tuple[Scenario, AircraftProfile]]:
    """Scenario and profile of each back end, checked before anything flies.

    Both back ends must fly the same map rule, so ``clip`` (which JSBSim cannot fly) is
    rejected. A JSBSim aircraft is built once here, so that an unknown JSBSim model, a
    profile without a ``[jsbsim]`` table or an FDM rate that does not divide tau fails
    now, not after the kinematic runs.
    """
    out = {dyn: resolve(dyn, level, target, tau, aircraft, scenario, boundary) for dyn in BACKENDS}
    rules = {dyn: sc.map.boundary for dyn, (sc, _) in out.items()}
    if len(set(rules.values())) != 1:
        raise ValueError(
            f"the back ends would fly different map rules {rules}: pass boundary='terminate'"
        )
    make_dynamics("jsbsim", 1, *out["jsbsim"])
    return out


def compare_dynamics(
    policies: list[str],
    *,
    scenario: str | Scenario = "explorer",
    level: int | None = None,
    target: str | None = None,
    tau: float | None = None,
    episodes: int = 200,
    seed: int = 0,
    aircraft: str = "f16",
    boundary: str = "terminate",
    workers: int | None = None,
) -> dict[str, Any]:
    """Fly every policy through both back ends; returns a JSON-ready result.

    ``workers``: processes flying the JSBSim episodes (None: every core, at most one per
    chunk); the kinematic back end flies in this process. The result is the same for
    any ``workers``.

    ``level``, ``target`` and ``tau`` of ``None`` keep the scenario's. The result records
    what was flown: ``scenario``, ``level``, ``tau_s``, ``target``, ``boundary`` and, per
    back end, ``backends[dyn]`` = the map rule, aircraft profile and cycle actually used.
    """
    if len(set(policies)) != len(policies) or not policies:
        raise ValueError(f"policies must be distinct and at least one, got {policies}")
    runs = setups(
        scenario=scenario, level=level, target=target, tau=tau, aircraft=aircraft, boundary=boundary
    )
    sc0 = runs["kinematic"][0]
    result: dict[str, Any] = {
        "scenario": sc0.name,
        "level": sc0.episode.level,
        "tau_s": sc0.episode.cycle_s,
        "target": sc0.target.model,
        "episodes": episodes,
        "seed": seed,
        "aircraft": aircraft,
        "boundary": sc0.map.boundary,
        "backends": {
            dyn: {"boundary": sc.map.boundary, "aircraft": prof.name, "tau_s": sc.episode.cycle_s}
            for dyn, (sc, prof) in runs.items()
        },
        "divergence_times_s": list(DIVERGENCE_TIMES_S),
        "policies": {},
    }
    for name in policies:
        per: dict[str, Any] = {}
        trajs: dict[str, list[Trajectory]] = {}
        for dyn in BACKENDS:
            sc, prof = runs[dyn]
            w = 1 if dyn != "jsbsim" else workers or default_workers(dyn, episodes, COMPARE_CHUNK)
            eps, trs = run_episodes(
                PolicySource(baseline=name, seed=seed),
                sc,
                prof,
                dyn,
                episodes,
                seed,
                record=episodes,
                chunk=COMPARE_CHUNK,
                workers=w,
            )
            s = summarize(eps)
            rms = np.mean([accel_error_rms(t) for t in trs], axis=0)
            per[dyn] = {
                "capture_rate": s["capture_rate"],
                "tracking_success_rate": s["tracking_success_rate"],
                "mean_distance_m": s["mean_distance_m"],
                "mean_length_s": float(np.mean([e["steps"] for e in eps]) * sc.episode.cycle_s),
                "nz_max_abs": s["nz_max_abs"],
                "accel_error_rms_mps2": {
                    "lateral": float(rms[0]),
                    "tangential": float(rms[1]),
                    "normal": float(rms[2]),
                },
                "terminations": s["terminations"],
            }
            trajs[dyn] = trs
        div = np.array(
            [
                [np.nan if d is None else d for d in divergence(a, b, DIVERGENCE_TIMES_S)]
                for a, b in zip(trajs["kinematic"], trajs["jsbsim"], strict=True)
            ]
        )
        per["divergence_median_m"] = [
            float(np.median(col[~np.isnan(col)])) if (~np.isnan(col)).any() else None
            for col in div.reshape(-1, len(DIVERGENCE_TIMES_S)).T
        ]
        per["example"] = {dyn: trajs[dyn][0] for dyn in BACKENDS}
        result["policies"][name] = per
    return result


def comparison_table(result: dict[str, Any]) -> str:
    """A Markdown table of :func:`compare_dynamics`'s result."""
    lines = [
        "| policy | back end | capture | tracking success | mean distance [m] | "
        "mean length [s] | max abs nz [g] | accel RMS error lat/tan/nor [m/s^2] | "
        "terminations |",
        "|---|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for name, per in result["policies"].items():
        for dyn in BACKENDS:
            r = per[dyn]
            e = r["accel_error_rms_mps2"]
            terms = ", ".join(f"{k} {v}" for k, v in sorted(r["terminations"].items()))
            lines.append(
                f"| {name} | {dyn} | {r['capture_rate']:.1%} | "
                f"{r['tracking_success_rate']:.1%} | {r['mean_distance_m']:.0f} | "
                f"{r['mean_length_s']:.0f} | {r['nz_max_abs']:.2f} | "
                f"{e['lateral']:.1f} / {e['tangential']:.1f} / {e['normal']:.1f} | "
                f"{terms} |"
            )
    lines.append("")
    times = result["divergence_times_s"]
    lines.append("| policy | " + " | ".join(f"t = {t:g} s" for t in times) + " |")
    lines.append("|---|" + "---:|" * len(times))
    for name, per in result["policies"].items():
        cells = ["n/a" if x is None else f"{x:.0f}" for x in per["divergence_median_m"]]
        lines.append(
            f"| {name} (median UCAV separation kinematic vs JSBSim [m]) | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)
