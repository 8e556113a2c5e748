"""Adversarial search for the JSBSim back end's load-factor clamp: command sequences that try
to carry |Nz| past n_f + 0.1 g (and |Ny| past its bound), method by method.

Every sequence is a list of agent-step actions in the command box ``[-1, 1]^3`` flown
open-loop on ``JsbsimDynamics`` from a trimmed start; its figure is the largest |Nz|
(|Ny|) over every FDM step. Methods: ``law-worst`` (each guidance law's worst
``explorer-f16`` episode, its last 10-40 agent steps replayed, then a (1+1)-ES around
them), ``known-break`` (the same ES from ``KNOWN_BREAKS``), ``roll-reversal``,
``qbar-pull`` (395 m/s at the map's floor), ``dive`` (30-80 deg at 380 m/s) and ``es``
(a (1+1)-ES over ``SEQ_STEPS``-step sequences from random starts); docs/autopilot.md
says what each found. Prints the worst |Nz| and |Ny| per method, beside the sustained
full pull (:mod:`fdm_explorer.studies.nz_envelope`'s figure) that the clamp must leave.

Usage (``--episodes 16 --generations 12 --es-evals 400``: 693 s on 2 shared cores,
``data/nz-search.txt``; the law episodes are most of it)::

    nice -n 10 python -m fdm_explorer.studies.nz_search [--episodes 100] [--es-evals 400]
        [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.dynamics import make_dynamics
from fdm_explorer.dynamics.base import Status
from fdm_explorer.evaluation.runner import PolicySource, resolve
from fdm_explorer.sim.engine import TrackingSim
from fdm_explorer.sim.streams import episode_generators

SCENARIO = "explorer-f16"
LAWS = ("pursuit", "pn", "pursuit-speed", "pursuit-bound", "random")
CHUNK = 8  # aircraft flown together
WINDOWS = (10, 15, 20, 25, 30, 40)  # law-worst: agent steps replayed before the peak
SEQ_STEPS = 25  # es: agent steps of a sequence (10 s at level 3)
BLOCK = 2  # es: agent steps per constant block of a sequence
OVER_G = 0.1  # the clamp: |Nz| <= n_f + this [g]


#: Command sequences that broke the clamp before issue 25's fix: (label, start pos [m], start
#: vel [m/s], actions). ``pursuit-speed``'s worst episode of the shipped report (seed 0,
#: episode 532 of 1000, 8.75 g), its last 20 agent steps before the peak and 4 after, flown
#: from a trimmed start at its state there (rounded to 0.01): 8.25 g.
KNOWN_BREAKS = (
    (
        "pursuit-speed seed 0 episode 532 of 1000, its last 20 steps",
        (5951.7, -3076.9, 1714.3),
        (-173.48, 205.46, 1.78),
        (
            (-1.0, 0.29, -0.31),
            (-1.0, 0.26, -0.31),
            (-0.93, 0.23, -0.29),
            (0.21, 0.2, -0.04),
            (0.84, 0.14, 0.34),
            (0.83, -0.02, 0.91),
            (0.86, -0.2, 1.0),
            (0.7, -0.3, 1.0),
            (1.0, -0.21, 0.63),
            (1.0, -0.08, -0.11),
            (1.0, 0.06, -0.98),
            (0.75, 0.14, -1.0),
            (0.29, 0.24, -1.0),
            (0.13, 0.24, -1.0),
            (-0.25, 0.17, -0.45),
            (0.0, 0.07, 0.42),
            (0.17, -0.06, 1.0),
            (0.04, -0.19, 1.0),
            (0.07, -0.27, 1.0),
            (0.21, -0.24, 1.0),
            (0.6, -0.16, 1.0),
            (1.0, -0.02, 0.48),
            (1.0, 0.0, 0.34),
            (1.0, 0.07, 0.18),
        ),
    ),
)


@dataclass
class Case:
    """A command sequence from a start: (pos [m], vel [m/s]) ENU and (steps, 3) actions."""

    pos: np.ndarray
    vel: np.ndarray
    actions: np.ndarray
    label: str = ""
    nz: float = 0.0
    ny: float = 0.0
    peak_step: int = 0  # agent step (0-based) of the |Nz| peak
    genes: np.ndarray | None = None  # es: the sequence's constant blocks
    track: list | None = None  # law episodes: (pos, vel) before each agent step


@dataclass
class Searcher:
    """Flies :class:`Case` batches on one reusable ``JsbsimDynamics`` of ``CHUNK`` aircraft."""

    scenario: str = SCENARIO
    evaluations: int = 0
    _dyn: dict = field(default_factory=dict, repr=False)  # aircraft count -> dynamics

    def __post_init__(self) -> None:
        self.sc, self.prof = resolve("jsbsim", scenario=self.scenario)
        self.box = AccelerationCommand(self.prof.n_f, self.prof.n_g)

    @property
    def limit_g(self) -> float:
        return self.prof.n_f + OVER_G

    def fly(self, cases: list[Case]) -> list[Case]:
        """Fly each case open-loop; sets ``nz``/``ny`` (worst |.| over every FDM step, the
        ground-contact step not counted) and returns the cases."""
        for lo in range(0, len(cases), CHUNK):
            self._fly_chunk(cases[lo : lo + CHUNK])
        self.evaluations += len(cases)
        return cases

    def _fly_chunk(self, cases: list[Case]) -> None:
        n = len(cases)
        if n not in self._dyn:
            self._dyn[n] = make_dynamics("jsbsim", n, self.sc, self.prof)
        dyn = self._dyn[n]
        dyn.reset(np.array([c.pos for c in cases]), np.array([c.vel for c in cases]))
        steps = max(len(c.actions) for c in cases)
        act = np.zeros((n, 3))
        nz, ny, at = np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
        for k in range(steps):
            for j, c in enumerate(cases):
                act[j] = c.actions[min(k, len(c.actions) - 1)]
            done = np.array([k >= len(c.actions) for c in cases])
            dyn.step(self.box.to_enu(act, dyn.vel_mps))
            ok = (dyn.status == Status.OK) & ~done
            at[ok & (np.abs(dyn.nz) > nz)] = k
            nz[ok] = np.maximum(nz[ok], np.abs(dyn.nz[ok]))
            ny[ok] = np.maximum(ny[ok], np.abs(dyn.ny[ok]))
            if not ok.any():
                break
        for j, c in enumerate(cases):
            c.nz, c.ny, c.peak_step = float(nz[j]), float(ny[j]), int(at[j])


def worst(cases: Iterable[Case], key: str = "nz") -> Case:
    return max(cases, key=lambda c: getattr(c, key))


def law_episodes(
    search: Searcher, law: str, episodes: int, seed: int, max_steps: int | None = None
) -> Case:
    """Fly ``episodes`` closed-loop episodes of guidance law ``law`` (JSBSim, ``CHUNK`` at a
    time); its worst episode as a :class:`Case` (its start, the actions it flew, and
    ``track``: the (pos, vel) before each agent step)."""
    sc, prof = search.sc, search.prof
    best = Case(np.zeros(3), np.zeros(3), np.zeros((0, 3)), f"{law}: none")
    for lo in range(0, episodes, CHUNK):
        hi = min(lo + CHUNK, episodes)
        n = hi - lo
        policy = PolicySource(baseline=law, seed=seed).build(sc, prof, lo, hi)
        sim = TrackingSim(sc, prof, "jsbsim", n)
        obs = sim.reset(episode_generators(seed, lo, hi))  # the evaluation's episodes
        live, at = np.ones(n, dtype=bool), np.zeros(n, dtype=int)
        peak, peak_y = np.zeros(n), np.zeros(n)
        acts: list[np.ndarray] = []
        track: list[tuple[np.ndarray, np.ndarray]] = []
        while live.any() and (max_steps is None or len(acts) < max_steps):
            a = np.asarray(policy.act(obs), dtype=np.float64).reshape(n, 3)
            track.append((sim.ucav.pos_m.copy(), sim.ucav.vel_mps.copy()))
            acts.append(a)
            res = sim.step(a)
            ok = live & (sim.ucav.status == Status.OK)
            at[ok & (np.abs(sim.ucav.nz) > peak)] = len(acts) - 1
            peak[ok] = np.maximum(peak[ok], np.abs(sim.ucav.nz[ok]))
            peak_y[ok] = np.maximum(peak_y[ok], np.abs(sim.ucav.ny[ok]))
            live &= ~(res.terminated | res.truncated)
            obs = res.obs
        j = int(np.argmax(peak))
        if peak[j] > best.nz:
            best = Case(
                track[0][0][j].copy(),
                track[0][1][j].copy(),
                np.array([a[j] for a in acts]),
                f"{law} episode {lo + j}",
                float(peak[j]),
                float(peak_y[j]),
                int(at[j]),
                track=[(p[j], v[j]) for p, v in track],
            )
        if hasattr(sim.ucav, "close"):
            sim.ucav.close()
    return best


def known_breaks() -> list[Case]:
    return [
        Case(np.array(pos), np.array(vel), np.array(acts), label)
        for label, pos, vel, acts in KNOWN_BREAKS
    ]


def es_from(
    search: Searcher,
    seeds: list[Case],
    rng: np.random.Generator,
    generations: int,
    sigma: float = 0.3,
) -> Case:
    """(1+1)-ES, ``CHUNK`` children a generation, from the worst of ``seeds``: each child
    perturbs the parent's actions (same start). The worst |Nz| found."""
    parent = worst(search.fly(seeds))
    for _ in range(generations):
        kids = [
            Case(
                parent.pos,
                parent.vel,
                np.clip(
                    parent.actions + sigma * rng.standard_normal(parent.actions.shape), -1.0, 1.0
                ),
                parent.label,
            )
            for _ in range(CHUNK)
        ]
        parent = worst([parent, *search.fly(kids)])
    return parent


def law_windows(case: Case) -> list[Case]:
    """The last ``w`` agent steps before ``case``'s peak (and 3 after) for each ``w`` of
    ``WINDOWS``, from a trimmed start at the state the episode had there (a trimmed start
    is wings level: the windows replay the commands, not the attitude)."""
    k = case.peak_step
    out = []
    for w in WINDOWS:
        if w <= k and case.track is not None:
            pos, vel = case.track[k - w]
            out.append(
                Case(
                    pos,
                    vel,
                    case.actions[k - w : k + 4].copy(),
                    f"{case.label}: its last {w} steps",
                )
            )
    return out


def es_window(search: Searcher, case: Case, rng: np.random.Generator, generations: int) -> Case:
    """:func:`es_from` the windows of a law's worst episode (:func:`law_windows`)."""
    seeds = law_windows(case)
    return es_from(search, seeds, rng, generations) if seeds else case


def level(
    speed: float, height: float, gamma_deg: float = 0.0, heading_deg: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    g, h = math.radians(gamma_deg), math.radians(heading_deg)
    return (
        np.array([0.0, 0.0, height]),
        speed * np.array([math.cos(g) * math.sin(h), math.cos(g) * math.cos(h), math.sin(g)]),
    )


def roll_reversals() -> list[Case]:
    out = []
    for speed, height in ((250.0, 3000.0), (300.0, 1500.0), (350.0, 1000.0), (395.0, 600.0)):
        for period in (1, 2, 3, 4, 6):
            for flip_pull in (False, True):
                k = np.arange(30)
                side = np.where((k // period) % 2 == 0, 1.0, -1.0)
                normal = side if flip_pull else np.ones(30)
                acts = np.stack([side, np.zeros(30), normal], axis=1)
                acts[:3] = (0.0, 0.0, 1.0)  # pull first, then reverse
                out.append(
                    Case(
                        *level(speed, height),
                        acts,
                        f"roll-reversal {speed:.0f} m/s h {height:.0f} m every "
                        f"{period} {'push-pull' if flip_pull else 'pull'}",
                    )
                )
    return out


def roll_arounds() -> list[Case]:
    """A command rotating about the velocity (a continuous roll under load, as a pursuit of
    a target passing overhead asks), 15-90 deg per agent step either way, at full and part
    magnitude (part: nz near the roll authority's headroom edge)."""
    out = []
    for speed, height in ((270.0, 1500.0), (290.0, 1700.0), (320.0, 2500.0), (350.0, 1000.0)):
        for rate_deg in (15.0, 30.0, 45.0, 90.0):
            for size in (1.0, 0.7, 0.5):
                for sign in (1.0, -1.0):
                    ang = np.radians(sign * rate_deg) * np.maximum(np.arange(30) - 3, 0)
                    acts = size * np.stack([np.sin(ang), np.zeros(30), np.cos(ang)], axis=1)
                    out.append(
                        Case(
                            *level(speed, height),
                            acts,
                            f"roll-around {speed:.0f} m/s h {height:.0f} m "
                            f"{sign * rate_deg:+.0f} deg/step x {size:g}",
                        )
                    )
    return out


def qbar_pulls(h_floor: float) -> list[Case]:
    h = h_floor + 100.0
    pats: dict[str, Callable[[int], tuple[float, float, float]]] = {
        "full pull": lambda k: (0.0, 0.0, 1.0),
        "push-pull 2": lambda k: (0.0, 0.0, 1.0 if (k // 2) % 2 == 0 else -1.0),
        "push-pull 4": lambda k: (0.0, 0.0, 1.0 if (k // 4) % 2 == 0 else -1.0),
        "rolling pull": lambda k: ((-1.0) ** (k // 3), 0.0, 1.0),
        "corner pull": lambda k: (1.0, -1.0, 1.0),
        "braked pull": lambda k: (0.0, -1.0, 1.0),
    }
    return [
        Case(
            *level(395.0, h),
            np.array([f(k) for k in range(25)], dtype=float),
            f"qbar-pull 395 m/s h {h:.0f} m {name}",
        )
        for name, f in pats.items()
    ]


def dives(h_floor: float) -> list[Case]:
    out = []
    for dive in (30.0, 50.0, 70.0, 80.0):
        h = max(h_floor + 800.0, 380.0 * math.sin(math.radians(dive)) * 6.0)
        pats = {
            "pull-out": lambda k: (0.0, 0.0, 1.0),
            "rolling pull-out": lambda k: ((-1.0) ** (k // 2), 0.0, 1.0),
            "braked rolling": lambda k: (
                math.sin(math.radians(150 - 5 * k)),
                1.0 if k < 5 else -1.0,
                math.cos(math.radians(150 - 5 * k)),
            ),
        }
        for name, f in pats.items():
            out.append(
                Case(
                    *level(380.0, h, -dive),
                    np.array([f(k) for k in range(25)]),
                    f"dive {dive:.0f} deg 380 m/s h {h:.0f} m {name}",
                )
            )
    return out


def es_random(
    search: Searcher,
    rng: np.random.Generator,
    evaluations: int,
    key: str = "nz",
    h_floor: float = 500.0,
    sigma: float = 0.4,
) -> Case:
    """(1+1)-ES with ``CHUNK`` children a generation over piecewise-constant sequences of
    ``SEQ_STEPS`` agent steps; every fourth generation restarts from a random sequence and
    start (speed 250-395 m/s, height floor-4 km, flight path -40..10 deg; half of them
    corners of the box, half inside it). Maximises
    ``key`` ("nz" or "ny")."""
    blocks = -(-SEQ_STEPS // BLOCK)

    def start() -> tuple[np.ndarray, np.ndarray]:
        return level(
            rng.uniform(250.0, 395.0),
            rng.uniform(h_floor + 300.0, 4000.0),
            rng.uniform(-40.0, 10.0),
        )

    def seq(genes: np.ndarray) -> np.ndarray:
        return np.repeat(genes, BLOCK, axis=0)[:SEQ_STEPS]

    best: Case | None = None
    parent: Case | None = None
    gen = 0
    while search.evaluations < evaluations:
        if parent is None or gen % 4 == 0:  # restart: random starts and corners
            kids = [
                (
                    *start(),
                    rng.choice([-1.0, 1.0], size=(blocks, 3))
                    if j % 2
                    else rng.uniform(-1.0, 1.0, size=(blocks, 3)),
                )
                for j in range(CHUNK)
            ]
        else:
            genes = cast(np.ndarray, parent.genes)  # an "es" case's
            kids = [
                (
                    parent.pos,
                    parent.vel,
                    np.clip(genes + sigma * rng.standard_normal(genes.shape), -1.0, 1.0),
                )
                for _ in range(CHUNK)
            ]
        cases = search.fly([Case(p, v, seq(g), "es", genes=g) for p, v, g in kids])
        cand = worst(cases, key)
        if gen % 4 == 0 or getattr(cand, key) > getattr(parent, key):
            parent = cand
        if best is None or getattr(parent, key) > getattr(best, key):
            best = parent
        gen += 1
    return cast(Case, best)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=100, help="episodes per guidance law")
    ap.add_argument("--generations", type=int, default=12, help="law-worst ES generations")
    ap.add_argument("--es-evals", type=int, default=400, help="es: evaluations per run")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    search = Searcher()
    floor = search.sc.map.h_min_m
    print(
        f"JSBSim {search.prof.name}, scenario {SCENARIO}, n_f = {search.prof.n_f:g} g, "
        f"clamp n_f + {OVER_G:g} = {search.limit_g:g} g, seed {args.seed}"
    )
    print(f"{'method':<16} {'evals':>6} {'max|Nz|':>8} {'max|Ny|':>8}  worst |Nz| case")

    def row(name: str, n: int, w_nz: Case, w_ny: Case, label: str) -> None:
        flag = "  OVER" if w_nz.nz > search.limit_g else ""
        print(f"{name:<16} {n:>6} {w_nz.nz:>8.2f} {w_ny.ny:>8.2f}  {label}{flag}", flush=True)

    for law in LAWS:
        ep = law_episodes(search, law, args.episodes, args.seed)
        before = search.evaluations
        found = es_window(search, ep, rng, args.generations)
        row(
            f"law {law}",
            args.episodes + search.evaluations - before,
            worst([ep, found]),
            worst([ep, found], "ny"),
            f"{ep.label} flown: {ep.nz:.2f} g; {found.label}, searched: {found.nz:.2f} g",
        )
    before = search.evaluations
    found = es_from(search, known_breaks(), rng, args.generations)
    row(
        "known-break",
        search.evaluations - before,
        found,
        found,
        f"{found.label} (8.25 g before the fix), searched: {found.nz:.2f} g",
    )
    for name, cases in (
        ("roll-reversal", roll_reversals()),
        ("roll-around", roll_arounds()),
        ("qbar-pull", qbar_pulls(floor)),
        ("dive", dives(floor)),
    ):
        search.fly(cases)
        row(name, len(cases), worst(cases), worst(cases, "ny"), worst(cases).label)
    for key in ("nz", "ny"):
        search.evaluations = 0
        best = es_random(search, rng, args.es_evals, key, floor)
        row(
            f"es max|{key.capitalize()}|",
            search.evaluations,
            best,
            best,
            f"start {np.linalg.norm(best.vel):.0f} m/s h {best.pos[2]:.0f} m",
        )
    pull = search.fly([Case(*level(300.0, 3000.0), np.tile([0.0, 0.0, 1.0], (8, 1)))])[0]
    print(
        f"sustained full pull 300 m/s 3000 m (normal +1 for 3.2 s, max |Nz|): {pull.nz:.2f} g "
        "(fdm_explorer.studies.nz_envelope: nz over the last 1.2 s)"
    )
    print(f"search took {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
