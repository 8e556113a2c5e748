"""The tracking task (SPEC §7): observation and reward, batched over ``n`` episodes.

Observation (12 values, float32, normalised to about [-1, 1]):

====== ============================================== ===============
index  meaning                                         range
====== ============================================== ===============
0-2    (target - UCAV) (dx, dy) / map width, dh /       [-1, 1]
       altitude band height
3-5    (target - UCAV) velocity / UCAV v_max            [-v_rel, v_rel]
6-8    UCAV position x/W + 0.5, y/W + 0.5,              [0, 1]
       (h - h_min) / band height
9-11   UCAV velocity (east, north, up) / v_max          [-1, 1]
====== ============================================== ===============

with ``v_rel = 1 + target_speed / v_max``. Values are clipped to the observation box
(a JSBSim aircraft may overshoot v_max or the map by a little before it is stopped).

Reward, with ``d`` the UCAV-target distance and ``d_th`` the capture distance:

- ``d <= d_th``: ``1 - d / d_th`` in [0, 1];
- ``d > d_th``: ``-|(dx / W, dy / W, dh / H)|`` in [-sqrt(3), 0);
- plus the boundary term: ``-sum_f clip(1 - s_f / (v_max * tau), 0, 1)`` over the six
  map faces ``f``, ``s_f`` the distance to face ``f`` (negative beyond it): each face
  ramps from 0 to -1 over the last cycle of travel before it, and a corner costs every
  face it touches, as in the authors' code (down to -3 in a corner of the map).

The reward lies in ``[REWARD_MIN, 1]``, ``REWARD_MIN = -sqrt(3) - 3`` (the largest distance
penalty in a corner of three faces): opposite faces never cost together, since
:func:`~fdm_explorer.config.check_fits` keeps a cycle of travel under half the map's
smallest extent.

:meth:`TrackingTask.observe` also flags the UCAVs on (or beyond) a map face, for the
share-of-steps-on-a-face metric.
"""

from __future__ import annotations

import math

import numpy as np

from fdm_explorer._jit import kernel
from fdm_explorer.config import MapConfig

OBS_SIZE = 12
SQRT3 = math.sqrt(3.0)
#: Number of map faces (x, y: two each; the altitude band's floor and ceiling).
N_FACES = 6
REWARD_MIN = -SQRT3 - 3.0
REWARD_MAX = 1.0


class TrackingTask:
    """Observation and reward of ``n`` episodes for one map and aircraft."""

    def __init__(self, map_cfg: MapConfig, *, v_max_mps: float, target_speed_mps: float,
                 capture_distance_m: float, tau_s: float, n: int) -> None:
        self.map = map_cfg
        self.v_max = float(v_max_mps)
        self.d_th = float(capture_distance_m)
        self.ramp_m = self.v_max * tau_s
        v_rel = 1.0 + target_speed_mps / self.v_max
        self.obs_high = np.array([1.0] * 3 + [v_rel] * 3 + [1.0] * 3 + [1.0] * 3,
                                 dtype=np.float32)
        self.obs_low = np.array([-1.0] * 3 + [-v_rel] * 3 + [0.0] * 3 + [-1.0] * 3,
                                dtype=np.float32)
        self._par = np.array([1.0 / map_cfg.width_m, 1.0 / map_cfg.height_m, map_cfg.h_min_m,
                              1.0 / self.v_max, self.d_th, map_cfg.half_width_m,
                              map_cfg.h_max_m, self.ramp_m])
        self._obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
        self._rel = np.zeros((n, 3))
        self._dist = np.zeros(n)
        self._reward = np.zeros(n)
        self._on_face = np.zeros(n, dtype=np.bool_)

    def observe(self, ucav_pos_m: np.ndarray, ucav_vel_mps: np.ndarray,
                target_pos_m: np.ndarray, target_vel_mps: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(obs (n, 12) float32, rel_m (n, 3), distance_m (n,), reward (n,))``.

        ``rel_m`` is target - UCAV in the map frame. Arrays are reused between calls:
        copy what must outlive the next call. :attr:`on_face` is updated too.
        """
        observe_rows(ucav_pos_m, ucav_vel_mps, target_pos_m, target_vel_mps, self._par,
                     self.obs_low, self.obs_high, self._obs, self._rel, self._dist,
                     self._reward, self._on_face)
        return self._obs, self._rel, self._dist, self._reward

    @property
    def on_face(self) -> np.ndarray:
        """(n,) bool: the UCAV was on or beyond a map face at the last :meth:`observe`."""
        return self._on_face

    def face_distances(self, pos_m: np.ndarray) -> np.ndarray:
        """Distance [m] (n, 6) of each position to the faces x = +hw, x = -hw, y = +hw,
        y = -hw, h = h_min, h = h_max; negative beyond a face."""
        m = self.map
        return np.column_stack([m.half_width_m - pos_m[:, 0], m.half_width_m + pos_m[:, 0],
                                m.half_width_m - pos_m[:, 1], m.half_width_m + pos_m[:, 1],
                                pos_m[:, 2] - m.h_min_m, m.h_max_m - pos_m[:, 2]])

    def boundary_term(self, pos_m: np.ndarray) -> np.ndarray:
        """``-sum_f clip(1 - s_f / (v_max tau), 0, 1)`` (n,) over the six faces."""
        return -np.clip(1.0 - self.face_distances(pos_m) / self.ramp_m, 0.0, 1.0).sum(axis=1)


@kernel
def _face_cost(s: float, ramp: float) -> float:
    """One face's share of the boundary term: ``clip(1 - s / ramp, 0, 1)``."""
    return min(max(1.0 - s / ramp, 0.0), 1.0)


@kernel
def observe_rows(u_pos: np.ndarray, u_vel: np.ndarray, t_pos: np.ndarray, t_vel: np.ndarray,
                 par: np.ndarray, lo: np.ndarray, hi: np.ndarray, obs: np.ndarray,
                 rel: np.ndarray, dist: np.ndarray, reward: np.ndarray,
                 on_face: np.ndarray) -> None:
    """Row kernel of observation, distance, reward and the on-a-face flag; ``par`` from
    :class:`TrackingTask`."""
    inv_w, inv_hb, h_min, inv_v = par[0], par[1], par[2], par[3]
    d_th, half_w, h_max, ramp = par[4], par[5], par[6], par[7]
    for i in range(u_pos.shape[0]):
        dx = t_pos[i, 0] - u_pos[i, 0]
        dy = t_pos[i, 1] - u_pos[i, 1]
        dh = t_pos[i, 2] - u_pos[i, 2]
        rel[i, 0], rel[i, 1], rel[i, 2] = dx, dy, dh
        d = math.sqrt(dx * dx + dy * dy + dh * dh)
        dist[i] = d
        nx, ny_, nh = dx * inv_w, dy * inv_w, dh * inv_hb
        vals = (nx, ny_, nh,
                (t_vel[i, 0] - u_vel[i, 0]) * inv_v, (t_vel[i, 1] - u_vel[i, 1]) * inv_v,
                (t_vel[i, 2] - u_vel[i, 2]) * inv_v,
                u_pos[i, 0] * inv_w + 0.5, u_pos[i, 1] * inv_w + 0.5,
                (u_pos[i, 2] - h_min) * inv_hb,
                u_vel[i, 0] * inv_v, u_vel[i, 1] * inv_v, u_vel[i, 2] * inv_v)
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
        reward[i] = r - (_face_cost(s_xp, ramp) + _face_cost(s_xn, ramp)
                         + _face_cost(s_yp, ramp) + _face_cost(s_yn, ramp)
                         + _face_cost(s_lo, ramp) + _face_cost(s_hi, ramp))
        on_face[i] = min(s_xp, s_xn, s_yp, s_yn, s_lo, s_hi) <= 0.0
