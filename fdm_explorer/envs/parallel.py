"""The native vector env split over worker processes (JSBSim training on every core).

:class:`ParallelVectorEnv` holds ``num_envs`` sub-environments as ``workers`` spawned
processes, each stepping one :class:`~fdm_explorer.envs.vector.ExplorerVectorEnv` of its
share behind a pipe, as SB3's ``SubprocVecEnv`` does. It has ExplorerVectorEnv's SAME_STEP
interface, the workers' arrays concatenated in order, so
:class:`~fdm_explorer.learning.vec_env.SB3VecEnv` steps it unchanged. ``reset(seed=s)``
seeds sub-environment ``j`` with ``s + j`` whatever the workers (:func:`worker_seed`).
:meth:`~ParallelVectorEnv.step_send` and :meth:`~ParallelVectorEnv.step_recv` split a step,
so this process can work while the workers fly it. Worth it for JSBSim, not for the
kinematic back end (docs/benchmarks.md)."""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection
from typing import Any, Final

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

#: How worker processes start: 'spawn' (JSBSim and torch do not survive ``fork``).
MP_CONTEXT: Final = "spawn"
#: Seconds to wait for a worker to stop on close() before it is killed.
JOIN_TIMEOUT_S = 10.0
#: Seconds to wait for a worker to answer one command (building an FDM takes ~0.1 s each).
REPLY_TIMEOUT_S = 600.0

_MASKED = ("episode_metrics", "final_obs")


class WorkerError(RuntimeError):
    """A worker process failed or died (one line, naming it)."""


@contextmanager
def sigint_held() -> Iterator[None]:
    """Hold Ctrl-C while worker processes start: a SIGINT that lands meanwhile is raised as
    ``KeyboardInterrupt`` once the block is done (not lost, and not inside ``start()``,
    which would leave a started process unrecorded). SIGINT is also blocked in this
    thread, so the workers start with it blocked (a mask survives fork and exec) until
    :func:`ignore_sigint`: a Ctrl-C is the parent's to handle, which ends the workers.
    Only in the main thread; a SIGINT already ignored stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    old = signal.getsignal(signal.SIGINT)
    if old is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    blocks = hasattr(signal, "pthread_sigmask")
    if blocks:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if blocks:  # a SIGINT pending here reaches the holding handler now
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, old if old is not None else signal.SIG_DFL)
    if held:
        raise KeyboardInterrupt


def ignore_sigint() -> None:
    """In a worker: ignore Ctrl-C from now on (the parent handles it) and unblock it
    (:func:`sigint_held` started the worker with it blocked)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def worker_seed(seed: int | list[int] | None, lo: int, hi: int) -> Any:
    """The seed of the worker holding sub-environments ``lo .. hi - 1`` for
    ``reset(seed=seed)``: ``seed + lo`` (its sub-environment ``j`` gets ``seed + lo + j``,
    Gymnasium's rule over the whole batch), the slice of a list of seeds, None for None."""
    if seed is None:
        return None
    if isinstance(seed, (list, tuple)):
        return list(seed[lo:hi])
    return seed + lo


def split_envs(num_envs: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous sub-environment ranges ``(lo, hi)`` of each worker, as even as possible."""
    bounds = [round(i * num_envs / workers) for i in range(workers + 1)]
    return [(bounds[i], bounds[i + 1]) for i in range(workers)]


def _worker(conn: Connection, num_envs: int, env_kwargs: dict[str, Any]) -> None:
    """A worker process: build its ExplorerVectorEnv, then answer commands until close."""
    ignore_sigint()  # Ctrl-C is the parent's to handle
    env = None
    try:
        from fdm_explorer.envs.vector import ExplorerVectorEnv

        env = ExplorerVectorEnv(
            num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs
        )
        conn.send(("ok", None))
        step_cpu_s = 0.0  # CPU time in env.step (benchmarks: "step_cpu")
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                c0 = time.process_time()
                out: Any = env.step(arg)
                step_cpu_s += time.process_time() - c0
            elif cmd == "step_cpu":
                out = step_cpu_s
            elif cmd == "reset":
                seed, options = arg
                out = env.reset(seed=seed, options=options)
            elif cmd == "observe":
                out = (
                    env.sim.task.observe(
                        env.sim.ucav.pos_m,
                        env.sim.ucav.vel_mps,
                        env.sim.target.pos_m,
                        env.sim.target.vel_mps,
                    )[0].copy(),
                    {"distance_m": env._distance_m()},
                )
            elif cmd == "get_rng_state":
                out = env.get_rng_state()
            elif cmd == "set_rng_state":
                env.set_rng_state(arg)
                out = None
            elif cmd == "close":
                break
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", out))
    except (EOFError, KeyboardInterrupt):
        pass
    except BaseException as exc:  # noqa: BLE001 (reported to the parent, one line)
        try:
            conn.send(("error", (type(exc).__name__, " ".join(str(exc).split()))))
        except (OSError, ValueError):
            pass
    finally:
        if env is not None:
            env.close()
        conn.close()


class ParallelVectorEnv:
    """``num_envs`` Explorer episodes stepped by ``workers`` processes (SAME_STEP
    autoreset); ``env_kwargs`` are ExplorerVectorEnv's (dynamics, level, scenario...)."""

    autoreset_mode = AutoresetMode.SAME_STEP
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    render_mode = None

    def __init__(self, num_envs: int, workers: int = 2, **env_kwargs: Any) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1")
        if (
            isinstance(workers, bool)
            or not isinstance(workers, (int, np.integer))
            or not 1 <= workers <= num_envs
        ):
            raise ValueError(
                f"workers = {workers!r} must be an integer in [1, {num_envs}] (num_envs {num_envs})"
            )
        if mp.current_process().daemon:
            raise ValueError(
                f"workers = {workers}: this is a daemonic worker process (e.g. "
                "of reproduce --jobs), which may start no processes: use 1 "
                "(and collection serial: the envs in this process)"
            )
        mode = env_kwargs.pop("autoreset_mode", AutoresetMode.SAME_STEP)
        if AutoresetMode(mode) != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"ParallelVectorEnv supports autoreset_mode SAME_STEP only, got {mode}"
            )
        from fdm_explorer.envs.vector import ExplorerVectorEnv

        # built here too: bad options fail in this process, and the spaces come from it
        probe = ExplorerVectorEnv(num_envs=1, **env_kwargs)
        probe.close()
        self.num_envs = int(num_envs)
        self.workers = int(workers)
        self.ranges = split_envs(self.num_envs, self.workers)
        self.single_observation_space = probe.single_observation_space
        self.single_action_space = probe.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space: spaces.Space[Any] = batch_space(self.single_action_space, self.num_envs)
        self.scenario, self.profile = probe.scenario, probe.profile
        self.closed = False
        self._in_flight = False  # step_send done, step_recv not yet
        ctx = mp.get_context(MP_CONTEXT)
        self._conns: list[Connection] = []
        self._procs: list[Any] = []
        try:
            for k, (lo, hi) in enumerate(self.ranges):
                parent, child = ctx.Pipe()
                p = ctx.Process(
                    target=_worker,
                    args=(child, hi - lo, env_kwargs),
                    daemon=True,
                    name=f"fdm-explorer-env-{k}",
                )
                with sigint_held():
                    p.start()
                    self._conns.append(parent)
                    self._procs.append(p)
                child.close()
            self._gather(range(self.workers))
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------- plumbing

    def _what(self, k: int) -> str:
        lo, hi = self.ranges[k]
        return f"env worker {k + 1} of {self.workers} (sub-environments {lo}-{hi - 1})"

    def _gather(self, ks: Any) -> list[Any]:
        """The replies of workers ``ks`` in order; a failure closes every worker."""
        out = []
        for k in ks:
            conn = self._conns[k]
            try:
                if not conn.poll(REPLY_TIMEOUT_S):
                    raise WorkerError(f"{self._what(k)} did not answer in {REPLY_TIMEOUT_S:g} s")
                status, value = conn.recv()
            except (EOFError, OSError):
                self._procs[k].join(1.0)
                err = WorkerError(f"{self._what(k)} died (exit code {self._procs[k].exitcode})")
                self.close()
                raise err from None
            except BaseException:
                self.close()
                raise
            if status != "ok":
                name, text = value
                self.close()
                if name == "ValueError":  # bad input, as the in-process env says it
                    raise ValueError(text)
                raise WorkerError(f"{self._what(k)} failed: {name}: {text}")
            out.append(value)
        return out

    def _send(self, k: int, cmd: str, arg: Any = None) -> None:
        if self.closed:
            raise RuntimeError("ParallelVectorEnv is closed")
        try:
            self._conns[k].send((cmd, arg))
        except (BrokenPipeError, OSError):
            self._procs[k].join(1.0)
            err = WorkerError(f"{self._what(k)} died (exit code {self._procs[k].exitcode})")
            self.close()
            raise err from None

    # ---------------------------------------------------------------- env API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start new episodes (all, or ``options["reset_mask"]``); sub-environment ``j`` is
        seeded ``seed + j`` whatever the workers (:func:`worker_seed`). ``ucav_state`` /
        ``target_state`` rows are ``(n, 3)`` (split by sub-environment) or ``(k, 3)`` for
        the reset ones in order.
        A worker none of whose sub-environments resets keeps flying (and its seed)."""
        from fdm_explorer.envs.vector import VECTOR_RESET_OPTIONS
        from fdm_explorer.sim.engine import check_option_keys

        opts = check_option_keys(options, VECTOR_RESET_OPTIONS)
        mask = opts.pop("reset_mask", None)
        if mask is not None and not (
            isinstance(mask, np.ndarray)
            and mask.dtype == np.bool_
            and mask.shape == (self.num_envs,)
            and mask.any()
        ):
            raise ValueError(
                f"reset option 'reset_mask' must be a numpy bool array of shape "
                f"({self.num_envs},) with at least one True"
            )
        states = {}
        for key, value in opts.items():
            if not (isinstance(value, tuple | list) and len(value) == 2):
                raise ValueError(f"reset option {key!r} must be a (pos_m, vel_mps) pair")
            states[key] = tuple(np.asarray(v, dtype=float) for v in value)
        k_reset = self.num_envs if mask is None else int(mask.sum())
        sent = []
        row = 0  # next row of (k, 3) states
        for k, (lo, hi) in enumerate(self.ranges):
            part = None if mask is None else mask[lo:hi]
            if part is not None and not part.any():
                self._send(k, "observe")
                sent.append(k)
                continue
            n_k = hi - lo if part is None else int(part.sum())
            sub: dict[str, Any] = {} if part is None or part.all() else {"reset_mask": part}
            for key, (pos, vel) in states.items():
                if pos.shape[:1] == (self.num_envs,) and self.num_envs != k_reset:
                    sub[key] = (pos[lo:hi], vel[lo:hi])
                elif pos.shape[:1] == (k_reset,):
                    sub[key] = (pos[row : row + n_k], vel[row : row + n_k])
                else:
                    raise ValueError(
                        f"reset option {key!r} arrays must have {self.num_envs} "
                        f"or {k_reset} rows, got shape {pos.shape}"
                    )
            row += n_k
            self._send(k, "reset", (worker_seed(seed, lo, hi), sub or None))
            sent.append(k)
        replies = self._gather(sent)
        obs = np.concatenate([r[0] for r in replies])
        return obs, {"distance_m": np.concatenate([r[1]["distance_m"] for r in replies])}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every sub-environment one cycle (``actions`` (n, 3)), SAME_STEP
        autoreset; the workers' results concatenated (see the module docstring)."""
        self.step_send(actions)
        return self.step_recv()

    def step_send(self, actions: np.ndarray) -> None:
        """Hand the workers their actions and return at once: they step while this
        process works (:meth:`step_recv` collects the results)."""
        a = np.asarray(actions)
        if a.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        if self._in_flight:
            raise RuntimeError("ParallelVectorEnv.step_send: a step is already in flight")
        for k, (lo, hi) in enumerate(self.ranges):
            self._send(k, "step", a[lo:hi])
        self._in_flight = True

    def step_recv(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The results of the step :meth:`step_send` started (waiting for them)."""
        if not self._in_flight:
            raise RuntimeError("ParallelVectorEnv.step_recv called without step_send")
        self._in_flight = False
        replies = self._gather(range(self.workers))
        obs, reward, terminated, truncated = (
            np.concatenate([r[i] for r in replies]) for i in range(4)
        )
        infos: dict[str, Any] = {}
        for key in replies[0][4]:
            if key in _MASKED or key.lstrip("_") in _MASKED:
                continue
            infos[key] = np.concatenate([r[4][key] for r in replies])
        for key in _MASKED:
            if any(key in r[4] for r in replies):
                values = np.empty(self.num_envs, dtype=object)
                have = np.zeros(self.num_envs, dtype=bool)
                for (lo, hi), r in zip(self.ranges, replies, strict=True):
                    if key in r[4]:
                        values[lo:hi] = r[4][key]
                        have[lo:hi] = r[4]["_" + key]
                infos[key], infos["_" + key] = values, have
        return obs, reward, terminated, truncated, infos

    def step_cpu_s(self) -> list[float]:
        """Each worker's CPU seconds in its env steps so far (benchmarks)."""
        for k in range(self.workers):
            self._send(k, "step_cpu")
        return self._gather(range(self.workers))

    def get_rng_state(self) -> list[Any]:
        """Each sub-environment's random-generator state, in order (for checkpoints; the
        same layout as :meth:`ExplorerVectorEnv.get_rng_state`, whatever the workers)."""
        for k in range(self.workers):
            self._send(k, "get_rng_state")
        return [st for part in self._gather(range(self.workers)) for st in part]

    def set_rng_state(self, states: list[Any]) -> None:
        """Restore :meth:`get_rng_state`; one-line ``ValueError`` for another layout."""
        from fdm_explorer.sim.streams import check_row_states

        check_row_states(states, self.num_envs)
        for k, (lo, hi) in enumerate(self.ranges):
            self._send(k, "set_rng_state", states[lo:hi])
        self._gather(range(self.workers))

    def close(self, **kwargs: Any) -> None:
        """Stop and join the workers (killed if they do not stop in time); idempotent."""
        if self.closed:
            return
        self.closed = True
        for conn in self._conns:
            try:
                if self._in_flight and conn.poll(JOIN_TIMEOUT_S):
                    conn.recv()  # a step's reply nobody will read: out of the pipe
                conn.send(("close", None))
            except (BrokenPipeError, EOFError, OSError):  # a worker gone: nothing to drain
                pass
        for p in self._procs:
            p.join(JOIN_TIMEOUT_S)
            if p.is_alive():
                p.kill()
                p.join()
        for conn in self._conns:
            conn.close()

    def __del__(self) -> None:
        if not getattr(self, "closed", True):
            self.close()
