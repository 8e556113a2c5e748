"""Configuration: shipped files load, every bad value fails with one line naming the field
and the allowed range, unknown names list what is available."""

from __future__ import annotations

import re

import pytest

from fdm_explorer.config import (
    TARGET_MODELS,
    available_aircraft,
    load_aircraft,
    load_scenario,
)

PAPER_UCAV = """\
name = "tiny"
n_f = 8.0
n_g = 8.0
v_max_mps = 300.0
"""


def write(tmp_path, text: str, name: str = "tiny.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    return msg


def test_shipped_scenario_matches_spec(scenario):
    """The shipped scenario is the SPEC's map, episode and levels."""
    m, ep = scenario.map, scenario.episode
    assert (m.half_width_m, m.h_min_m, m.h_max_m) == (7500.0, 500.0, 8000.0)
    assert m.width_m == 15_000.0 and m.height_m == 7_500.0
    assert ep.capture_distance_m == 3000.0 and ep.duration_s == 400.0
    for level, tau, steps in [(1, 1.0, 400), (2, 0.8, 500), (3, 0.4, 1000), (4, 0.2, 2000)]:
        e = scenario.replace(episode={"level": level}).episode
        assert (e.cycle_s, e.max_steps) == (tau, steps)


def test_tau_overrides_level(scenario):
    """A positive ``tau_s`` replaces the level's cycle; max steps follow 400 / tau."""
    e = scenario.replace(episode={"level": 1, "tau_s": 0.25}).episode
    assert e.cycle_s == 0.25
    assert e.max_steps == 1600  # 400 s / 0.25 s


def test_paper_profile(profile):
    assert (profile.n_f, profile.n_g, profile.v_max_mps) == (8.0, 8.0, 300.0)
    assert profile.start_speed_mps == profile.v_max_mps


def test_profile_from_path(tmp_path):
    """A minimal profile file loads; omitted fields take their defaults."""
    prof = load_aircraft(write(tmp_path, PAPER_UCAV))
    assert prof.name == "tiny" and prof.v_min_mps == 0.0
    assert prof.start_speed_mps == 300.0


@pytest.mark.parametrize("section, values, field, allowed", [
    ("episode", {"tau_s": -0.4}, "episode.tau_s", "[0, 60]"),
    ("episode", {"level": 7}, "episode.level", "[1, 4]"),
    ("episode", {"level": 0}, "episode.level", "[1, 4]"),
    ("episode", {"capture_distance_m": 0.0}, "episode.capture_distance_m", "(0, "),
    ("target", {"model": "zigzag"}, "target.model",
     "one of " + ", ".join(repr(m) for m in TARGET_MODELS)),
    ("target", {"n_f": 0.5}, "target.n_f", "(1, 20]"),
    ("map", {"boundary": "bounce"}, "map.boundary", "'clip', 'terminate'"),
    ("map", {"h_max_m": 400.0}, "map.h_max_m", "must be > h_min_m = 500"),
    ("map", {"h_max_m": 500.0}, "map.h_max_m", "must be > h_min_m = 500"),
])
def test_scenario_value_errors(scenario, section, values, field, allowed):
    """Out-of-range and unknown values name the field and what is allowed."""
    with pytest.raises(ValueError) as exc:
        scenario.replace(**{section: values})
    msg = one_line(exc)
    assert field in msg and allowed in msg


@pytest.mark.parametrize("text, field, allowed", [
    (PAPER_UCAV.replace("n_f = 8.0", "n_f = 0.5"), "n_f", "(1, 20]"),
    (PAPER_UCAV.replace("n_f = 8.0", "n_f = 1.0"), "n_f", "(1, 20]"),
    (PAPER_UCAV.replace("n_f = 8.0\n", ""), "n_f", "(1, 20]"),
    (PAPER_UCAV.replace("v_max_mps = 300.0", "v_max_mps = -1.0"), "v_max_mps", "(0, 2000]"),
    (PAPER_UCAV + "v_min_mps = 400.0\n", "v_min_mps", "<= v_max_mps"),
    (PAPER_UCAV.replace("n_g = 8.0", 'n_g = "8"'), "n_g", "(1, 20]"),
])
def test_profile_value_errors(tmp_path, text, field, allowed):
    """Bad, missing or mistyped profile values name the field and its allowed range."""
    with pytest.raises(ValueError) as exc:
        load_aircraft(write(tmp_path, text))
    msg = one_line(exc)
    assert re.search(rf"\b{field}\b", msg) and allowed in msg, msg
    assert "'tiny'" in msg


def test_missing_scenario_key(tmp_path):
    """A required key that is absent is named."""
    text = '[episode]\nlevel = 2\n[target]\nspeed_mps = 100.0\n'
    load_scenario(write(tmp_path, text, "ok.toml"))  # every section field has a default
    with pytest.raises(ValueError, match=r"aircraft 'nf': n_f is missing"):
        load_aircraft(write(tmp_path, PAPER_UCAV.replace("n_f = 8.0\n", ""), "nf.toml"))


@pytest.mark.parametrize("text, key, section", [
    ("[episode]\nlevels = 2\n", "levels", "episode"),
    ("[map]\nwidth_m = 1.0\n", "width_m", "map"),
    ("colour = 'red'\n", "colour", "scenario"),
])
def test_unknown_scenario_key(tmp_path, text, key, section):
    """An unknown key is named, with the keys that are allowed there."""
    with pytest.raises(ValueError) as exc:
        load_scenario(write(tmp_path, text, "s.toml"))
    msg = one_line(exc)
    assert repr(key) in msg and section in msg and "known:" in msg


def test_unknown_profile_key(tmp_path):
    with pytest.raises(ValueError, match=r"unknown key 'mass_kg' \(known: .*n_f"):
        load_aircraft(write(tmp_path, PAPER_UCAV + "mass_kg = 9000.0\n"))


def test_unknown_aircraft_lists_available():
    """An unknown profile name lists every shipped profile."""
    names = available_aircraft()
    assert {"paper-ucav", "f16"} <= set(names)
    with pytest.raises(ValueError) as exc:
        load_aircraft("concorde")
    msg = one_line(exc)
    assert "'concorde'" in msg and all(n in msg for n in names)


def test_unknown_scenario_lists_available():
    with pytest.raises(ValueError) as exc:
        load_scenario("moon")
    msg = one_line(exc)
    assert "'moon'" in msg and "available: " in msg and "explorer" in msg


def test_missing_files(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_scenario(tmp_path / "none.toml")
    with pytest.raises(ValueError, match="not found"):
        load_aircraft(tmp_path / "none.toml")


def test_replace_does_not_mutate(scenario):
    """``replace`` returns a validated copy; the original keeps its values."""
    new = scenario.replace(episode={"level": 1}, target={"model": "weave"})
    assert (new.episode.level, new.target.model) == (1, "weave")
    assert (scenario.episode.level, scenario.target.model) == (3, "random")
