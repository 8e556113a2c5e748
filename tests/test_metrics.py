"""Per-episode metrics on hand-built sequences, BHA, MAR blocks and the summary."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fdm_explorer.sim.metrics import (
    MAR_BLOCK_EPISODES,
    EpisodeStats,
    behaviour_angle,
    bha_of,
    mar_blocks,
    summarize,
)

D_TH = 3000.0
TAU = 0.4


def run(
    distances,
    rewards=None,
    accel=(1.0, 0.0, 0.0),
    los=(1.0, 0.0, 0.0),
    termination="time_limit",
    hold=0.9,
    faces=None,
):
    """Feed one episode's distance sequence through :class:`EpisodeStats`."""
    stats = EpisodeStats(1, D_TH, TAU, hold)
    rewards = rewards if rewards is not None else [0.0] * len(distances)
    faces = faces if faces is not None else [False] * len(distances)
    for d, r, f in zip(distances, rewards, faces, strict=True):
        stats.update(
            np.array([r]),
            np.array([float(d)]),
            np.array([accel], dtype=float),
            np.array([los], dtype=float),
            np.array([[0.5, 0.5, 0.0]]),
            np.array([2.0]),
            np.array([-3.0]),
            np.array([f]),
        )
    return stats.episode(0, termination)


def test_capture_hold_and_time():
    """Capture at the first step inside d_th; hold = in-track share of the steps from it on."""
    m = run([5000, 4000, 2000, 2500, 4000, 1000, 3000])
    assert m["captured"] is True
    assert m["time_to_capture_s"] == pytest.approx(3 * TAU)  # third step
    assert m["hold_ratio"] == pytest.approx(4 / 5)
    assert m["in_track_at_end"] is True  # 3000 <= d_th counts as in track
    assert m["tracking_success"] is False  # hold 0.8 < 0.9
    assert m["steps"] == 7
    assert m["final_distance_m"] == 3000.0
    assert m["mean_distance_m"] == pytest.approx(
        np.mean([5000, 4000, 2000, 2500, 4000, 1000, 3000])
    )


def test_tracking_success_needs_hold_and_end_in_track():
    ok = run([4000] + [1000] * 19)
    assert ok["tracking_success"] and ok["hold_ratio"] == 1.0
    lost_at_end = run([1000] * 19 + [3001])
    assert lost_at_end["captured"] and lost_at_end["hold_ratio"] == pytest.approx(0.95)
    assert not lost_at_end["in_track_at_end"] and not lost_at_end["tracking_success"]
    at_limit = run([1000] * 9 + [9000])  # hold 0.9 but lost at the end
    assert not at_limit["tracking_success"]
    exactly = run([9000] + [1000] + [9000] + [1000] * 8)  # 9 of 10 after capture, in at end
    assert exactly["hold_ratio"] == pytest.approx(0.9) and exactly["tracking_success"]
    stricter = run([9000] + [1000] + [9000] + [1000] * 8, hold=0.95)
    assert not stricter["tracking_success"]


def test_never_captured():
    m = run([5000, 4000, 3500])
    assert m["captured"] is False and m["time_to_capture_s"] is None
    assert m["hold_ratio"] == 0.0 and m["tracking_success"] is False


def test_sums_and_extremes():
    m = run([4000, 2000], rewards=[-0.5, 0.25], termination="out_of_bounds")
    assert m["episode_return"] == pytest.approx(-0.25)
    assert m["mean_reward"] == pytest.approx(-0.125)
    assert m["nz_max_abs"] == 2.0 and m["ny_max_abs"] == 3.0
    assert m["control_effort"] == pytest.approx(0.5)
    assert m["termination"] == "out_of_bounds"
    assert m["face_share"] == 0.0


def test_face_share_counts_steps_on_a_face():
    m = run([4000, 2000, 2000, 1000], faces=[False, True, True, False])
    assert m["face_share"] == pytest.approx(0.5)
    assert summarize([m, run([1000, 1000], faces=[True, True])])["face_share"] == pytest.approx(
        0.75
    )


@pytest.mark.parametrize(
    "accel, los, expected",
    [
        ((1, 0, 0), (5, 0, 0), 0.0),  # straight at the target
        ((-1, 0, 0), (5, 0, 0), 1.0),  # straight away
        ((0, 1, 0), (5, 0, 0), 0.5),  # across
        ((1, 1, 0), (5, 0, 0), 0.25),
        ((0, 0, 0), (5, 0, 0), 0.5),  # no command: undefined -> 0.5
        ((1, 0, 0), (0, 0, 0), 0.5),  # on the target: undefined -> 0.5
    ],
)
def test_bha_values(accel, los, expected):
    assert bha_of(*map(float, accel), *map(float, los)) == pytest.approx(expected)
    got = behaviour_angle(np.array([accel], float), np.array([los], float))[0]
    assert got == pytest.approx(expected)
    assert run([1000], accel=accel, los=los)["bha_mean"] == pytest.approx(expected)


comp = st.floats(-1e6, 1e6, allow_nan=False)
vec = st.tuples(comp, comp, comp)


@given(vec, vec)
def test_bha_in_unit_interval(a, lo):
    """BHA is in [0, 1] for any command and line of sight, kernel and batched alike."""
    k = bha_of(*a, *lo)
    b = behaviour_angle(np.array([a]), np.array([lo]))[0]
    assert 0.0 <= k <= 1.0 and 0.0 <= b <= 1.0
    assert k == pytest.approx(b, abs=1e-6)  # arccos is ill-conditioned near 0 and 1


def test_zero_distance_metrics_finite():
    """The UCAV on the target (d = 0, zero line of sight) gives finite metrics."""
    m = run([0.0, 0.0], los=(0.0, 0.0, 0.0), rewards=[1.0, 1.0])
    for key in ("hold_ratio", "mean_distance_m", "bha_mean", "mean_reward"):
        assert math.isfinite(m[key])
    assert m["captured"] and m["tracking_success"] and m["bha_mean"] == 0.5


def test_batched_rows_and_masked_reset():
    """Rows accumulate independently; a masked reset clears only its rows."""
    s = EpisodeStats(2, D_TH, TAU, 0.9)
    z = np.zeros((2, 3))
    s.update(
        np.array([1.0, -1.0]),
        np.array([1000.0, 9000.0]),
        z,
        z,
        z,
        np.ones(2),
        np.zeros(2),
        np.array([True, True]),
    )
    s.reset(np.array([True, False]))
    s.update(
        np.array([0.5, -1.0]),
        np.array([8000.0, 1000.0]),
        z,
        z,
        z,
        np.ones(2),
        np.zeros(2),
        np.array([False, False]),
    )
    a, b = s.episode(0, "time_limit"), s.episode(1, "time_limit")
    assert a["steps"] == 1 and not a["captured"] and a["mean_reward"] == 0.5
    assert b["steps"] == 2 and b["captured"] and b["time_to_capture_s"] == pytest.approx(2 * TAU)
    assert a["face_share"] == 0.0 and b["face_share"] == 0.5


def test_mar_blocks_of_forty():
    """MAR averages consecutive blocks of 40 episodes; the last partial block its own."""
    assert MAR_BLOCK_EPISODES == 40
    rewards = [1.0] * 40 + [2.0] * 40 + [3.0, 5.0] * 10
    assert mar_blocks(rewards) == pytest.approx([1.0, 2.0, 4.0])
    assert mar_blocks(list(range(40))) == pytest.approx([19.5])
    assert mar_blocks([0.5] * 41) == pytest.approx([0.5, 0.5])
    assert mar_blocks([1.0, 3.0, 5.0], block=2) == pytest.approx([2.0, 5.0])
    assert mar_blocks([]) == []


def test_summarize():
    """The summary has the reported keys and aggregates them as documented."""
    eps = [run([1000] * 10), run([5000] * 10), run([4000] + [1000] * 9, termination="crashed")]
    s = summarize(eps)
    for key in (
        "episodes",
        "capture_rate",
        "tracking_success_rate",
        "hold_ratio",
        "time_to_capture_s",
        "mean_distance_m",
        "final_distance_m",
        "mar",
        "mar_blocks",
        "bha_mean",
        "nz_max_abs",
        "control_effort",
        "face_share",
        "terminations",
    ):
        assert key in s
    assert s["episodes"] == 3
    assert s["capture_rate"] == pytest.approx(2 / 3)
    # the crashed episode held the target but did not last: no tracking success
    assert s["tracking_success_rate"] == pytest.approx(1 / 3)
    assert s["hold_ratio"] == pytest.approx(1.0)  # over captured episodes only
    assert s["time_to_capture_s"] == pytest.approx((1 + 2) * TAU / 2)
    assert s["mean_distance_m"] == pytest.approx((1000 + 5000 + 1300) / 3)
    assert s["terminations"] == {"time_limit": 2, "crashed": 1}
    assert s["mar_blocks"] == pytest.approx([s["mar"]])
    # the episode return: the mean of the episodes' summed rewards (SB3's, the Zoo's), not
    # MAR; episodes of 4 and 2 steps of reward 0.5, and one of 2 of -1
    rew = [run([1000] * 4, [0.5] * 4), run([1000] * 2, [0.5] * 2), run([5000] * 2, [-1.0] * 2)]
    r = summarize(rew)
    assert r["episode_return"] == pytest.approx((2.0 + 1.0 - 2.0) / 3)
    assert r["mar"] == pytest.approx((0.5 + 0.5 - 1.0) / 3)
    assert summarize(rew[:1])["episode_return"] == pytest.approx(2.0)
    assert summarize([run([5000])])["time_to_capture_s"] is None
    worst = [dict(e, nz_max_abs=nz) for e, nz in zip(eps, (3.0, 8.5, 7.0), strict=True)]
    assert summarize(worst)["nz_max_abs"] == 8.5
    assert summarize(worst)["nz_max_abs_episode"] == 1  # which episode, to fly it again
    with pytest.raises(ValueError, match="no episodes"):
        summarize([])


def test_an_episode_cut_short_is_no_tracking_success():
    """Captured and in track to the end, but ended by leaving the map: not a success."""
    for word, success in (
        ("time_limit", True),
        ("out_of_bounds", False),
        ("crashed", False),
        ("diverged", False),
    ):
        m = run([1000] * 10, termination=word)
        assert m["captured"] and m["in_track_at_end"]
        assert m["tracking_success"] is success
