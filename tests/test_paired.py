"""Paired comparisons (issue 25 item 3): McNemar's exact test and the paired bootstrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdm_explorer.reports.paired import compare, in_words, mcnemar, paired_bootstrap


def test_mcnemar_counts_the_pairs_and_gives_the_exact_binomial_p():
    """9 episodes won by a alone, 1 by b alone: p = 2 (C(10,0) + C(10,1)) / 2^10, worked by
    hand; the concordant pairs do not move it."""
    a = [True] * 9 + [False] + [True] * 50 + [False] * 40
    b = [False] * 9 + [True] + [True] * 50 + [False] * 40
    r = mcnemar(a, b)
    assert (r["a_only"], r["b_only"], r["both"], r["neither"]) == (9, 1, 50, 40)
    assert r["p_value"] == pytest.approx(2 * (1 + 10) / 2**10, rel=1e-12)
    assert mcnemar(a[:10], b[:10])["p_value"] == r["p_value"]
    assert mcnemar(b, a)["p_value"] == r["p_value"]  # two-sided


def test_mcnemar_without_discordant_pairs_is_p_one_and_lengths_must_match():
    assert mcnemar([True, False], [True, False])["p_value"] == 1.0
    with pytest.raises(ValueError, match="different lengths"):
        mcnemar([True], [True, False])


def test_paired_bootstrap_interval_holds_the_difference_and_shrinks_with_n():
    rng = np.random.default_rng(0)
    base = rng.random(400)
    a, b = base + 0.1 + 0.05 * rng.standard_normal(400), base
    r = paired_bootstrap(a, b)
    assert r["lo"] < r["diff"] < r["hi"]
    assert r["diff"] == pytest.approx(float(np.mean(a - b)))
    assert 0.09 < r["lo"] and r["hi"] < 0.11  # paired: the shared part cancels
    small = paired_bootstrap(a[:40], b[:40])
    assert small["hi"] - small["lo"] > r["hi"] - r["lo"]
    same = paired_bootstrap(a, a)
    assert same == {"diff": 0.0, "lo": 0.0, "hi": 0.0, "level": 0.95}
    assert paired_bootstrap(a, b) == r  # seeded


def test_compare_refuses_runs_of_other_episodes():
    rows = [
        {"seed": 0, "episode": i, "tracking_success": i % 2 == 0, "mean_reward": 0.1 * i}
        for i in range(6)
    ]
    other = [dict(r, episode=r["episode"] + 1) for r in rows]
    with pytest.raises(ValueError, match="is not"):
        compare(rows, other, "sac", "pn")
    with pytest.raises(ValueError, match="same episodes"):
        compare(rows, rows[:5], "sac", "pn")
    c = compare(rows, rows, "sac", "pn")
    assert c["mcnemar_tracking"]["p_value"] == 1.0 and c["tracking_diff"]["diff"] == 0.0
    text = in_words(c)
    assert "`sac` - `pn` on the same 6 episodes" in text and "McNemar p = 1" in text
    assert not math.isnan(c["mar_diff"]["lo"])
