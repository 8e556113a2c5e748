"""Per-episode metrics (SPEC §7) accumulated step by step for ``n`` episodes, and summaries.

Per episode: ``captured``, ``time_to_capture_s``, ``hold_ratio``, ``tracking_success``
(captured, still in track at the time limit and ``hold_ratio >= 0.9``), ``mean_reward``,
``episode_return``, ``mean_distance_m``, ``final_distance_m``, ``bha_mean`` (behaviour
angle in [0, 1], < 0.5 toward the target), ``face_share``, ``nz_max_abs`` /
``ny_max_abs`` [g], ``control_effort`` and ``termination`` (``time_limit``,
``out_of_bounds``, ``crashed`` or ``diverged``). Their definitions are in
docs/environment.md ("Episode metrics")."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from fdm_explorer.core.jit import kernel

#: Episodes per block of the mean accumulated reward (the paper's ``ep``).
MAR_BLOCK_EPISODES = 40


@kernel
def bha_of(ax: float, ay: float, az: float, lx: float, ly: float, lz: float) -> float:
    """Scalar BHA of one command ``a`` and line of sight ``l``; 0.5 where undefined."""
    den = math.sqrt(ax * ax + ay * ay + az * az) * math.sqrt(lx * lx + ly * ly + lz * lz)
    if den <= 1e-12:
        return 0.5
    c = min(max((ax * lx + ay * ly + az * lz) / den, -1.0), 1.0)
    return math.acos(c) / math.pi


@kernel
def update_rows(
    sums: np.ndarray,
    counts: np.ndarray,
    reward: np.ndarray,
    dist: np.ndarray,
    accel: np.ndarray,
    los: np.ndarray,
    action: np.ndarray,
    nz: np.ndarray,
    ny: np.ndarray,
    on_face: np.ndarray,
    d_th: float,
) -> None:
    """Row kernel of :meth:`EpisodeStats.update`."""
    for i in range(sums.shape[0]):
        counts[i, 0] += 1
        sums[i, 0] += reward[i]
        sums[i, 1] += dist[i]
        sums[i, 2] += bha_of(accel[i, 0], accel[i, 1], accel[i, 2], los[i, 0], los[i, 1], los[i, 2])
        sums[i, 3] += action[i, 0] ** 2 + action[i, 1] ** 2 + action[i, 2] ** 2
        sums[i, 4] = dist[i]
        sums[i, 5] = max(sums[i, 5], abs(nz[i]))
        sums[i, 6] = max(sums[i, 6], abs(ny[i]))
        if on_face[i]:
            sums[i, 7] += 1.0
        inside = dist[i] <= d_th
        if inside and counts[i, 1] < 0:
            counts[i, 1] = counts[i, 0]
        if counts[i, 1] >= 0:
            counts[i, 2] += 1
            if inside:
                counts[i, 3] += 1


def behaviour_angle(accel_enu: np.ndarray, los_m: np.ndarray) -> np.ndarray:
    """BHA ``arccos(u . n) / pi`` (n,) in [0, 1]; 0.5 where a direction is undefined."""
    na = np.sqrt(np.einsum("ij,ij->i", accel_enu, accel_enu))
    nl = np.sqrt(np.einsum("ij,ij->i", los_m, los_m))
    den = na * nl
    ok = den > 1e-12
    cos = np.divide(np.einsum("ij,ij->i", accel_enu, los_m), den, out=np.zeros_like(den), where=ok)
    return np.where(ok, np.arccos(np.clip(cos, -1.0, 1.0)) * (1.0 / np.pi), 0.5)


class EpisodeStats:
    """Running sums for ``n`` concurrent episodes."""

    def __init__(
        self, n: int, capture_distance_m: float, tau_s: float, success_hold_ratio: float
    ) -> None:
        self.n = n
        self.d_th = capture_distance_m
        self.tau_s = tau_s
        self.success_hold = success_hold_ratio
        # float sums: reward, distance, bha, effort, last distance, max|nz|, max|ny|,
        # steps on a face
        self.sums = np.zeros((n, 8))
        # counts: steps, capture step (-1: not yet), steps from capture on, in track among them
        self.counts = np.zeros((n, 4), dtype=np.int64)
        self.reset()

    def reset(self, mask: np.ndarray | None = None) -> None:
        idx = slice(None) if mask is None else mask
        self.sums[idx] = 0.0
        self.counts[idx] = 0
        self.counts[idx, 1] = -1

    def update(
        self,
        reward: np.ndarray,
        distance_m: np.ndarray,
        accel_cmd_enu: np.ndarray,
        los_m: np.ndarray,
        action: np.ndarray,
        nz: np.ndarray,
        ny: np.ndarray,
        on_face: np.ndarray,
    ) -> None:
        """Add one step: ``los_m`` is the line of sight (target - UCAV) after the move,
        ``on_face`` (n,) bool whether the UCAV ended the step on a map face."""
        update_rows(
            self.sums,
            self.counts,
            reward,
            distance_m,
            accel_cmd_enu,
            los_m,
            action,
            nz,
            ny,
            on_face,
            self.d_th,
        )

    def episode(self, i: int, termination: str) -> dict[str, Any]:
        """The finished episode ``i``'s metrics as a plain dict (JSON-ready)."""
        s = self.sums[i]
        n_steps, capture_step, steps_after, in_track = (int(c) for c in self.counts[i])
        steps = max(n_steps, 1)
        captured = capture_step >= 0
        hold = in_track / steps_after if captured else 0.0
        in_track_end = bool(s[4] <= self.d_th) and n_steps > 0
        return {
            "captured": captured,
            "time_to_capture_s": capture_step * self.tau_s if captured else None,
            "hold_ratio": float(hold),
            "in_track_at_end": in_track_end,
            "tracking_success": bool(
                captured
                and in_track_end
                and hold >= self.success_hold
                and termination == "time_limit"
            ),
            "steps": n_steps,
            "episode_return": float(s[0]),
            "mean_reward": float(s[0] / steps),
            "mean_distance_m": float(s[1] / steps),
            "final_distance_m": float(s[4]),
            "bha_mean": float(s[2] / steps),
            "nz_max_abs": float(s[5]),
            "ny_max_abs": float(s[6]),
            "control_effort": float(s[3] / steps),
            "face_share": float(s[7] / steps),
            "termination": termination,
        }


def mar_blocks(mean_rewards: Sequence[float], block: int = MAR_BLOCK_EPISODES) -> list[float]:
    """Mean accumulated reward: per-episode mean rewards averaged over consecutive blocks.

    The last, partial block is averaged over the episodes it has.
    """
    r = np.asarray(mean_rewards, dtype=float)
    return [float(r[i : i + block].mean()) for i in range(0, len(r), block)]


def summarize(episodes: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate episode metrics into the figures ``evaluate`` reports."""
    eps = list(episodes)
    if not eps:
        raise ValueError("no episodes to summarize")

    def mean(key: str) -> float:
        return float(np.mean([e[key] for e in eps]))

    ttc = [e["time_to_capture_s"] for e in eps if e["time_to_capture_s"] is not None]
    holds = [e["hold_ratio"] for e in eps if e["captured"]]
    terms: dict[str, int] = {}
    for e in eps:
        terms[e["termination"]] = terms.get(e["termination"], 0) + 1
    return {
        "episodes": len(eps),
        "capture_rate": mean("captured"),
        "tracking_success_rate": mean("tracking_success"),
        "hold_ratio": float(np.mean(holds)) if holds else 0.0,
        "time_to_capture_s": float(np.mean(ttc)) if ttc else None,
        "mean_distance_m": mean("mean_distance_m"),
        "final_distance_m": mean("final_distance_m"),
        "mar": mean("mean_reward"),
        # the mean of the episodes' summed rewards: what SB3's evaluate_policy and the RL
        # Zoo report (MAR x steps for episodes that run to the time limit)
        "episode_return": mean("episode_return"),
        "mar_blocks": mar_blocks([e["mean_reward"] for e in eps]),
        "bha_mean": mean("bha_mean"),
        "nz_max_abs": float(max(e["nz_max_abs"] for e in eps)),
        # the episode (its index in the run) of that worst |nz|, to fly it again
        "nz_max_abs_episode": int(np.argmax([e["nz_max_abs"] for e in eps])),
        "control_effort": mean("control_effort"),
        "face_share": mean("face_share"),
        "terminations": terms,
    }
