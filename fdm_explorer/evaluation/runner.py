"""Run policies over many held-out episodes and summarise them (SPEC §7).

The kinematic back end steps all episodes of a chunk as one batch (the vectorised core);
the JSBSim back end runs small chunks of FDMs. The same seed gives the same initial
states, whichever back end flies them.

Episodes nest (SPEC §7): episode ``i`` of ``seed`` draws everything random (its starts,
its target's manoeuvres, a random baseline's actions) from generators of ``(seed, i)``
alone (:mod:`fdm_explorer.sim.streams`), so it is the same episode whatever the episode
count, the chunk and the workers: the first ``k`` episodes of any run are the run of ``k``.

Workers: ``run_episodes(..., workers=N)`` splits the chunks into ``N`` contiguous ranges
flown in ``N`` spawned processes (JSBSim and torch do not survive ``fork``); the results
come back in episode order.
The policy reaches the workers as a :class:`PolicySource` (a baseline by name, a trained
agent by model path). :func:`default_workers`: every core for JSBSim (~0.7 ms per agent
step and FDM), one for the kinematic back end, whose batched numba core flies a whole
chunk of 1024 episodes per call already.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.config.resolve import resolve
from fdm_explorer.envs.parallel import MP_CONTEXT, WorkerError, ignore_sigint, sigint_held
from fdm_explorer.policies.baselines import Policy, make_baseline
from fdm_explorer.sim.engine import TrackingSim
from fdm_explorer.sim.streams import POLICY_STREAM, episode_generators
from fdm_explorer.sim.task import OBS_SIZES

#: Episodes stepped together per back end.
CHUNK = {"kinematic": 1024, "jsbsim": 8}
#: Most worker processes one evaluation may start.
MAX_WORKERS = 256


@dataclass(frozen=True)
class PolicySource:
    """A policy a worker process can build: a baseline ``baseline`` (by name; its own
    draws per episode from ``seed``'s policy streams) or a trained agent (``model``, the
    path of an SB3 SAC zip)."""

    baseline: str | None = None
    model: str | None = None
    seed: int | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        if (self.baseline is None) == (self.model is None):
            raise ValueError(
                "PolicySource needs exactly one of baseline (a name) or model (a path)"
            )

    def check(self, scenario: Scenario, profile: AircraftProfile) -> Policy:
        """Build it once here, before any worker starts (one-line ``ValueError`` for an
        unknown name or a bad model file); returns the policy of the first episode."""
        return self.build(scenario, profile, 0, 1)

    def build(self, scenario: Scenario, profile: AircraftProfile, lo: int, hi: int) -> Policy:
        """The policy flying episodes ``lo .. hi - 1`` (a chunk, one row each)."""
        if self.baseline is not None:
            policy = make_baseline(self.baseline, scenario, profile, seed=self.seed)
            policy.seed_rows(episode_generators(self.seed, lo, hi, POLICY_STREAM))
            return policy
        from fdm_explorer.policies.agents import load_policy

        return load_policy(str(self.model), name=self.name or "sac")


def default_workers(dynamics: str, episodes: int, chunk: int | None = None) -> int:
    """Every core for JSBSim (at most one per chunk), 1 for the kinematic back end and
    inside a daemonic process (a ``multiprocessing.Pool`` worker may start no processes)."""
    if dynamics != "jsbsim" or mp.current_process().daemon:
        return 1
    chunks = -(-episodes // (chunk or CHUNK.get(dynamics, 8)))
    return max(1, min(os.cpu_count() or 1, chunks))


def check_workers(workers: Any, flag: str = "workers") -> int:
    """``workers`` as an int in [1, :data:`MAX_WORKERS`]; one-line ``ValueError`` else."""
    if (
        isinstance(workers, bool)
        or not isinstance(workers, (int, np.integer))
        or not 1 <= workers <= MAX_WORKERS
    ):
        raise ValueError(f"{flag} = {workers!r} must be an integer in [1, {MAX_WORKERS}]")
    return int(workers)


@dataclass
class Trajectory:
    """One episode's time histories (map frame [m], ENU [m/s])."""

    time_s: list[float] = field(default_factory=list)
    ucav_pos_m: list[np.ndarray] = field(default_factory=list)
    target_pos_m: list[np.ndarray] = field(default_factory=list)
    distance_m: list[float] = field(default_factory=list)
    accel_cmd_enu: list[np.ndarray] = field(default_factory=list)
    accel_enu: list[np.ndarray] = field(default_factory=list)
    vel_before_mps: list[np.ndarray] = field(default_factory=list)
    nz: list[float] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items() if isinstance(v, list)}


def initial_states(
    scenario: Scenario, profile: AircraftProfile, episodes: int, seed: int
) -> dict[str, np.ndarray]:
    """The initial UCAV/target states of episodes ``0 .. episodes - 1`` of ``seed``
    (back-end free): what the evaluation flies, each episode from its own generator."""
    sim = TrackingSim(scenario, profile, "kinematic", 1)
    (u_pos, u_vel), (t_pos, t_vel) = sim.draw_starts(episode_generators(seed, 0, episodes))
    return {"ucav_pos": u_pos, "ucav_vel": u_vel, "target_pos": t_pos, "target_vel": t_vel}


def check_policy_fits(policy: Policy, scenario: Scenario, dynamics: str = "kinematic") -> None:
    """One-line ``ValueError`` when a trained agent's observation size is not the one the
    scenario's ``task.observation`` gives (a baseline reads the first 12 values of any)."""
    from fdm_explorer.envs.ids import env_id_for

    want = getattr(policy, "obs_size", None)
    have = OBS_SIZES[scenario.task.observation]
    if want is not None and want != have:
        layout = next((k for k, v in OBS_SIZES.items() if v == want), "?")
        raise ValueError(
            f"agent {getattr(policy, 'name', 'sac')!r} takes {want} observations (task."
            f"observation = {layout!r}) but scenario {scenario.name!r} gives {have} "
            f"({scenario.task.observation!r}): fly it on {env_id_for(dynamics, layout)} "
            f"(--env; in Python, gym.make of that id) or a scenario whose [task] "
            f"observation is {layout!r} (e.g. --scenario "
            f"{'explorer-f16' if layout == 'aircraft' else 'explorer'})"
        )


def _fly_range(
    policy: Policy | PolicySource,
    scenario: Scenario,
    profile: AircraftProfile,
    dynamics: str,
    seed: int,
    lo_range: int,
    hi_range: int,
    chunk: int,
    record: int,
    stream: Any = None,
) -> tuple[list[dict[str, Any]], list[Trajectory]]:
    """Fly the chunks of episodes ``lo_range .. hi_range - 1`` (chunk-aligned); record the
    first ``record`` episodes of the whole run that fall in the range. ``stream`` (a
    :class:`~fdm_explorer.ground.live.LiveStream`, chunks of one episode) is shown each step."""
    results: list[dict[str, Any]] = []
    trajs: list[Trajectory] = []
    agent: Policy | None = None
    for lo in range(lo_range, hi_range, chunk):
        hi = min(lo + chunk, hi_range)
        n = hi - lo
        if not isinstance(policy, PolicySource):
            pol = policy
        elif policy.baseline is not None:
            pol = policy.build(scenario, profile, lo, hi)
        else:  # a trained agent: loaded once per range
            agent = agent or policy.build(scenario, profile, lo, hi)
            pol = agent
        sim = TrackingSim(scenario, profile, dynamics, n)
        obs = sim.reset(episode_generators(seed, lo, hi))
        rec = [Trajectory() for _ in range(max(0, min(record - lo, n)))]
        done: dict[int, dict[str, Any]] = {}
        try:
            if stream is not None:
                stream.begin_episode(sim, lo)
            while len(done) < n:
                action = pol.act(obs)
                vel_before = sim.ucav.vel_mps.copy() if rec else None
                res = sim.step(action)
                if stream is not None:
                    stream.after_step(sim)
                for j, tr in enumerate(rec):
                    if j in done:
                        continue
                    tr.time_s.append(float(sim.step_count[j] * sim.tau_s))
                    tr.ucav_pos_m.append(sim.ucav.pos_m[j].copy())
                    tr.target_pos_m.append(sim.target.pos_m[j].copy())
                    tr.distance_m.append(float(res.distance_m[j]))
                    tr.accel_cmd_enu.append(res.accel_cmd_enu[j].copy())
                    tr.accel_enu.append(sim.ucav.acc_mps2[j].copy())
                    tr.vel_before_mps.append(vel_before[j])  # type: ignore[index]
                    tr.nz.append(float(sim.ucav.nz[j]))
                for i, m in res.episode_metrics.items():
                    done.setdefault(i, m)
                obs = res.obs
            if stream is not None:
                stream.end_episode(done[0])
        finally:
            close = getattr(sim.ucav, "close", None)
            if close is not None:
                close()
        results.extend(done[i] for i in range(n))
        for j, tr in enumerate(rec):
            tr.metrics = done[j]
        trajs.extend(rec)
    return results, trajs


def split_ranges(episodes: int, chunk: int, workers: int) -> list[tuple[int, int]]:
    """``workers`` (at most one per chunk) contiguous, chunk-aligned episode ranges
    ``(lo, hi)`` covering ``0 .. episodes - 1``, as even as whole chunks allow."""
    chunks = -(-episodes // chunk)
    k = max(1, min(workers, chunks))
    bounds = [round(i * chunks / k) for i in range(k + 1)]
    return [(bounds[i] * chunk, min(bounds[i + 1] * chunk, episodes)) for i in range(k)]


def _worker_main(conn: Connection, args: tuple[Any, ...]) -> None:
    """A worker process: fly its range, send ``("ok", results, trajs)`` or
    ``("error", one line)``. Ctrl-C is the parent's to handle (it ends the workers)."""
    ignore_sigint()
    try:
        policy = args[0]
        if isinstance(policy, PolicySource) and policy.model is not None:
            from fdm_explorer.policies.agents import set_torch_threads

            set_torch_threads(1)  # one process per core already
        conn.send(("ok", *_fly_range(*args)))
    except BaseException as exc:  # noqa: BLE001 (reported to the parent, one line)
        text = " ".join(str(exc).split())
        conn.send(("error", f"{type(exc).__name__}: {text}"))
    finally:
        conn.close()


def _run_workers(
    tasks: list[tuple[Any, ...]], ranges: list[tuple[int, int]]
) -> list[tuple[list[dict[str, Any]], list[Trajectory]]]:
    """Run one spawned process per task; their results in task order. The first failure
    (or Ctrl-C in the parent) terminates the others and raises :class:`WorkerError`
    (``KeyboardInterrupt``)."""
    ctx = mp.get_context(MP_CONTEXT)
    procs: list[Any] = []
    conns: dict[Connection, int] = {}
    out: dict[int, tuple[list[dict[str, Any]], list[Trajectory]]] = {}
    try:
        for k, task in enumerate(tasks):
            parent, child = ctx.Pipe(duplex=False)
            p = ctx.Process(
                target=_worker_main, args=(child, task), daemon=True, name=f"fdm-explorer-eval-{k}"
            )
            with sigint_held():
                p.start()
                procs.append(p)
                conns[parent] = k
            child.close()
        while conns:
            for c in wait(list(conns)):
                k = conns.pop(c)  # type: ignore[call-overload]
                lo, hi = ranges[k]
                what = f"evaluation worker {k + 1} of {len(tasks)} (episodes {lo}-{hi - 1})"
                try:
                    msg = c.recv()  # type: ignore[call-arg, union-attr]
                except EOFError:
                    procs[k].join(5.0)
                    raise WorkerError(f"{what} died (exit code {procs[k].exitcode})") from None
                finally:
                    c.close()  # type: ignore[union-attr]
                if msg[0] != "ok":
                    raise WorkerError(f"{what} failed: {msg[1]}")
                out[k] = (msg[1], msg[2])  # type: ignore[assignment]
    finally:
        for p in procs:
            if p.is_alive() and len(out) < len(tasks):
                p.terminate()
        for p in procs:
            p.join(10.0)
            if p.is_alive():
                p.kill()
                p.join()
        for c in conns:
            c.close()
    return [out[k] for k in range(len(tasks))]


def run_episodes(
    policy: Policy | PolicySource,
    scenario: Scenario,
    profile: AircraftProfile,
    dynamics: str,
    episodes: int,
    seed: int,
    *,
    record: int = 0,
    chunk: int | None = None,
    workers: int = 1,
    stream: Any = None,
) -> tuple[list[dict[str, Any]], list[Trajectory]]:
    """Fly ``episodes`` episodes; returns their metrics and the trajectories of the first
    ``record`` of them. ``chunk`` episodes are stepped together (default per back end).

    ``workers`` > 1 flies contiguous chunk-aligned ranges in that many spawned processes
    (at most one per chunk); ``policy`` must then be a :class:`PolicySource`. A
    :class:`PolicySource` gives the same episodes whatever ``workers``; it is checked
    here before any worker starts.

    ``stream`` (a :class:`~fdm_explorer.ground.live.LiveStream`): the episodes are flown live,
    one at a time in this process (``chunk`` 1, one worker), and shown to the stream's
    ground tools. Episode ``i`` is the same in every run of ``seed`` (module docstring)."""
    workers = check_workers(workers)
    if stream is not None:
        chunk, workers = 1, 1
    chunk = chunk or CHUNK.get(dynamics, 8)
    ranges = split_ranges(episodes, chunk, workers)
    if isinstance(policy, PolicySource):
        built = policy.check(scenario, profile)
        check_policy_fits(built, scenario, dynamics)
        if len(ranges) == 1 and policy.model is not None:
            policy = built  # in-process: the agent checked is the agent flown
    else:
        check_policy_fits(policy, scenario, dynamics)
    if not isinstance(policy, PolicySource) and len(ranges) > 1:
        raise ValueError(
            f"workers = {workers} needs a PolicySource (a baseline name or a "
            f"model path) that each process can build, not a "
            f"{type(policy).__name__} object"
        )
    if len(ranges) > 1 and mp.current_process().daemon:
        raise ValueError(
            f"workers = {workers}: this is a daemonic worker process, which may "
            "start no processes: use workers = 1"
        )
    if len(ranges) == 1:
        return _fly_range(
            policy, scenario, profile, dynamics, seed, 0, episodes, chunk, record, stream
        )
    tasks = [
        (policy, scenario, profile, dynamics, seed, lo, hi, chunk, record) for lo, hi in ranges
    ]
    results: list[dict[str, Any]] = []
    trajs: list[Trajectory] = []
    for eps, trs in _run_workers(tasks, ranges):
        results.extend(eps)
        trajs.extend(trs)
    return results, trajs


def evaluate(
    policy_name: str,
    *,
    dynamics: str = "kinematic",
    level: int | None = None,
    target: str | None = None,
    episodes: int = 100,
    seed: int = 0,
    scenario: str | Scenario = "explorer",
    aircraft: str | None = None,
    tau: float | None = None,
    boundary: str | None = None,
    policy: Policy | None = None,
    model: str | None = None,
    workers: int | None = None,
    stream: Any = None,
    keep_episodes: bool = False,
) -> dict[str, Any]:
    """Evaluate a baseline (by name), a trained agent (``model``, the path of its zip,
    loaded in each worker) or a given ``policy`` object (flown in this process) and
    return the summary dict.

    ``level``, ``target``, ``tau`` and ``boundary`` of ``None`` keep the scenario's (see
    :func:`~fdm_explorer.config.build_scenario`). ``workers``: processes flying the episodes
    (None: :func:`default_workers`; a ``policy`` object always flies in this process).
    The summary records what was flown: ``scenario``, ``dynamics``, ``aircraft``,
    ``level``, ``tau_s``, ``target``, ``boundary`` (the map rule actually used), ``seed``
    and ``workers`` (the processes used). ``stream``: flown live (see
    :func:`run_episodes`), in this process. ``keep_episodes``: the summary also holds
    ``per_episode``, every episode's metrics in episode order
    (:mod:`fdm_explorer.evaluation.per_episode` writes them as CSV).
    """
    from fdm_explorer.sim.metrics import summarize

    sc, prof = resolve(dynamics, level, target, tau, aircraft, scenario, boundary)
    source: Policy | PolicySource
    if policy is not None:
        source = policy
        if workers not in (None, 1):
            raise ValueError(
                f"workers = {workers!r}: a policy object flies in this process "
                "(give a baseline name or a model path for more workers)"
            )
        workers = 1
    elif model is not None:
        source = PolicySource(model=str(model), name=policy_name)
    else:
        source = PolicySource(baseline=policy_name, seed=seed)
    chunk = 1 if stream is not None else CHUNK.get(dynamics, 8)
    if stream is not None:
        workers = 1
    if workers is None:
        workers = default_workers(dynamics, episodes, chunk)
    workers = check_workers(workers)
    used = len(split_ranges(episodes, chunk, workers))
    eps, _ = run_episodes(
        source, sc, prof, dynamics, episodes, seed, workers=workers, stream=stream
    )
    summary = summarize(eps)
    summary.update(
        {
            "policy": policy_name,
            "scenario": sc.name,
            "dynamics": dynamics,
            "level": sc.episode.level,
            "tau_s": sc.episode.cycle_s,
            "target": sc.target.model,
            "boundary": sc.map.boundary,
            "seed": seed,
            "aircraft": prof.name,
            "workers": used,
        }
    )
    if keep_episodes:
        summary["per_episode"] = eps
    return summary


def fly_target_alone(
    scenario: str | Scenario, target: str, episodes: int, seed: int, level: int = 3
) -> dict[str, np.ndarray]:
    """The target model ``target`` flown alone for one episode from each of the
    evaluation's starts of ``seed`` (what ``evaluate --seed`` flies): per cycle (rows)
    and episode (columns) the distance to the nearest map face [m], the perpendicular
    specific force of the cycle flown [g] (lateral and normal, gravity included; all of
    it where the target had stopped) and the speed [m/s]; ``n_f`` is the target's limit.
    (``scripts/target_faces.py`` reports these; the tests hold the targets to them.)"""
    from fdm_explorer.config import G_MPS2

    sc, prof = resolve("kinematic", level=level, target=target, scenario=scenario)
    sim = TrackingSim(sc, prof, "kinematic", episodes)
    sim.reset(episode_generators(seed, 0, episodes))
    m, tg = sc.map, sim.target
    near, force, speed = [], [], []
    for step in range(sc.episode.max_steps):
        v0 = tg.vel_mps.copy()
        tg.step(np.full(episodes, step * sim.tau_s), sim.ucav.pos_m)
        p = tg.pos_m
        near.append(
            np.column_stack(
                [
                    m.half_width_m - np.abs(p[:, 0]),
                    m.half_width_m - np.abs(p[:, 1]),
                    p[:, 2] - m.h_min_m,
                    m.h_max_m - p[:, 2],
                ]
            ).min(axis=1)
        )
        f = tg.dyn.acc_mps2 + [0.0, 0.0, G_MPS2]
        s0 = np.linalg.norm(v0, axis=1, keepdims=True)
        u = np.divide(v0, s0, out=np.zeros_like(v0), where=s0 > 1.0)
        perp = f - np.sum(f * u, axis=1, keepdims=True) * u
        force.append(np.linalg.norm(perp, axis=1) / G_MPS2)
        speed.append(np.linalg.norm(tg.vel_mps, axis=1))
    return {
        "near_m": np.array(near),
        "force_g": np.array(force),
        "speed_mps": np.array(speed),
        "n_f": np.float64(sc.target.n_f),  # type: ignore[dict-item]
    }
