"""The load-factor clamp under attack (issue 25): |Nz| <= n_f + 0.1 g on JSBSim for command
sequences built to break it (:mod:`fdm_explorer.studies.nz_search`, small here), for 40
episodes of each guidance law and the shipped report's 1000, and the sustained full pull
still reaching its load factor."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jsbsim")

from fdm_explorer.studies import nz_envelope  # noqa: E402
from fdm_explorer.studies import nz_search as ns  # noqa: E402

# |Ny| bound of the JSBSim tests (tests/test_jsbsim_backend.py: NY_MAX_G).
NY_MAX_G = 2.5
# The sustained full pull before the issue-25 clamp (data/nz-envelope.txt at commit
# 88f9f0b), (speed [m/s], height [m]) -> g; the clamp may cost it at most 0.3 g.
FULL_PULL_BEFORE_G = {(300.0, 3000.0): 7.63, (350.0, 2000.0): 7.62}


@pytest.fixture(scope="module")
def search():
    return ns.Searcher()


def test_the_sequence_that_broke_the_clamp_holds_it_now(search):
    """``pursuit-speed``'s worst episode of the shipped report (8.75 g), its last 20 agent
    steps from a trimmed start (``KNOWN_BREAKS``: 8.25 g before the fix, when the roll
    authority toggled with the g headroom and pumped a pitch limit cycle), and three ES
    generations around it: within the clamp."""
    known = search.fly(ns.known_breaks())
    assert all(c.nz <= search.limit_g for c in known), [(c.label, c.nz) for c in known]
    found = ns.es_from(search, ns.known_breaks(), np.random.default_rng(25), generations=3)
    assert found.nz <= search.limit_g, found.nz
    assert found.ny <= NY_MAX_G


def test_small_random_search_holds_the_clamp(search):
    """A short (1+1)-ES over piecewise-constant command sequences from random fast, low
    starts (48 sequences of 10 s) finds no |Nz| past the clamp and no |Ny| past its bound."""
    search.evaluations = 0
    best = ns.es_random(search, np.random.default_rng(25), 48, "nz", search.sc.map.h_min_m)
    assert best.nz > search.prof.n_f - 1.0  # it did pull hard
    assert best.nz <= search.limit_g, (best.nz, best.pos, best.vel, best.genes)
    assert best.ny <= NY_MAX_G


@pytest.mark.slow
@pytest.mark.parametrize("law", ns.LAWS)
def test_search_seeded_from_the_worst_episode_of_each_law(search, law):
    """The worst of 8 JSBSim ``explorer-f16`` episodes of ``law`` (its first 300 agent
    steps), then two ES generations on the 10 s before its peak: within the clamp."""
    ep = ns.law_episodes(search, law, 8, seed=25, max_steps=300)
    assert ep.nz <= search.limit_g, ep.label
    found = ns.es_window(search, ep, np.random.default_rng(25), generations=2)
    assert found.nz <= search.limit_g, (ep.label, found.nz)
    assert found.ny <= NY_MAX_G


@pytest.mark.slow
@pytest.mark.parametrize("law", ns.LAWS)
def test_40_episodes_of_each_law_hold_the_clamp(search, law):
    """40 full JSBSim episodes of ``explorer-f16`` per guidance law, from a seed no report
    flies, as ``evaluate`` flies them (2 worker processes): |Nz| within n_f + 0.1 g on every
    FDM step. (The shipped report's 1000 per policy are checked below, without flying.)"""
    from fdm_explorer.evaluation.runner import evaluate

    s = evaluate(law, dynamics="jsbsim", scenario="explorer-f16", episodes=40, seed=2025, workers=2)
    assert s["nz_max_abs"] <= search.limit_g, (law, s["nz_max_abs"], s["nz_max_abs_episode"])


def test_the_shipped_jsbsim_report_holds_the_clamp_on_every_episode(search):
    """The JSBSim report's 1000 test episodes of each law and of the agent (7000, flown by
    this code: tests/test_regenerate.py holds its step current) stay within the clamp."""
    import json
    from pathlib import Path

    rep = Path(__file__).resolve().parents[1] / "data" / "agents" / "sac-jsbsim-level3.json"
    rows = json.loads(rep.read_text())["evaluations"]["random-aircraft"]
    assert {r["policy"] for r in rows} >= {*ns.LAWS, "sac-jsbsim-level3"}
    assert all(r["episodes"] == 1000 for r in rows)
    worst = {r["policy"]: r["nz_max_abs"] for r in rows}
    assert max(worst.values()) <= search.limit_g, worst


def test_sustained_full_pull_keeps_its_load_factor(search):
    """Normal = +1 held 3 s from level flight (:mod:`fdm_explorer.studies.nz_envelope`'s
    figure, nz over the last 1.2 s) reaches within 0.3 g of what it reached before the
    issue-25 clamp (data/nz-envelope.txt), and stays within the clamp."""
    got = {(v, h): nz for v, h, nz in nz_envelope.sustained_pull(search.prof)}
    for point, before in FULL_PULL_BEFORE_G.items():
        assert before - 0.3 <= got[point] <= search.limit_g, (point, got[point])
