"""One tracking simulation of ``n`` concurrent episodes: dynamics + target + task.

This is the engine under the Gymnasium environment (``n = 1``) and the batched
evaluation (``n`` = many episodes at once, kinematic back end). Data flows one way:
action -> command layer -> UCAV dynamics; target behaviour -> target dynamics; both
states -> observation, reward, termination, metrics.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, MapConfig, Scenario, check_fits
from fdm_explorer.core.command import AccelerationCommand, validate_action
from fdm_explorer.core.jit import kernel
from fdm_explorer.dynamics import TERMINATION_WORDS, Dynamics, Status, make_dynamics
from fdm_explorer.dynamics.base import ResetNeeded, check_mask
from fdm_explorer.dynamics.kinematic import SPEED_RTOL
from fdm_explorer.sim.metrics import EpisodeStats
from fdm_explorer.sim.streams import row_generators
from fdm_explorer.sim.targets import Target
from fdm_explorer.sim.task import TrackingTask

#: A target start speed within this relative error of the target's speed is accepted (a
#: float32 vector of the right norm is within ~1e-7) and rescaled to it exactly.
TARGET_SPEED_RTOL = 1e-6

#: ``reset(options=...)`` keys of both environments (the vector env adds ``reset_mask``).
STATE_OPTIONS = ("ucav_state", "target_state")

#: A start state: ``(pos_m, vel_mps)``, map frame position [m] and ENU velocity [m/s].
State = tuple[np.ndarray, np.ndarray]


def check_option_keys(
    options: Mapping[str, Any] | None, allowed: tuple[str, ...] = STATE_OPTIONS
) -> dict[str, Any]:
    """``reset(options=...)`` as a new dict (the caller's is not changed); one-line
    ``ValueError`` for a non-mapping or an unknown key, naming the allowed keys."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(
            f"reset options = {options!r} must be a dict with keys {', '.join(allowed)}"
        )
    unknown = [key for key in options if key not in allowed]
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r} (allowed: {', '.join(allowed)})")
    return dict(options)


def _fmt(row: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:g}" for x in row) + ")"


def check_state(
    name: str, state: Any, n: int, mask: np.ndarray | None, map_cfg: MapConfig
) -> State:
    """Validate the start state option ``name`` = ``(pos_m, vel_mps)`` of a reset of the
    episodes ``mask`` (``(n,)`` bool, all when None) and return it as two ``(k, 3)``
    float arrays (k reset episodes).

    Each array is ``(n, 3)`` (rows outside the mask ignored), ``(k, 3)`` (the reset
    episodes in order) or, when ``k == 1``, ``(3,)``. Values must be finite and positions
    in the map: ``|x|, |y| <= half_width_m``, ``h_min_m <= h <= h_max_m`` (faces
    inclusive). Anything else: a one-line ``ValueError`` naming the option, the value and
    what is allowed.
    """
    k = n if mask is None else int(np.count_nonzero(mask))
    if not (isinstance(state, (tuple, list)) and len(state) == 2):
        raise ValueError(f"reset option {name!r} = {state!r} must be a pair (pos_m, vel_mps)")
    rows = np.arange(n) if mask is None else np.flatnonzero(mask)
    shapes = [(n, 3), (k, 3)] + ([(3,)] if k == 1 else [])
    allowed = " or ".join(str(sh) for sh in dict.fromkeys(shapes))
    out = []
    for part, raw in zip(("pos_m", "vel_mps"), state, strict=True):
        try:
            arr = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"reset option {name!r}: {part} = {raw!r} is not an array of "
                f"numbers of shape {allowed}"
            ) from None
        if arr.shape not in shapes:
            raise ValueError(
                f"reset option {name!r}: {part} has shape {arr.shape}, expected {allowed}"
            )
        arr = arr.reshape(-1, 3)
        if arr.shape[0] != k:  # (n, 3) with a mask of fewer rows
            arr = arr[mask]
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"reset option {name!r}: {part} of episode {int(rows[j])} = "
                f"{_fmt(arr[j])} must be finite"
            )
        out.append(arr)
    pos = out[0]
    hw, h_lo, h_hi = map_cfg.half_width_m, map_cfg.h_min_m, map_cfg.h_max_m
    outside = (
        (np.abs(pos[:, 0]) > hw)
        | (np.abs(pos[:, 1]) > hw)
        | (pos[:, 2] < h_lo)
        | (pos[:, 2] > h_hi)
    )
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"reset option {name!r}: pos_m of episode {int(rows[j])} = "
            f"{_fmt(pos[j])} is outside the map (x, y in [{-hw:g}, {hw:g}] m, "
            f"h in [{h_lo:g}, {h_hi:g}] m)"
        )
    return out[0], out[1]


@dataclass
class StepResult:
    """What one batched step returns; arrays have a leading axis ``n``."""

    obs: np.ndarray  # (n, obs_size) float32
    reward: np.ndarray  # (n,)
    terminated: np.ndarray  # (n,) bool
    truncated: np.ndarray  # (n,) bool
    distance_m: np.ndarray  # (n,)
    accel_cmd_enu: np.ndarray  # (n, 3) commanded acceleration [m/s^2]
    episode_metrics: dict[int, dict[str, Any]]  # finished episode index -> metrics


class TrackingSim:
    """``n`` UCAV-target episodes advanced together by :meth:`step`."""

    def __init__(
        self,
        scenario: Scenario,
        profile: AircraftProfile,
        dynamics: str,
        n: int,
        *,
        dynamics_obj: Dynamics | None = None,
    ) -> None:
        self.scenario = scenario
        self.profile = profile
        self.dynamics_name = dynamics
        self.n = n
        check_fits(scenario, profile)  # (every environment and evaluation builds one)
        ep = scenario.episode
        self.tau_s = ep.cycle_s
        self.max_steps = ep.max_steps
        self.ucav = dynamics_obj or make_dynamics(dynamics, n, scenario, profile)
        self.command = AccelerationCommand(profile.n_f, profile.n_g)
        self.target = Target(scenario.target, n, self.tau_s, scenario.map)
        self.task = TrackingTask(
            scenario.map,
            v_max_mps=profile.v_max_mps,
            target_speed_mps=self.target.speed_mps,
            capture_distance_m=ep.capture_distance_m,
            tau_s=self.tau_s,
            n=n,
            options=scenario.task,
            n_f=profile.n_f,
            n_g=profile.n_g,
            v_min_mps=profile.v_min_mps,
        )
        self.terminal_penalty = scenario.task.terminal_penalty
        self.last_action = np.zeros((n, 3))  # the action of the last step (0 after a reset)
        self.stats = EpisodeStats(n, ep.capture_distance_m, self.tau_s, ep.success_hold_ratio)
        self.check_map = not (scenario.map.boundary == "clip" and self.ucav.can_clip)
        self.step_count = np.zeros(n, dtype=np.int64)
        self._started = np.zeros(n, dtype=bool)  # reset at least once (step guard)
        self._all_started = False
        #: each row's random generator (sim.streams): None until its first reset
        self.rngs: list[np.random.Generator | None] = [None] * n

    # ---------------------------------------------------------------- reset

    def draw_starts(self, gens: list[np.random.Generator]) -> tuple[State, State]:
        """The starts of ``len(gens)`` episodes, each from its own generator, in a fixed
        order: the UCAV's five uniform draws (x, y, h, heading, flight path), then the
        target's five; the target's at its speed, then its model's own start rule
        (``random-aircraft``: room to turn). Returns ``((pos, vel), (pos, vel))``."""
        k = len(gens)
        u = np.empty((k, 5))
        t = np.empty((k, 5))
        for j, g in enumerate(gens):
            u[j] = g.random(5)
            t[j] = g.random(5)
        ucav = self._start_from(u, self.profile.start_speed_mps)
        return ucav, self.target.start_states(*self._start_from(t, self.target.speed_mps))

    def _start_from(self, u: np.ndarray, speed_mps: float) -> State:
        """Positions in the map (off the faces by the spawn margin) and velocities of
        ``speed_mps`` with a heading and a flight path within the limit, from uniform
        draws ``u`` (k, 5) in [0, 1) (each ``lo + (hi - lo) u``, numpy's ``uniform``)."""
        m = self.scenario.map
        mg = m.spawn_margin_m
        k = u.shape[0]
        pos = np.empty((k, 3))
        lo, hi = -m.half_width_m + mg, m.half_width_m - mg
        pos[:, :2] = lo + (hi - lo) * u[:, :2]
        pos[:, 2] = (m.h_min_m + mg) + ((m.h_max_m - mg) - (m.h_min_m + mg)) * u[:, 2]
        heading = -np.pi + (2.0 * np.pi) * u[:, 3]
        gmax = np.radians(self.scenario.episode.initial_flight_path_max_deg)
        gamma = -gmax + (2.0 * gmax) * u[:, 4]
        vel = speed_mps * np.stack(
            [np.cos(gamma) * np.cos(heading), np.cos(gamma) * np.sin(heading), np.sin(gamma)],
            axis=1,
        )
        return pos, vel

    def check_reset(
        self, mask: np.ndarray | None = None, *, ucav_state: Any = None, target_state: Any = None
    ) -> tuple[np.ndarray | None, State | None, State | None]:
        """Validate the arguments of :meth:`reset` without changing anything; returns them
        normalised: ``(mask, ucav_state, target_state)`` with ``(k, 3)`` arrays.

        ``mask``: ``(n,)`` bool or None. States: see :func:`check_state`; the UCAV's are
        also checked against the back end's start envelope (``check_start``, JSBSim).
        One-line ``ValueError`` naming the option, the value and what is allowed.
        """
        mask = check_mask(mask, self.n)
        m = self.scenario.map
        u = None if ucav_state is None else check_state("ucav_state", ucav_state, self.n, mask, m)
        t = (
            None
            if target_state is None
            else check_state("target_state", target_state, self.n, mask, m)
        )
        rows = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        check_start = getattr(self.ucav, "check_start", None)
        if u is not None and check_start is not None:
            try:
                check_start(u[0], u[1], rows)
            except ValueError as exc:
                raise ValueError(f"reset option 'ucav_state': {exc}") from None
        if t is not None:  # a target holds its speed: another start speed would be replaced
            speed = np.linalg.norm(t[1], axis=1)
            want = self.target.speed_mps
            off = np.abs(speed - want)
            bad = np.flatnonzero(off > TARGET_SPEED_RTOL * want)
            if bad.size:
                j = int(bad[0])
                raise ValueError(
                    f"reset option 'target_state': vel_mps of episode "
                    f"{int(rows[j])} has speed {speed[j]:.9g} m/s, but the "
                    f"{self.target.model!r} target flies at {want:g} m/s "
                    f"(scenario target speed; accepted within a relative "
                    f"{TARGET_SPEED_RTOL:g}, then rescaled to it)"
                )
            near = off > SPEED_RTOL * want  # e.g. float32 arithmetic: onto the exact speed
            if near.any():
                vel = t[1].copy()
                vel[near] *= (want / speed[near])[:, None]
                t = (t[0], vel)
        return mask, u, t

    def reset(
        self,
        rng: Any = None,
        mask: np.ndarray | None = None,
        *,
        ucav_state: State | None = None,
        target_state: State | None = None,
    ) -> np.ndarray:
        """Start new episodes for ``mask`` (all when None); returns the ``(n, 12)`` observation.

        ``rng``: the reset rows' random generators (:mod:`fdm_explorer.sim.streams`): a
        sequence of one per reset row, or one generator whose spawned children they get;
        None keeps each row's own (a fresh one on its first reset). Every draw of an
        episode comes from its row's generator, so an episode does not depend on the
        rows beside it. ``ucav_state`` / ``target_state`` = ``(pos_m, vel_mps)`` for the
        reset episodes replace the random start (used to fly given initial states); the
        start is drawn all the same, so the episode's later draws are unchanged.
        Every argument is checked first (:meth:`check_reset`): a rejected reset changes
        nothing, the random generators included.
        """
        mask, ucav_state, target_state = self.check_reset(
            mask, ucav_state=ucav_state, target_state=target_state
        )
        rows = range(self.n) if mask is None else np.flatnonzero(mask).tolist()
        if rng is not None:
            for r, g in zip(rows, row_generators(rng, len(rows)), strict=True):
                self.rngs[r] = g
        gens = [self._row_rng(r) for r in rows]
        (u_pos, u_vel), (t_pos, t_vel) = self.draw_starts(gens)
        if ucav_state is not None:
            u_pos, u_vel = ucav_state
        if target_state is not None:
            t_pos, t_vel = target_state
        self.ucav.reset(u_pos, u_vel, mask)  # (draws nothing: the target's draws follow)
        self.target.reset(t_pos, t_vel, gens, mask)
        self.stats.reset(mask)
        idx = slice(None) if mask is None else mask
        self.last_action[idx] = 0.0
        self.step_count[idx] = 0
        self._started[idx] = True
        self._all_started = bool(self._started.all())
        obs, _, _, _ = self._observe()
        return obs.copy()

    def _row_rng(self, r: int) -> np.random.Generator:
        g = self.rngs[r]
        if g is None:
            g = self.rngs[r] = np.random.default_rng()
        return g

    @property
    def started(self) -> np.ndarray:
        """(n,) bool: the episode has been reset at least once (a read-only view)."""
        view = self._started.view()
        view.flags.writeable = False
        return view

    def _observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.task.observe(
            self.ucav.pos_m,
            self.ucav.vel_mps,
            self.target.pos_m,
            self.target.vel_mps,
            self.ucav.acc_mps2,
            self.last_action,
        )

    # ---------------------------------------------------------------- step

    def step(self, action: np.ndarray) -> StepResult:
        """Advance all ``n`` episodes one cycle. ``action`` is ``(n, 3)`` (or ``(3,)`` if n = 1).

        Raises ``ValueError`` for a non-finite or mis-shaped action (nothing is advanced) and
        :class:`~fdm_explorer.dynamics.base.ResetNeeded` before every episode has been
        reset once. Episodes that have ended are advanced on (their rows report again);
        the environments stop or reset them.
        """
        if not self._all_started:
            never = np.flatnonzero(~self._started).tolist()
            raise ResetNeeded(
                f"TrackingSim.step: episodes {never} were never reset: call reset() first"
            )
        act = validate_action(action, self.n)
        a_cmd = self.command.to_enu(act, self.ucav.vel_mps)
        self.target.step(self.step_count * self.tau_s, self.ucav.pos_m)
        self.ucav.step(a_cmd)
        status = self.ucav.status
        if self.check_map:
            self._flag_out_of_map(status)
        self.last_action[:] = act
        obs, rel, dist, reward = self._observe()
        if self.terminal_penalty:  # an episode ended out of bounds, crashed or diverged
            reward[status != _OK] -= self.terminal_penalty
        # BHA: the command against the line of sight after the move (authors' code)
        self.stats.update(
            reward, dist, a_cmd, rel, act, self.ucav.nz, self.ucav.ny, self.task.on_face
        )
        terminated = np.empty(self.n, dtype=bool)
        truncated = np.empty(self.n, dtype=bool)
        finished: dict[int, dict[str, Any]] = {}
        if advance_rows(self.step_count, status, self.max_steps, terminated, truncated):
            for i in np.flatnonzero(terminated | truncated):
                word = TERMINATION_WORDS.get(Status(status[i]), "time_limit")
                finished[int(i)] = self.stats.episode(int(i), word)
        return StepResult(
            obs.copy(), reward.copy(), terminated, truncated, dist.copy(), a_cmd, finished
        )

    def _flag_out_of_map(self, status: np.ndarray) -> None:
        m = self.scenario.map
        flag_out_of_map(self.ucav.pos_m, m.half_width_m, m.h_min_m, m.h_max_m, status)


#: The statuses as plain ints: an ``IntEnum`` member beside a numpy array costs ~40 us a
#: use in numpy's protocol probes, per step of every env.
_OK = int(Status.OK)
_OUT_OF_BOUNDS = int(Status.OUT_OF_BOUNDS)


@kernel
def flag_out_of_map(
    pos: np.ndarray, half_width: float, h_min: float, h_max: float, status: np.ndarray
) -> None:
    """Status OK rows whose position ``(x, y, h)`` is outside the map become OUT_OF_BOUNDS
    (the faces themselves are inside)."""
    for i in range(pos.shape[0]):
        if status[i] == _OK and (
            abs(pos[i, 0]) > half_width
            or abs(pos[i, 1]) > half_width
            or pos[i, 2] < h_min
            or pos[i, 2] > h_max
        ):
            status[i] = _OUT_OF_BOUNDS


@kernel
def advance_rows(
    step_count: np.ndarray,
    status: np.ndarray,
    max_steps: int,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> bool:
    """Count the step; set terminated (status not OK) / truncated (time limit). Any done?"""
    any_done = False
    for i in range(step_count.shape[0]):
        step_count[i] += 1
        terminated[i] = status[i] != 0
        truncated[i] = (step_count[i] >= max_steps) and not terminated[i]
        any_done = any_done or terminated[i] or truncated[i]
    return any_done
