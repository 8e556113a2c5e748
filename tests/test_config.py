"""Configuration: shipped files load, every bad value or combination fails with one line
naming the fields and what is allowed, unknown names list what is available, omitted
scenario keys take the shipped scenario's values."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fdm_explorer
from fdm_explorer.config import (
    MAX_CORNER_FRACTION_OF_R,
    MAX_EPISODE_STEPS,
    TARGET_MODELS,
    EpisodeConfig,
    MapConfig,
    Scenario,
    TargetConfig,
    available_aircraft,
    build_scenario,
    check_fits,
    load_aircraft,
    load_scenario,
)
from fdm_explorer.envs.explorer import ExplorerEnv
from fdm_explorer.sim.engine import TrackingSim

SHIPPED = Path(fdm_explorer.__file__).parent / "scenarios" / "explorer.toml"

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


@pytest.mark.parametrize(
    "section, values, field, allowed",
    [
        ("episode", {"tau_s": -0.4}, "episode.tau_s", "[0, 60]"),
        ("episode", {"level": 7}, "episode.level", "[1, 4]"),
        ("episode", {"level": 0}, "episode.level", "[1, 4]"),
        ("episode", {"capture_distance_m": 0.0}, "episode.capture_distance_m", "(0, "),
        (
            "target",
            {"model": "zigzag"},
            "target.model",
            "one of " + ", ".join(repr(m) for m in TARGET_MODELS),
        ),
        ("target", {"n_f": 0.5}, "target.n_f", "(1, 20]"),
        ("map", {"boundary": "bounce"}, "map.boundary", "'clip', 'terminate'"),
        ("map", {"h_max_m": 400.0}, "map.h_max_m", "must be > h_min_m = 500"),
        ("map", {"h_max_m": 500.0}, "map.h_max_m", "must be > h_min_m = 500"),
    ],
)
def test_scenario_value_errors(scenario, section, values, field, allowed):
    """Out-of-range and unknown values name the field and what is allowed."""
    with pytest.raises(ValueError) as exc:
        scenario.replace(**{section: values})
    msg = one_line(exc)
    assert field in msg and allowed in msg


@pytest.mark.parametrize(
    "text, field, allowed",
    [
        (PAPER_UCAV.replace("n_f = 8.0", "n_f = 0.5"), "n_f", "(1, 20]"),
        (PAPER_UCAV.replace("n_f = 8.0", "n_f = 1.0"), "n_f", "(1, 20]"),
        (PAPER_UCAV.replace("n_f = 8.0\n", ""), "n_f", "(1, 20]"),
        (PAPER_UCAV.replace("v_max_mps = 300.0", "v_max_mps = -1.0"), "v_max_mps", "(0, 2000]"),
        (PAPER_UCAV + "v_min_mps = 400.0\n", "v_min_mps", "<= v_max_mps"),
        (PAPER_UCAV.replace("n_g = 8.0", 'n_g = "8"'), "n_g", "(1, 20]"),
    ],
)
def test_profile_value_errors(tmp_path, text, field, allowed):
    """Bad, missing or mistyped profile values name the field and its allowed range."""
    with pytest.raises(ValueError) as exc:
        load_aircraft(write(tmp_path, text))
    msg = one_line(exc)
    assert re.search(rf"\b{field}\b", msg) and allowed in msg, msg
    assert "'tiny'" in msg


def test_defaults_are_the_shipped_scenario():
    """The dataclass defaults are explorer.toml's values, and the file lists every key:
    what a scenario file leaves out is what the shipped scenario says."""
    assert Scenario() == load_scenario("explorer")
    table = tomllib.loads(SHIPPED.read_text())

    def keys(cls: type, tab: dict, where: str) -> None:
        names = {f.name for f in dataclasses.fields(cls)}
        assert set(tab) == names, f"{where}: {set(tab) ^ names}"
        for f in dataclasses.fields(cls):
            sub = {"map": MapConfig, "episode": EpisodeConfig, "target": TargetConfig}.get(f.name)
            if cls is Scenario and f.name in tab and isinstance(tab[f.name], dict) and sub:
                keys(sub, tab[f.name], f.name)

    keys(Scenario, table, "scenario")


def test_missing_scenario_keys_take_the_defaults(tmp_path):
    """A scenario file may leave keys and sections out; they take the shipped values."""
    sc = load_scenario(
        write(tmp_path, "[episode]\nlevel = 2\n[target]\nspeed_mps = 100.0\n", "part.toml")
    )
    ref = load_scenario("explorer")
    assert (sc.episode.level, sc.target.speed_mps, sc.name) == (2, 100.0, "part")
    assert sc.map == ref.map and sc.origin == ref.origin
    assert sc.episode.capture_distance_m == ref.episode.capture_distance_m
    assert sc.target.model == ref.target.model
    assert load_scenario(write(tmp_path, "", "empty.toml")).map == ref.map


def test_missing_profile_key(tmp_path):
    """Aircraft profiles have no defaults for their limits: a missing one is named."""
    with pytest.raises(ValueError, match=r"aircraft 'nf': n_f is missing"):
        load_aircraft(write(tmp_path, PAPER_UCAV.replace("n_f = 8.0\n", ""), "nf.toml"))
    with pytest.raises(ValueError, match=r"aircraft .j.: jsbsim.model is missing"):
        load_aircraft(write(tmp_path, PAPER_UCAV + "[jsbsim]\nfdm_rate_hz = 60.0\n", "j.toml"))


@pytest.mark.parametrize(
    "text, key, section",
    [
        ("[episode]\nlevels = 2\n", "levels", "episode"),
        ("[map]\nwidth_m = 1.0\n", "width_m", "map"),
        ("colour = 'red'\n", "colour", "scenario"),
    ],
)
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


# ------------------------------------------------------------------ values that do not fit


def corner_limit_half_width(radius_m: float) -> float:
    """Largest half width whose corner is within MAX_CORNER_FRACTION_OF_R of the centre."""
    return MAX_CORNER_FRACTION_OF_R * radius_m / math.sqrt(2.0)


@pytest.mark.parametrize(
    "changes, words",
    [
        # a map wider than the Earth model: z = sqrt((R + h)^2 - x^2 - y^2) is NaN at the corner
        (
            {"map": {"half_width_m": 1e6, "earth_radius_m": 1e5}},
            ["map.half_width_m", "earth_radius_m", "0.05 R"],
        ),
        (
            {"map": {"half_width_m": corner_limit_half_width(6_371_000.0) + 1.0}},
            ["map.half_width_m = 225", "half_width_m <= 225"],
        ),
        # hundreds of millions of steps per episode
        (
            {"episode": {"tau_s": 1e-6}},
            ["episode.duration_s = 400", "tau_s = 1e-06", "4e+08", "1,000,000"],
        ),
        (
            {"episode": {"duration_s": 1e5, "tau_s": 0.09}},
            ["duration_s = 100000", "tau_s = 0.09", "1.11e+06"],
        ),
        (
            {"episode": {"duration_s": 0.3}},
            ["duration_s = 0.3", "shorter than one cycle", "level 3: tau = 0.4"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": 0.4}}},
            ["level_tau_s", "missing level '4'"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": 0.4, "4": 0.2, "5": 0.1}}},
            ["level_tau_s", "unknown level '5'"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": True, "4": 0.2}}},
            ["level_tau_s.3 = True", "(0, 60]"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": "0.4", "4": 0.2}}},
            ["level_tau_s.3 = '0.4'", "(0, 60]"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": 0.0, "4": 0.2}}},
            ["level_tau_s.3 = 0.0", "(0, 60]"],
        ),
        (
            {"episode": {"level_tau_s": {"1": 1.0, "2": 0.8, "3": math.nan, "4": 0.2}}},
            ["level_tau_s.3 = nan"],
        ),
        ({"map": {"spawn_margin_m": 3750.0}}, ["map.spawn_margin_m = 3750", "no room", "7500"]),
        (
            {"map": {"spawn_margin_m": 20.0, "h_min_m": 500.0, "h_max_m": 540.0}},
            ["map.spawn_margin_m = 20", "no room", "altitude band 40"],
        ),
        (
            {"episode": {"capture_distance_m": 30_000.0}},
            ["episode.capture_distance_m = 30000", "diagonal 22500"],
        ),
        (
            {"target": {"model": "weave", "weave_period_s": 0.5}},
            ["target.weave_period_s = 0.5", "2 tau = 0.8"],
        ),
    ],
)
def test_values_that_do_not_fit_together(scenario, changes, words):
    """Values each in range but absurd or NaN-producing together fail with one line that
    names the fields."""
    with pytest.raises(ValueError) as exc:
        scenario.replace(**changes)
    msg = one_line(exc)
    assert all(w in msg for w in words), msg


@pytest.mark.parametrize(
    "changes",
    [
        {"map": {"half_width_m": corner_limit_half_width(6_371_000.0) - 1.0}},
        {"map": {"half_width_m": 150_000.0}},  # the long JSBSim episode's map
        {"episode": {"duration_s": MAX_EPISODE_STEPS * 0.1, "tau_s": 0.1}},
        {"episode": {"duration_s": 0.4}},
        {"episode": {"capture_distance_m": 22_000.0}},
        {"target": {"model": "weave", "weave_period_s": 0.8}},
        {"target": {"model": "random", "weave_period_s": 0.1}},  # only a weave uses the period
    ],
)
def test_values_at_the_limits_load(scenario, changes):
    """Just inside each limit is accepted (the checks are not stricter than documented)."""
    scenario.replace(**changes)


def test_travel_per_cycle_must_fit_the_map(scenario, profile):
    """One cycle of travel at v_max (the boundary term's ramp) must stay under half the
    smallest map extent: 300 m/s x 12.5 s = 3750 m is half the 7.5 km band."""
    check_fits(scenario.replace(episode={"tau_s": 12.4}), profile)
    with pytest.raises(ValueError) as exc:
        check_fits(scenario.replace(episode={"tau_s": 12.5}), profile)
    msg = one_line(exc)
    assert all(w in msg for w in ("v_max_mps = 300", "tau = 12.5", "3750 m", "< 12.5 s")), msg
    with pytest.raises(ValueError, match="v_max_mps = 300 x tau = 20"):
        ExplorerEnv(tau=20.0)
    with pytest.raises(ValueError, match="v_max_mps = 300 x tau = 20"):
        gym.make_vec("fdm_explorer/Explorer-v0", num_envs=2, tau=20.0)


def test_bad_toml_is_one_line(tmp_path):
    for text in ("name = \n", "[map\n"):
        with pytest.raises(ValueError) as exc:
            load_scenario(write(tmp_path, text, "broken.toml"))
        assert "broken.toml: not valid TOML" in one_line(exc)
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError) as exc:
        load_aircraft(path)
    assert "binary.toml: not valid TOML" in one_line(exc)


finite = {"allow_nan": False, "allow_infinity": False}


@st.composite
def scenario_tables(draw: st.DrawFn) -> dict:
    """In-range values, drawn around the limits they must fit (so that both sides of each
    combination check come up): map vs Earth radius, spawn margin vs map, steps per episode,
    capture distance vs map, weave period vs tau."""
    frac = st.floats(0.0, 1.3, **finite)
    radius = 10.0 ** draw(st.floats(5.0, 8.0, **finite))
    near_limit = draw(frac) * MAX_CORNER_FRACTION_OF_R * radius / math.sqrt(2.0)
    anywhere = 10.0 ** draw(st.floats(2.0, 6.0, **finite))  # up to the sphere and beyond
    hw = min(max(draw(st.sampled_from([near_limit, anywhere])), 100.0), 1e6)
    h_min = draw(st.floats(0.0, 9e4, **finite))
    h_max = min(h_min + draw(st.floats(0.0, 2e4, **finite)), 1e5)
    margin = min(draw(frac) * 0.5 * min(2.0 * hw, max(h_max - h_min, 0.0)), 1e5)
    tau = draw(
        st.sampled_from([0.0, 0.2, 0.4, 1.0])
        | st.floats(1e-4, 60.0, **finite)
        | st.floats(-7.0, 1.7, **finite).map(lambda e: 10.0**e)
    )
    cycle = tau or 0.4
    duration = min(max(cycle * 10.0 ** draw(st.floats(-0.5, 9.0, **finite)), 1e-3), 1e5)
    diag = math.sqrt(8.0 * hw**2 + max(h_max - h_min, 0.0) ** 2)
    return {
        "map": {
            "half_width_m": hw,
            "h_min_m": h_min,
            "h_max_m": h_max,
            "earth_radius_m": radius,
            "spawn_margin_m": margin,
            "boundary": draw(st.sampled_from(["clip", "terminate"])),
        },
        "episode": {
            "duration_s": duration,
            "tau_s": tau,
            "capture_distance_m": min(max(draw(frac) * diag, 1.0), 1e6),
        },
        "target": {
            "model": draw(st.sampled_from(TARGET_MODELS)),
            "weave_period_s": min(max(draw(frac) * 4.0 * cycle, 1e-3), 1e4),
        },
    }


@given(table=scenario_tables())
def test_any_accepted_scenario_flies_finite(table):
    """Any combination of in-range values either fails with one line or flies: finite
    observations, rewards and positions for the first steps, a bounded number of steps."""
    prof = load_aircraft("paper-ucav")
    try:
        sc = load_scenario("explorer").replace(**table)
        check_fits(sc, prof)
    except ValueError as exc:
        assert "\n" not in str(exc)
        return
    assert 1 <= sc.episode.max_steps <= MAX_EPISODE_STEPS
    sim = TrackingSim(sc, prof, "kinematic", 2)
    rng = np.random.default_rng(0)
    assert np.isfinite(sim.reset(rng)).all()
    for _ in range(min(sc.episode.max_steps, 5)):
        res = sim.step(rng.uniform(-1.0, 1.0, (2, 3)))
        assert np.isfinite(res.obs).all() and np.isfinite(res.reward).all()
        assert np.isfinite(sim.ucav.pos_m).all() and np.isfinite(sim.target.pos_m).all()


# ------------------------------------------------------------------ overrides and back ends


def test_jsbsim_rejects_an_explicit_clip():
    """JSBSim cannot clip: an explicit clip is an error (env, vector env, CLI alike); a
    scenario saying clip flies terminate, and the scenario returned says so."""
    with pytest.raises(ValueError) as exc:
        build_scenario(boundary="clip", dynamics="jsbsim")
    assert "boundary 'clip'" in one_line(exc) and "jsbsim" in str(exc.value)
    with pytest.raises(ValueError, match="boundary 'clip' is not available"):
        gym.make(fdm_explorer.ENV_ID, dynamics="jsbsim", boundary="clip")
    with pytest.raises(ValueError, match="boundary 'clip' is not available"):
        gym.make_vec(fdm_explorer.ENV_ID, num_envs=2, dynamics="jsbsim", boundary="clip")
    assert build_scenario(dynamics="jsbsim").map.boundary == "terminate"
    assert build_scenario(boundary="terminate", dynamics="jsbsim").map.boundary == "terminate"
    assert build_scenario(boundary="clip").map.boundary == "clip"


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"dynamics": "xplane"}, ["dynamics 'xplane'", "kinematic, jsbsim"]),
        ({"scenario": 5}, ["scenario must be", "5"]),
    ],
)
def test_build_scenario_bad_arguments(kwargs, words):
    with pytest.raises(ValueError) as exc:
        build_scenario(**kwargs)
    msg = one_line(exc)
    assert all(w in msg for w in words), msg


# ------------------------------------------------------------------ the env's manual


def test_env_docstring_quotes_the_shipped_scenario(scenario):
    """The numbers the ExplorerEnv docstring quotes are those of the shipped scenario and
    profiles (they are written as "the scenario's X (value)")."""
    doc = " ".join(ExplorerEnv.__doc__.split())
    m, ep, tg = scenario.map, scenario.episode, scenario.target
    taus = " / ".join(f"{ep.level_tau_s[k]:.1f}" for k in ("1", "2", "3", "4"))
    quoted = [
        f"``2 * map.half_width_m`` ({m.width_m / 1000:g} km)",
        f"``map.h_max_m - map.h_min_m`` ({m.height_m / 1000:g} km, from {m.h_min_m:g} m to "
        f"{m.h_max_m:g} m)",
        f"{load_aircraft('paper-ucav').v_max_mps:g} m/s for ``paper-ucav``, "
        f"{load_aircraft('f16').v_max_mps:g} m/s for ``f16``",
        f"``episode.capture_distance_m`` ({ep.capture_distance_m:g} m)",
        f"``map.spawn_margin_m`` ({m.spawn_margin_m:g} m)",
        f"``+-episode.initial_flight_path_max_deg`` ({ep.initial_flight_path_max_deg:g} deg",
        f"(``target.speed_mps``, {tg.speed_mps:g} m/s; ``target.evasive_speed_mps`` for "
        f"``evasive``, {tg.evasive_speed_mps:g} m/s)",
        f"``episode.duration_s`` ({ep.duration_s:g} s)",
        f"({ep.max_steps} at level {ep.level})",
        f"``episode.level_tau_s`` of each ({taus} s); default ``episode.level`` ({ep.level})",
        f"default ``target.model``, ``{tg.model}``",
        f"the scenario's ``aircraft``, ``{scenario.aircraft}``",
        f"default ``map.boundary``, ``{m.boundary}``",
    ]
    missing = [q for q in quoted if q not in doc]
    assert not missing, missing


@pytest.mark.parametrize("name", ["/etc/passwd", "../explorer", "explorer/"])
def test_a_name_is_a_shipped_scenario_or_a_toml_path(name):
    """A name without ``.toml`` must be a shipped scenario; the error lists them."""
    with pytest.raises(ValueError) as exc:
        load_scenario(name)
    assert "available: explorer, explorer-f16, or the path of a .toml file" in one_line(exc)


@pytest.mark.parametrize("name", ["/tmp/f16", "../aircraft/f16", "canonical-ic"])
def test_a_name_is_a_shipped_profile_or_a_toml_path(name):
    with pytest.raises(ValueError) as exc:
        load_aircraft(name)
    assert "available: f16, f16-twin, paper-ucav, or the path of a .toml file" in one_line(exc)


def test_interval_fields_of_the_schema():
    """schema.interval: open and closed ends, unbounded ends, symbolic bounds resolved from
    the symbols given to check_value (unbounded without them)."""
    import dataclasses

    from fdm_explorer.config.schema import check_value, interval

    @dataclasses.dataclass
    class Gains:
        a: float = interval("(0, 1]")
        b: float = interval("[-1, n_f - 1)")
        c: float = interval("(-inf, 0]")

    meta = {f.name: f.metadata for f in dataclasses.fields(Gains)}
    assert check_value(1, float, meta["a"], "a") == 1.0
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match=r"a = .* is out of range \(0, 1\]"):
            check_value(bad, float, meta["a"], "a")
    assert check_value(100.0, float, meta["b"], "b") == 100.0  # no n_f: the bound is open
    with pytest.raises(
        ValueError,
        match=r"is out of range \[-1, n_f - 1\) = \[-1, 5\] for "
        r"n_f = 6",
    ):
        check_value(5.0, float, meta["b"], "b", {"n_f": 6.0})
    assert check_value(4.9, float, meta["b"], "b", {"n_f": 6.0}) == 4.9
    assert check_value(-1e300, float, meta["c"], "c") == -1e300
    with pytest.raises(ValueError, match="must be finite"):
        check_value(math.nan, float, meta["c"], "c")
    with pytest.raises(ValueError, match="must start with"):
        interval("0, 1")
