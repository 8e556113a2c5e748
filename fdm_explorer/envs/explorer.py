"""The Gymnasium environment ``fdm_explorer/Explorer-v0`` (one episode at a time).

:class:`ExplorerEnv` translates between Gymnasium and the batched engine
(:class:`~fdm_explorer.sim.engine.TrackingSim` with ``n = 1``);
:func:`fdm_explorer.config.build_scenario` applies the keyword overrides (level, tau,
target, boundary) that the env, the vector env and the command line share. Numbers quoted
in the docstrings are the shipped scenario's
(``fdm_explorer/scenarios/explorer.toml``); another scenario brings its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fdm_explorer.config import DEFAULT_AIRCRAFT, DYNAMICS, Scenario, build_scenario, load_aircraft
from fdm_explorer.dynamics.base import ResetNeeded
from fdm_explorer.envs.render import (
    RENDER_FPS,
    RENDER_MODES,
    EpisodeView,
    HumanWindow,
    check_render_mode,
)
from fdm_explorer.sim.engine import TrackingSim, check_option_keys


#: Aircraft profile each back end flies unless ``aircraft=`` says otherwise.
class ExplorerEnv(gym.Env):
    """A UCAV tracks a moving target in the "Explorer" map.

    Reproduces Chen et al., "Soft Actor-Critic-Based Continuous Control Optimization for
    Moving Target Tracking" (ICIG 2019) on the paper's point-mass model, and offers
    JSBSim's 6-DoF F-16 flown by an acceleration autopilot as a drop-in back end.

    Every size, distance and time below comes from the scenario; the numbers in
    parentheses are those of the shipped ``explorer`` scenario. ``W`` is the map width
    ``2 * map.half_width_m`` (15 km), ``H`` the altitude band
    ``map.h_max_m - map.h_min_m`` (7.5 km, from 500 m to 8000 m), ``v_max`` the aircraft
    profile's ``v_max_mps`` (300 m/s for ``paper-ucav``, 400 m/s for ``f16``).

    ## Action space

    ``Box(-1, 1, (3,), float32)``: the fractions ``(lateral, tangential, normal)`` of the
    overload-limited accelerations of the UCAV's constraint frame (see
    :mod:`fdm_explorer.core.command`): ``g sqrt(n_f^2 - 1)``, ``g (n_g - sin theta)``,
    ``g (n_f - cos theta)``. Out-of-range components are clipped; a NaN/inf action
    raises ``ValueError``.

    ## Observation space

    ``Box(low, high, (12,), float32)``:

    ====== ========================================================= ==============
    index  observation                                               range
    ====== ========================================================= ==============
    0      (x_target - x_ucav) / W                                   [-1, 1]
    1      (y_target - y_ucav) / W                                   [-1, 1]
    2      (h_target - h_ucav) / H                                   [-1, 1]
    3-5    (v_target - v_ucav) / v_max, east, north, up              [-v_rel, v_rel]
    6      x_ucav / W + 0.5                                          [0, 1]
    7      y_ucav / W + 0.5                                          [0, 1]
    8      (h_ucav - h_min) / H                                      [0, 1]
    9-11   v_ucav / v_max, east, north, up                           [-1, 1]
    ====== ========================================================= ==============

    ``v_rel = 1 + target speed / v_max`` (2 for the paper's 300 m/s target and UCAV).
    Values are clipped to the box.

    With the scenario's ``task.observation = "aircraft"`` the box has 19 values: these 12,
    then the specific force achieved over the last cycle (lateral and upward normal /
    ``g n_f``, tangential / ``g n_g``: load factor, bank and thrust minus drag), the
    speed in the envelope (``2 (v - v_min) / (v_max - v_min) - 1``) and the last action,
    all in [-1, 1] (:mod:`fdm_explorer.sim.task`). A 6-DoF aircraft cannot change its
    acceleration within a cycle as the point mass does (it rolls before it pulls); these
    tell the policy where it is in that transition.

    ## Rewards

    With ``d`` the UCAV-target distance and ``d_th`` the scenario's
    ``episode.capture_distance_m`` (3000 m): ``1 - d / d_th`` inside the threshold,
    ``-|(dx / W, dy / W, dh / H)|`` outside, plus a boundary term for each map face that
    ramps from 0 to -1 over the last cycle of travel (``v_max * tau``) before it, summed
    over the faces (a corner costs each face it is near). The range is
    ``[fdm_explorer.sim.task.REWARD_MIN, 1]``.

    Task options (the scenario's ``[task]`` table, :class:`~fdm_explorer.config.TaskConfig`;
    the defaults are the paper's, and the shipped ``explorer-f16`` scenario sets them for
    the F-16):

    - ``terminal_penalty`` (0): subtracted from the reward of the step that ends the
      episode ``out_of_bounds``, ``crashed`` or ``diverged``;
    - ``boundary_shaping`` (``"cycle"``): ``"turn"`` ramps each face's term over the turn
      radius at v_max and full overload (2.2 km for the F-16) and starts it earlier by the
      room a turn at the current speed needs to come parallel to a face the aircraft is
      flying toward (:mod:`fdm_explorer.sim.task`);
    - ``observation`` (``"paper"``): ``"aircraft"`` adds 7 values (above).

    ## Starting state

    UCAV and target at uniformly random positions in the map, ``map.spawn_margin_m``
    (500 m) off every face, random headings, flight-path angles drawn in
    ``+-episode.initial_flight_path_max_deg`` (0 deg: level), the UCAV at its profile's
    initial speed (v_max for ``paper-ucav``), the target at its model's speed
    (``target.speed_mps``, 300 m/s; ``target.evasive_speed_mps`` for ``evasive``, 200 m/s).

    ## Episode end

    - truncated at ``episode.duration_s`` (400 s) of simulated time, i.e.
      ``duration_s / tau`` steps (1000 at level 3);
    - terminated when the UCAV leaves the map under the ``terminate`` rule (always for
      ``jsbsim``), or, for ``jsbsim``, on ground contact (``crashed``) or a NaN/diverged
      FDM state (``diverged``). Under ``clip`` (the paper's rule, kinematic only) the
      position is clamped to the map and the velocity's outward component removed at a
      face, so the aircraft slides along it.

    Every step's ``info`` holds ``distance_m``, ``time_s``, ``in_track`` and the achieved
    load factors ``nz``/``ny`` [g]; the last step's adds ``episode_metrics`` (see
    :mod:`fdm_explorer.sim.metrics`: ``captured``, ``time_to_capture_s``, ``hold_ratio``,
    ``tracking_success``, ``mean_distance_m``, ``final_distance_m``, ``bha_mean`` (the
    behaviour angle between the command and the line of sight after the move),
    ``face_share`` (share of the steps on a map face), ``termination`` and more).

    ## Arguments

    ``gymnasium.make("fdm_explorer/Explorer-v0", dynamics="kinematic", level=None,
    target=None, tau=None, aircraft=None, scenario="explorer", boundary=None)``;
    ``None`` means the scenario's value:

    - ``dynamics``: ``"kinematic"`` (paper) or ``"jsbsim"`` (F-16);
    - ``level``: difficulty 1-4, the cycle ``episode.level_tau_s`` of each (1.0 / 0.8 /
      0.4 / 0.2 s); default ``episode.level`` (3); ``tau`` [s] overrides the level's cycle;
    - ``target``: ``random``, ``straight``, ``weave`` or ``evasive`` (default
      ``target.model``, ``random``);
    - ``aircraft``: a profile name in ``aircraft/`` or a TOML path (default: the
      scenario's ``aircraft``, ``paper-ucav``, for kinematic; ``f16`` for jsbsim);
    - ``scenario``: a scenario name, TOML path or :class:`~fdm_explorer.config.Scenario`;
    - ``boundary``: ``clip`` or ``terminate`` (default ``map.boundary``, ``clip``;
      ``jsbsim`` turns a scenario's ``clip`` into ``terminate`` and rejects an explicit
      ``clip``).
    - ``render_mode``: ``None`` (default: nothing recorded, no cost), ``"rgb_array"``
      (:meth:`render` returns an ``(480, 720, 3)`` uint8 frame) or ``"human"`` (a live
      matplotlib window; headless, one line says none is shown): :mod:`fdm_explorer.envs.render`.

    The F-16 task has its own ids, ``fdm_explorer/ExplorerF16-v0`` (JSBSim) and
    ``fdm_explorer/ExplorerF16Twin-v0`` (the twin), which fix ``dynamics`` and the
    19-value observation (:mod:`fdm_explorer.envs.ids`).

    Bad values raise a one-line ``ValueError`` naming them.

    ``reset(options={"ucav_state": (pos_m, vel_mps), "target_state": (pos_m, vel_mps)})``
    places the aircraft instead of drawing them (arrays of shape (3,) or (1, 3)). An
    unknown key, a non-finite or mis-shaped state, a position outside the map (faces
    inclusive) or, for ``jsbsim``, a start under ground, above the ceiling or outside the
    speed envelope raises a one-line ``ValueError`` and changes nothing. ``step`` before
    the first ``reset`` or after the episode has ended raises
    :class:`~fdm_explorer.dynamics.base.ResetNeeded` (a ``gymnasium.error.ResetNeeded``
    and a ``ValueError``).

    ## Version history

    - v0: first release (the authors' map-face rule, boundary term over all faces, BHA
      after the move, the constant-speed random target).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS}

    def __init__(
        self,
        dynamics: str = "kinematic",
        level: int | None = None,
        target: str | None = None,
        tau: float | None = None,
        aircraft: str | None = None,
        scenario: str | Path | Scenario = "explorer",
        boundary: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"unknown dynamics {dynamics!r} (available: {', '.join(DYNAMICS)})")
        self.render_mode = check_render_mode(render_mode)
        self.scenario = build_scenario(
            scenario, level=level, tau=tau, target=target, boundary=boundary, dynamics=dynamics
        )
        name = aircraft or DEFAULT_AIRCRAFT[dynamics] or self.scenario.aircraft
        self.profile = load_aircraft(name)
        self.sim = TrackingSim(self.scenario, self.profile, dynamics, 1)
        self.tau_s = self.sim.tau_s
        self.max_steps = self.sim.max_steps
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(
            self.sim.task.obs_low,
            self.sim.task.obs_high,
            shape=(self.sim.task.obs_size,),
            dtype=np.float32,
        )
        self._view: EpisodeView | None = None  # the episode as drawn (a render mode only)
        self._window: HumanWindow | None = None
        # why step() must raise ResetNeeded, or None
        self._needs_reset: str | None = "ExplorerEnv.step before reset(): call reset() first"

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` may place the aircraft: ``{"ucav_state": (pos_m,
        vel_mps), "target_state": (pos_m, vel_mps)}``, arrays of shape (3,) or (1, 3).

        Unknown keys, non-finite or mis-shaped states, positions outside the map (faces
        inclusive) and, for ``jsbsim``, UCAV states outside the F-16's start envelope
        raise a one-line ``ValueError``; a rejected reset changes nothing (not even the
        seed).
        """
        states = self.sim.check_reset(**check_option_keys(options))[1:]
        super().reset(seed=seed)
        obs = self.sim.reset([self.np_random], ucav_state=states[0], target_state=states[1])
        self._needs_reset = None
        rel = self.sim.target.pos_m[0] - self.sim.ucav.pos_m[0]
        distance = float(np.sqrt(rel @ rel))
        if self.render_mode is not None:
            self._start_view(distance)
        return obs[0], {"distance_m": distance, "time_s": 0.0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One operating cycle. Raises ``ValueError`` for a NaN/inf or mis-shaped action
        (nothing advances) and :class:`~fdm_explorer.dynamics.base.ResetNeeded` (a
        ``gymnasium.error.ResetNeeded`` and a ``ValueError``) before the first ``reset()``
        or after the episode has terminated or been truncated."""
        if self._needs_reset is not None:
            raise ResetNeeded(self._needs_reset)
        res = self.sim.step(action)
        d = float(res.distance_m[0])
        info: dict[str, Any] = {
            "distance_m": d,
            "time_s": float(self.sim.step_count[0] * self.tau_s),
            "in_track": d <= self.scenario.episode.capture_distance_m,
            "nz": float(self.sim.ucav.nz[0]),
            "ny": float(self.sim.ucav.ny[0]),
        }
        if res.episode_metrics:
            info["episode_metrics"] = res.episode_metrics[0]
            self._needs_reset = (
                "ExplorerEnv.step: the episode has ended: call reset() before stepping again"
            )
        if self._view is not None:
            end = res.episode_metrics[0].get("termination", "") if res.episode_metrics else ""
            self._view.add(
                self.state(), d, float(res.reward[0]), info["time_s"], info["in_track"], str(end)
            )
            if self._window is not None:
                self._window.show(self._view.frame())
        return (
            res.obs[0],
            float(res.reward[0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            info,
        )

    def _start_view(self, distance_m: float) -> None:
        if self._view is None:
            spec_id = self.spec.id if self.spec is not None else "ExplorerEnv"
            title = f"{spec_id.split('/')[-1]} {self.sim.dynamics_name}"
            ep = self.scenario.episode
            self._view = EpisodeView(
                self.scenario.map, ep.capture_distance_m, self.max_steps, title
            )
            if self.render_mode == "human":
                self._window = HumanWindow(spec_id)
        self._view.start(self.state(), distance_m)
        if self._window is not None:
            self._window.show(self._view.frame())

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: the current frame, an ``(H, W, 3)`` uint8 array (the
        map from above with both aircraft and their trails, the altitude bar, the distance
        and the episode's metrics: :mod:`fdm_explorer.envs.render`). ``"human"``: the
        window is drawn at every reset and step already; returns None. Without a render
        mode, or before the first reset, returns None."""
        if self.render_mode is None:
            gym.logger.warn(
                "ExplorerEnv.render() without a render_mode: make the env with "
                "render_mode='rgb_array' or 'human'"
            )
            return None
        if self._view is None:
            return None
        if self.render_mode == "rgb_array":
            return self._view.frame()
        return None

    def state(self) -> dict[str, np.ndarray]:
        """Current UCAV and target states (map frame positions, ENU velocities), copies."""
        return {
            "ucav_pos_m": self.sim.ucav.pos_m[0].copy(),
            "ucav_vel_mps": self.sim.ucav.vel_mps[0].copy(),
            "target_pos_m": self.sim.target.pos_m[0].copy(),
            "target_vel_mps": self.sim.target.vel_mps[0].copy(),
        }

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
        close = getattr(self.sim.ucav, "close", None)
        if close is not None:
            close()
