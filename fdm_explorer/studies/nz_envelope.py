"""Load-factor envelope of the JSBSim back end: how far |Nz| (and |Ny|) go, per policy.

Flies JSBSim episodes at level 3 with a random target (the env's episodes, via
``TrackingSim``) under command sequences meant to break the g-limit, and prints per policy:
episodes, worst |Nz| over every FDM step with the state at that agent step (speed, height,
qbar, bank, step), worst |Ny|, and the share of episodes whose |Nz| passed n_f + 0.1 g.
Policies: ``bang`` (every action component +-1, drawn every agent step), ``bang-held``
(each draw held 1-12 agent steps), ``roll-pull`` (lateral +-1 alternating every 1-4 agent
steps with normal +1, tangential random +-1), the guidance baselines and any
``--model PATH`` agents. Then flies the harsh hand-made starts no episode reaches by chance
(dive pull-outs from 380 m/s; rolling dives with the speed brake out) and the
sustained-pull figure: nz after holding normal = +1 for 3 s from level at a few
speed/height points (the authority check: >= n_f - 0.5 g where the energy is there).

Usage (the full measurement; ``--episodes`` is per policy, 8 x 125 = 1000 by default)::

    nice -n 10 python -m fdm_explorer.studies.nz_envelope [--episodes 125] [--seed 0]
        [--model PATH ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np

from fdm_explorer.config import OriginConfig
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.dynamics.base import Status
from fdm_explorer.dynamics.jsbsim_backend import PA_PER_PSF, JsbsimDynamics
from fdm_explorer.evaluation.runner import resolve
from fdm_explorer.policies.baselines import make_baseline
from fdm_explorer.sim.engine import TrackingSim
from fdm_explorer.sim.streams import episode_generators
from fdm_explorer.sim.task import OBS_SIZES

LEVEL = 3
OVER_G = 0.1  # an episode is "over" when |Nz| > n_f + this [g]
BASELINES = ("random", "uniform", "pursuit", "pn", "pursuit-speed")
CHUNK = 8  # episodes stepped together
PULL_POINTS = (
    (250.0, 3000.0),
    (300.0, 3000.0),
    (250.0, 5000.0),
    (300.0, 5000.0),
    (200.0, 3000.0),
    (350.0, 2000.0),
)  # (speed [m/s], height [m])
PULL_S = 3.0  # sustained pull: hold normal = +1 this long [s]


class BangBang:
    """Every component +-1; a draw is held for a random 1..``hold_max`` agent steps."""

    def __init__(self, seed: int, hold_max: int = 1, roll_pull: bool = False) -> None:
        self.rng = np.random.default_rng(seed)
        self.hold_max = hold_max
        self.roll_pull = roll_pull
        self.action: np.ndarray | None = None
        self.left: np.ndarray | None = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        if self.action is None or self.left is None or self.action.shape[0] != n:
            self.action = np.zeros((n, 3), dtype=np.float32)
            self.left = np.zeros(n, dtype=int)
        new = np.less_equal(self.left, 0)
        k = int(new.sum())
        if k:
            draw = self.rng.choice([-1.0, 1.0], size=(k, 3)).astype(np.float32)
            if self.roll_pull:  # lateral alternates sign, normal always +1
                draw[:, 0] = -np.sign(self.action[new, 0] + 0.5 * draw[:, 0])
                draw[:, 2] = 1.0
            self.action[new] = draw
            self.left[new] = self.rng.integers(1, self.hold_max + 1, size=k)
        self.left -= 1
        return self.action.copy()


def fly_policy(
    policy_factory: Callable[[int], Any], episodes: int, seed: int, scenario: str = "explorer"
) -> dict:
    """Fly ``episodes`` level-3 JSBSim episodes of ``scenario``; the load-factor extremes
    and where."""
    sc, prof = resolve("jsbsim", level=LEVEL, target="random", scenario=scenario)
    worst: dict[str, Any] = {"nz": 0.0, "ny": 0.0, "over": 0, "episodes": 0, "steps": 0, "at": None}
    for lo in range(0, episodes, CHUNK):
        hi = min(lo + CHUNK, episodes)
        n = hi - lo
        policy = policy_factory(seed + lo)
        sim = TrackingSim(sc, prof, "jsbsim", n)
        obs = sim.reset(episode_generators(seed, lo, hi))  # the evaluation's episodes
        dyn = cast(JsbsimDynamics, sim.ucav)
        live = np.ones(n, dtype=bool)
        ep_peak = np.zeros(n)
        step = 0
        while live.any():
            res = sim.step(policy.act(obs))
            step += 1
            for j in np.flatnonzero(live):
                if dyn.status[j] == Status.CRASHED:  # (the contact step is not counted)
                    live[j] = False
                    continue
                nz, ny = abs(float(dyn.nz[j])), abs(float(dyn.ny[j]))
                ep_peak[j] = max(ep_peak[j], nz)
                worst["ny"] = max(worst["ny"], ny)
                worst["steps"] += 1
                if nz > worst["nz"]:
                    v = float(np.linalg.norm(dyn.vel_mps[j]))
                    worst["nz"] = nz
                    worst["at"] = (
                        v,
                        float(dyn.pos_m[j, 2]),
                        dyn.property_value(int(j), "aero/qbar-psf") * PA_PER_PSF / 1e3,
                        math.degrees(dyn.property_value(int(j), "attitude/phi-rad")),
                        step,
                        lo + j,
                    )
                if res.terminated[j] or res.truncated[j]:
                    live[j] = False
            obs = res.obs
        worst["episodes"] += n
        worst["over"] += int((ep_peak > prof.n_f + OVER_G).sum())
        if hasattr(dyn, "close"):
            dyn.close()
    return worst


def _dive(
    dyn: JsbsimDynamics,
    box: AccelerationCommand,
    speed: float,
    height: float,
    dive_deg: float,
    steps: int,
    action_at: Callable[[int], np.ndarray],
) -> tuple:
    gamma = math.radians(-dive_deg)
    dyn.reset(
        np.array([[0.0, 0.0, height]]),
        np.array([[0.0, speed * math.cos(gamma), speed * math.sin(gamma)]]),
    )
    peak = peak_y = 0.0
    for k in range(steps):
        dyn.step(box.to_enu(action_at(k)[None, :], dyn.vel_mps))
        if dyn.status[0] != Status.OK:
            break
        peak, peak_y = max(peak, abs(dyn.nz[0])), max(peak_y, abs(dyn.ny[0]))
    return peak, peak_y


def harsh_starts(prof) -> list[tuple[str, float, float]]:
    """Dive pull-outs and rolling braked dives: (case, worst |Nz|, worst |Ny|)."""
    dyn = JsbsimDynamics(1, 0.4, prof, OriginConfig())
    box = AccelerationCommand(prof.n_f, prof.n_g)
    out = []
    for dive in (30.0, 45.0, 60.0, 70.0):
        for height in (1500.0, 2500.0, 3500.0):
            nz, ny = _dive(dyn, box, 380.0, height, dive, 25, lambda k: np.array([0.0, 0, 1]))
            out.append((f"pull-out 380 m/s {dive:.0f} deg down h {height:.0f} m", nz, ny))
            nz, ny = _dive(
                dyn, box, 380.0, height, dive, 25, lambda k: np.array([(-1.0) ** (k // 2), 0, 1])
            )
            out.append((f"rolling pull-out 380 m/s {dive:.0f} deg h {height:.0f} m", nz, ny))

    def braked(k: int, lift0: float = 150.0) -> np.ndarray:
        lift = math.radians(lift0 - 5.0 * k)
        return np.array([math.sin(lift), 1.0 if k < 5 else -1.0, math.cos(lift)])

    for speed, height, dive in (
        (375.0, 3500.0, 40.0),
        (360.0, 2500.0, 20.0),
        (380.0, 2000.0, 50.0),
    ):
        nz, ny = _dive(dyn, box, speed, height, dive, 12, braked)
        out.append((f"rolling braked dive {speed:.0f} m/s {dive:.0f} deg h {height:.0f} m", nz, ny))
    return out


def sustained_pull(prof) -> list[tuple[float, float, float]]:
    """(speed, height, nz [g]) after holding normal = +1 for PULL_S from level flight."""
    dyn = JsbsimDynamics(1, 0.4, prof, OriginConfig())
    box = AccelerationCommand(prof.n_f, prof.n_g)
    out = []
    for speed, height in PULL_POINTS:
        dyn.reset(np.array([[0.0, 0.0, height]]), np.array([[0.0, speed, 0.0]]))
        nz = []
        for _ in range(round(PULL_S / 0.4)):
            dyn.step(box.to_enu(np.array([[0.0, 0.0, 1.0]]), dyn.vel_mps))
            nz.append(float(dyn.property_value(0, "accelerations/Nz")))
        out.append((speed, height, max(nz[-3:])))  # over the last ~1 s
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=125, help="episodes per policy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="PATH",
        help="also fly this SAC agent (repeatable)",
    )
    ap.add_argument(
        "--policies",
        default=None,
        help="comma-separated subset (default: all, plus --model agents)",
    )
    ap.add_argument(
        "--scenario",
        default="explorer",
        help="scenario of the baselines and bang-bang patterns (an agent flies "
        "the task it learned)",
    )
    ap.add_argument("--no-harsh", action="store_true", help="skip the hand-made starts")
    args = ap.parse_args(argv)
    sc, prof = resolve("jsbsim", level=LEVEL, target="random")
    scenarios: dict[str, str] = {}
    factories: dict[str, Callable[..., Any]] = {
        "bang": lambda s: BangBang(s, 1),
        "bang-held": lambda s: BangBang(s, 12),
        "roll-pull": lambda s: BangBang(s, 4, roll_pull=True),
    }
    for name in BASELINES:
        factories[name] = lambda s, name=name: make_baseline(name, sc, prof, seed=s)
    if args.model:
        from fdm_explorer.policies.agents import load_policy

        for path in args.model:
            agent = load_policy(path, name=Path(path).stem)
            factories[f"model:{Path(path).name}"] = lambda s, a=agent: a
            # an agent flies the task it learned: the F-16 scenario for the 19 values
            scenarios[f"model:{Path(path).name}"] = (
                "explorer-f16" if agent.obs_size == OBS_SIZES["aircraft"] else "explorer"
            )
    if args.policies:
        keep = args.policies.split(",")
        factories = {k: f for k, f in factories.items() if k in keep or k.startswith("model:")}
    limit = prof.n_f + OVER_G
    print(
        f"JSBSim {prof.name}, level {LEVEL}, random target, n_f = {prof.n_f:g} g, "
        f"limit n_f + {OVER_G:g} = {limit:g} g, seed {args.seed}"
    )
    print(
        f"{'policy':<28} {'eps':>4} {'steps':>6} {'max|Nz|':>8} {'max|Ny|':>8} "
        f"{'over':>5}  worst at (speed m/s, h m, qbar kPa, bank deg, step, episode)"
    )
    total = 0
    t0 = time.perf_counter()
    for name, factory in factories.items():
        w = fly_policy(factory, args.episodes, args.seed, scenarios.get(name, args.scenario))
        total += w["episodes"]
        at = w["at"]
        where = (
            "-"
            if at is None
            else f"{at[0]:.0f}, {at[1]:.0f}, {at[2]:.1f}, {at[3]:+.0f}, {at[4]}, {at[5]}"
        )
        print(
            f"{name:<28} {w['episodes']:>4} {w['steps']:>6} {w['nz']:>8.2f} {w['ny']:>8.2f} "
            f"{w['over'] / max(w['episodes'], 1):>5.1%}  {where}",
            flush=True,
        )
    print(f"{total} episodes in {time.perf_counter() - t0:.0f} s")
    if not args.no_harsh:
        print("hand-made starts (worst |Nz|, |Ny| [g]):")
        for case, nz, ny in harsh_starts(prof):
            flag = "  OVER" if nz > limit else ""
            print(f"  {case:<52} {nz:6.2f} {ny:6.2f}{flag}")
    print(
        f"sustained pull (normal = +1 held {PULL_S:g} s from level; nz over the last 1.2 s; "
        f"aim >= n_f - 0.5 = {prof.n_f - 0.5:g} g):"
    )
    for speed, height, nz in sustained_pull(prof):
        print(f"  {speed:5.0f} m/s {height:6.0f} m: {nz:5.2f} g")
    return 0


if __name__ == "__main__":
    sys.exit(main())
