"""The tracking task (SPEC §7): observation and reward, batched over ``n`` episodes.

:class:`TrackingTask` turns the UCAV's and the target's states into the observation
(``OBS_SIZE`` = 12 values, or ``OBS_SIZE_AIRCRAFT`` = 19 with ``task.observation =
"aircraft"``; float32, clipped to about [-1, 1]) and the reward (in ``[REWARD_MIN, 1]``;
the scenario's ``[task]`` table adds ``boundary_shaping`` and ``terminal_penalty``).
:meth:`TrackingTask.observe` also flags the UCAVs on (or beyond) a map face. The
observation's indices, the reward's terms and the options are in docs/environment.md
("Observation and reward in full")."""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer.config import G_MPS2, MapConfig, TaskConfig
from fdm_explorer.core.jit import kernel

#: Observation size of the paper's layout (``task.observation = "paper"``).
OBS_SIZE = 12
#: Observation size of ``task.observation = "aircraft"``.
OBS_SIZE_AIRCRAFT = 19
#: Observation size of each layout.
OBS_SIZES = {"paper": OBS_SIZE, "aircraft": OBS_SIZE_AIRCRAFT}
SQRT3 = math.sqrt(3.0)
#: Number of map faces (x, y: two each; the altitude band's floor and ceiling).
N_FACES = 6
REWARD_MIN = -SQRT3 - 3.0
REWARD_MAX = 1.0


class TrackingTask:
    """Observation and reward of ``n`` episodes for one map and aircraft."""

    def __init__(
        self,
        map_cfg: MapConfig,
        *,
        v_max_mps: float,
        target_speed_mps: float,
        capture_distance_m: float,
        tau_s: float,
        n: int,
        options: TaskConfig | None = None,
        n_f: float = 8.0,
        n_g: float = 8.0,
        v_min_mps: float = 0.0,
    ) -> None:
        self.map = map_cfg
        self.options = options or TaskConfig()
        self.v_max = float(v_max_mps)
        self.v_min = float(v_min_mps)
        self.n_f, self.n_g = float(n_f), float(n_g)
        self.d_th = float(capture_distance_m)
        self.ramp_m = self.v_max * tau_s
        v_rel = 1.0 + target_speed_mps / self.v_max
        self.obs_size = OBS_SIZES[self.options.observation]
        extra = self.obs_size - OBS_SIZE
        self.obs_high = np.array(
            [1.0] * 3 + [v_rel] * 3 + [1.0] * 3 + [1.0] * 3 + [1.0] * extra, dtype=np.float32
        )
        self.obs_low = np.array(
            [-1.0] * 3 + [-v_rel] * 3 + [0.0] * 3 + [-1.0] * 3 + [-1.0] * extra, dtype=np.float32
        )
        # "turn" shaping: ramp L = R(v_max) and R(v) = v^2 * turn_k (full overload)
        self.turn_k = 1.0 / (G_MPS2 * np.sqrt(max(self.n_f**2 - 1.0, 1e-9)))
        self.turn_ramp_m = self.v_max**2 * self.turn_k
        turn = self.options.boundary_shaping == "turn"
        self._par = np.array(
            [
                1.0 / map_cfg.width_m,
                1.0 / map_cfg.height_m,
                map_cfg.h_min_m,
                1.0 / self.v_max,
                self.d_th,
                map_cfg.half_width_m,
                map_cfg.h_max_m,
                self.ramp_m,
                1.0 if turn else 0.0,
                self.turn_ramp_m,
                self.turn_k,
            ]
        )
        self._obs = np.zeros((n, self.obs_size), dtype=np.float32)
        self._rel = np.zeros((n, 3))
        self._dist = np.zeros(n)
        self._reward = np.zeros(n)
        self._on_face = np.zeros(n, dtype=np.bool_)

    def observe(
        self,
        ucav_pos_m: np.ndarray,
        ucav_vel_mps: np.ndarray,
        target_pos_m: np.ndarray,
        target_vel_mps: np.ndarray,
        ucav_acc_mps2: np.ndarray | None = None,
        last_action: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(obs (n, obs_size) float32, rel_m (n, 3), distance_m (n,), reward (n,))``.

        ``rel_m`` is target - UCAV in the map frame. ``ucav_acc_mps2`` (mean ENU
        acceleration over the last cycle) and ``last_action`` feed the ``aircraft``
        observation (zeros when None). Arrays are reused between calls: copy what must
        outlive the next call. :attr:`on_face` is updated too.
        """
        observe_rows(
            ucav_pos_m,
            ucav_vel_mps,
            target_pos_m,
            target_vel_mps,
            self._par,
            self.obs_low,
            self.obs_high,
            self._obs,
            self._rel,
            self._dist,
            self._reward,
            self._on_face,
        )
        if self.obs_size > OBS_SIZE:
            n = ucav_pos_m.shape[0]
            acc = np.zeros((n, 3)) if ucav_acc_mps2 is None else ucav_acc_mps2
            act = np.zeros((n, 3)) if last_action is None else last_action
            aircraft_rows(
                ucav_vel_mps, acc, act, self.n_f, self.n_g, self.v_min, self.v_max, self._obs
            )
        return self._obs, self._rel, self._dist, self._reward

    @property
    def on_face(self) -> np.ndarray:
        """(n,) bool: the UCAV was on or beyond a map face at the last :meth:`observe`."""
        return self._on_face

    def face_distances(self, pos_m: np.ndarray) -> np.ndarray:
        """Distance [m] (n, 6) of each position to the faces x = +hw, x = -hw, y = +hw,
        y = -hw, h = h_min, h = h_max; negative beyond a face."""
        m = self.map
        return np.column_stack(
            [
                m.half_width_m - pos_m[:, 0],
                m.half_width_m + pos_m[:, 0],
                m.half_width_m - pos_m[:, 1],
                m.half_width_m + pos_m[:, 1],
                pos_m[:, 2] - m.h_min_m,
                m.h_max_m - pos_m[:, 2],
            ]
        )

    def boundary_term(self, pos_m: np.ndarray, vel_mps: np.ndarray | None = None) -> np.ndarray:
        """The boundary term (n,) over the six faces: ``-sum_f clip(1 - s_f / (v_max tau),
        0, 1)``, or with ``boundary_shaping = "turn"`` ``-sum_f clip(1 - (s_f - d_f) / L,
        0, 1)`` (module docstring; needs ``vel_mps``)."""
        s = self.face_distances(pos_m)
        if self.options.boundary_shaping != "turn":
            return -np.clip(1.0 - s / self.ramp_m, 0.0, 1.0).sum(axis=1)
        v = np.asarray(vel_mps, dtype=float)
        toward = np.column_stack([v[:, 0], -v[:, 0], v[:, 1], -v[:, 1], -v[:, 2], v[:, 2]])
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        sin_a = np.clip(toward / np.maximum(speed, 1e-12), 0.0, 1.0)
        d = speed**2 * self.turn_k * (1.0 - np.sqrt(1.0 - sin_a**2))
        return -np.clip(1.0 - (s - d) / self.turn_ramp_m, 0.0, 1.0).sum(axis=1)


@kernel
def _face_cost(s: float, ramp: float) -> float:
    """One face's share of the boundary term: ``clip(1 - s / ramp, 0, 1)``."""
    return min(max(1.0 - s / ramp, 0.0), 1.0)


@kernel
def _turn_face_cost(s: float, toward: float, speed: float, ramp: float, turn_k: float) -> float:
    """One face's share of the ``turn`` boundary term: ``clip(1 - (s - d) / ramp, 0, 1)``,
    ``d = speed^2 turn_k (1 - cos(alpha))`` with ``sin(alpha) = toward / speed``."""
    d = 0.0
    if toward > 0.0 and speed > 0.0:
        sin_a = min(toward / speed, 1.0)
        d = speed * speed * turn_k * (1.0 - math.sqrt(1.0 - sin_a * sin_a))
    return min(max(1.0 - (s - d) / ramp, 0.0), 1.0)


@kernel
def aircraft_rows(
    vel: np.ndarray,
    acc: np.ndarray,
    act: np.ndarray,
    n_f: float,
    n_g: float,
    v_min: float,
    v_max: float,
    obs: np.ndarray,
) -> None:
    """Row kernel of observation values 12-18 (module docstring), written into ``obs``."""
    inv_nf = 1.0 / (G_MPS2 * n_f)
    inv_ng = 1.0 / (G_MPS2 * n_g)
    span = v_max - v_min
    for i in range(vel.shape[0]):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        fx, fy, fz = acc[i, 0], acc[i, 1], acc[i, 2] + G_MPS2
        f_lat = f_nor = f_tan = 0.0
        if speed > 0.0:
            ux, uy, uz = vx / speed, vy / speed, vz / speed
            f_tan = fx * ux + fy * uy + fz * uz
            horiz = math.sqrt(ux * ux + uy * uy)
            if horiz > 1e-9:
                # velocity frame of SPEC section 3: X_c = (sin psi, -cos psi, 0) (right),
                # Z_c = (-cos psi sin theta, -sin psi sin theta, cos theta) (up)
                f_lat = (fx * uy - fy * ux) / horiz
                f_nor = -(fx * ux + fy * uy) * uz / horiz + fz * horiz
        vals = (
            f_lat * inv_nf,
            f_nor * inv_nf,
            f_tan * inv_ng,
            2.0 * (speed - v_min) / span - 1.0 if span > 0.0 else 0.0,
            act[i, 0],
            act[i, 1],
            act[i, 2],
        )
        for j in range(7):
            obs[i, 12 + j] = min(max(vals[j], -1.0), 1.0)


@kernel
def observe_rows(
    u_pos: np.ndarray,
    u_vel: np.ndarray,
    t_pos: np.ndarray,
    t_vel: np.ndarray,
    par: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    obs: np.ndarray,
    rel: np.ndarray,
    dist: np.ndarray,
    reward: np.ndarray,
    on_face: np.ndarray,
) -> None:
    """Row kernel of observation, distance, reward and the on-a-face flag; ``par`` from
    :class:`TrackingTask`."""
    inv_w, inv_hb, h_min, inv_v = par[0], par[1], par[2], par[3]
    d_th, half_w, h_max, ramp = par[4], par[5], par[6], par[7]
    turn, turn_ramp, turn_k = par[8] > 0.0, par[9], par[10]
    for i in range(u_pos.shape[0]):
        dx = t_pos[i, 0] - u_pos[i, 0]
        dy = t_pos[i, 1] - u_pos[i, 1]
        dh = t_pos[i, 2] - u_pos[i, 2]
        rel[i, 0], rel[i, 1], rel[i, 2] = dx, dy, dh
        d = math.sqrt(dx * dx + dy * dy + dh * dh)
        dist[i] = d
        nx, ny_, nh = dx * inv_w, dy * inv_w, dh * inv_hb
        vals = (
            nx,
            ny_,
            nh,
            (t_vel[i, 0] - u_vel[i, 0]) * inv_v,
            (t_vel[i, 1] - u_vel[i, 1]) * inv_v,
            (t_vel[i, 2] - u_vel[i, 2]) * inv_v,
            u_pos[i, 0] * inv_w + 0.5,
            u_pos[i, 1] * inv_w + 0.5,
            (u_pos[i, 2] - h_min) * inv_hb,
            u_vel[i, 0] * inv_v,
            u_vel[i, 1] * inv_v,
            u_vel[i, 2] * inv_v,
        )
        for j in range(12):
            obs[i, j] = min(max(vals[j], lo[j]), hi[j])
        if d <= d_th:
            r = 1.0 - d / d_th
        else:
            r = -min(math.sqrt(nx * nx + ny_ * ny_ + nh * nh), SQRT3)
        s_xp = half_w - u_pos[i, 0]
        s_xn = half_w + u_pos[i, 0]
        s_yp = half_w - u_pos[i, 1]
        s_yn = half_w + u_pos[i, 1]
        s_lo = u_pos[i, 2] - h_min
        s_hi = h_max - u_pos[i, 2]
        if turn:
            vx, vy, vz = u_vel[i, 0], u_vel[i, 1], u_vel[i, 2]
            sp = math.sqrt(vx * vx + vy * vy + vz * vz)
            reward[i] = r - (
                _turn_face_cost(s_xp, vx, sp, turn_ramp, turn_k)
                + _turn_face_cost(s_xn, -vx, sp, turn_ramp, turn_k)
                + _turn_face_cost(s_yp, vy, sp, turn_ramp, turn_k)
                + _turn_face_cost(s_yn, -vy, sp, turn_ramp, turn_k)
                + _turn_face_cost(s_lo, -vz, sp, turn_ramp, turn_k)
                + _turn_face_cost(s_hi, vz, sp, turn_ramp, turn_k)
            )
        else:
            reward[i] = r - (
                _face_cost(s_xp, ramp)
                + _face_cost(s_xn, ramp)
                + _face_cost(s_yp, ramp)
                + _face_cost(s_yn, ramp)
                + _face_cost(s_lo, ramp)
                + _face_cost(s_hi, ramp)
            )
        on_face[i] = min(s_xp, s_xn, s_yp, s_yn, s_lo, s_hi) <= 0.0
