"""JSBSim back end: files, FDM reuse, level flight, NaN/crash, argument errors, nz bound."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("jsbsim")

from fdm_explorer.config import JsbsimSettings, OriginConfig, load_aircraft  # noqa: E402
from fdm_explorer.core.command import AccelerationCommand  # noqa: E402
from fdm_explorer.dynamics.base import ResetNeeded, Status  # noqa: E402
from fdm_explorer.dynamics.jsbsim_backend import (  # noqa: E402
    CRASH_HEIGHT_M,
    MAX_PLAUSIBLE_HEIGHT_M,
    JsbsimDynamics,
)

TAU_S = 0.4
POS_M = np.array([[0.0, 0.0, 3000.0]])
VEL_MPS = np.array([[250.0, 0.0, 0.0]])  # east
# Straight and level under a zero command over 20 s: JSBSim's trim leaves residual
# pitch/thrust errors of order 1e-3, i.e. a few metres of height per 20 s at 250 m/s.
LEVEL_DH_TOL_M = 15.0
LEVEL_HEADING_TOL_DEG = 0.5
LEVEL_SPEED_TOL_MPS = 1.0
# The autopilot's guarantee: achieved |Nz| <= n_f + NZ_TOL_G on every FDM step, whatever
# the command (the nz target stops at n_f - nz_margin_g, the g-limiter acts above n_f -
# nz_limit_margin_g, roll authority and speed brake yield to the g headroom; autopilot.py's
# module docstring has the measured figures: worst 7.9-8.0 g).
NZ_TOL_G = 0.1
# A sustained full pull reaches at least n_f - this where the energy is there.
NZ_AUTHORITY_G = 0.5
# |Ny| under the same commands (sideslip -> rudder loop): measured worst 2.02 g.
NY_MAX_G = 2.5


@pytest.fixture(scope="module")
def profile():
    return load_aircraft("f16")


@pytest.fixture(scope="module")
def dyn(profile):
    return JsbsimDynamics(1, TAU_S, profile, OriginConfig())


def heading_deg(vel: np.ndarray) -> float:
    return math.degrees(math.atan2(vel[0], vel[1]))


def test_no_file_in_working_directory(profile, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    d = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    d.reset(POS_M, VEL_MPS)
    for _ in range(10):
        d.step(np.zeros((1, 3)))
    assert list(tmp_path.iterdir()) == []
    out, err = capfd.readouterr()
    assert out == "" and err == "", "JSBSim printed something"


def test_one_fdm_reused_across_resets(dyn):
    fdm = dyn._fdm(0)
    for h in (2000.0, 4000.0):
        dyn.reset(np.array([[100.0, -200.0, h]]), np.array([[0.0, 200.0, 0.0]]))
        assert dyn._fdm(0) is fdm
        np.testing.assert_allclose(dyn.pos_m[0], [100.0, -200.0, h], atol=0.5)
        np.testing.assert_allclose(dyn.vel_mps[0], [0.0, 200.0, 0.0], atol=0.5)
        assert dyn.status[0] == Status.OK
        assert dyn.property_value(0, "gear/gear-pos-norm") == 0.0


def test_zero_command_flies_straight_and_level(dyn):
    dyn.reset(POS_M, VEL_MPS)
    assert dyn.trimmed[0]
    for _ in range(round(20.0 / TAU_S)):
        dyn.step(np.zeros((1, 3)))
        assert dyn.status[0] == Status.OK
    assert abs(dyn.pos_m[0, 2] - POS_M[0, 2]) < LEVEL_DH_TOL_M
    assert abs(heading_deg(dyn.vel_mps[0]) - heading_deg(VEL_MPS[0])) < LEVEL_HEADING_TOL_DEG
    assert abs(np.linalg.norm(dyn.vel_mps[0]) - 250.0) < LEVEL_SPEED_TOL_MPS
    assert abs(dyn.pos_m[0, 0] - 250.0 * 20.0) < 20.0  # it went east at 250 m/s
    assert abs(dyn.nz[0] - 1.0) < 0.05 and abs(dyn.ny[0]) < 0.05
    np.testing.assert_allclose(dyn.acc_mps2[0], 0.0, atol=0.2)


def test_nan_state_diverges_with_finite_outputs(dyn):
    dyn.reset(POS_M, VEL_MPS)
    dyn.step(np.zeros((1, 3)))
    before = dyn.pos_m.copy()
    dyn._fdm(0)["position/h-sl-ft"] = math.nan
    dyn.step(np.zeros((1, 3)))
    assert dyn.status[0] == Status.DIVERGED
    for arr in (dyn.pos_m, dyn.vel_mps, dyn.acc_mps2, dyn.nz, dyn.ny):
        assert np.all(np.isfinite(arr))
    np.testing.assert_array_equal(dyn.pos_m, before)
    dyn.step(np.zeros((1, 3)))  # a no-op until reset
    assert dyn.status[0] == Status.DIVERGED
    np.testing.assert_array_equal(dyn.pos_m, before)
    dyn.reset(POS_M, VEL_MPS)  # and reset recovers
    assert dyn.status[0] == Status.OK


def test_ground_contact_crashes(dyn):
    dyn.reset(np.array([[0.0, 0.0, 150.0]]), np.array([[200.0, 0.0, -80.0]]))  # diving
    push = np.array([[0.0, 0.0, -9.8]])  # keep the dive going
    for _ in range(20):
        dyn.step(push)
        if dyn.status[0] != Status.OK:
            break
    assert dyn.status[0] == Status.CRASHED
    assert np.all(np.isfinite(dyn.pos_m)) and dyn.pos_m[0, 2] <= CRASH_HEIGHT_M
    frozen = dyn.pos_m.copy()
    dyn.step(push)
    np.testing.assert_array_equal(dyn.pos_m, frozen)


def test_rate_not_dividing_tau(profile):
    with pytest.raises(ValueError, match=r"120.*0\.41|0\.41.*120"):
        JsbsimDynamics(1, 0.41, profile, OriginConfig())


def test_unknown_model(profile):
    bad = dataclasses.replace(profile, jsbsim=JsbsimSettings(model="no-such-plane"))
    with pytest.raises(ValueError, match="no-such-plane"):
        JsbsimDynamics(1, TAU_S, bad, OriginConfig())


def test_two_aircraft_and_mask(profile):
    d = JsbsimDynamics(2, TAU_S, profile, OriginConfig())
    d.reset(
        np.array([[0.0, 0.0, 3000.0], [1000.0, 0.0, 4000.0]]),
        np.array([[250.0, 0.0, 0.0], [0.0, 250.0, 0.0]]),
    )
    d.step(np.zeros((2, 3)))
    other = d.pos_m[1].copy()
    d.reset(
        np.array([[0.0, 0.0, 2000.0], [0.0, 0.0, 0.0]]),
        np.zeros((2, 3)) + 200.0,
        mask=np.array([True, False]),
    )
    np.testing.assert_allclose(d.pos_m[0, 2], 2000.0, atol=0.5)
    np.testing.assert_array_equal(d.pos_m[1], other)


def _fly(d: JsbsimDynamics, cmds: np.ndarray) -> np.ndarray:
    """Fly the (k, 3) ENU commands; every state array after every step, stacked."""
    out = []
    for c in cmds:
        d.step(c[None])
        out.append(
            np.concatenate(
                [d.pos_m[0], d.vel_mps[0], d.acc_mps2[0], [d.nz[0], d.ny[0], d.status[0]]]
            )
        )
    return np.array(out)


def test_reset_is_bit_identical_whatever_was_flown_before(profile, dyn):
    """Same (pos, vel) -> identical trajectory, after another episode, a NaN divergence or
    a crash, and identical to a fresh FGFDMExec's."""
    rng = np.random.default_rng(3)
    state = (np.array([[2552.9, -6246.5, 2432.3]]), np.array([[-100.2, -229.0, 10.0]]))
    cmds = rng.uniform(-60.0, 60.0, size=(20, 3))
    fresh = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    fresh.reset(*state)
    reference = _fly(fresh, cmds)
    dyn.reset(np.array([[0.0, 0.0, 6000.0]]), np.array([[350.0, 0.0, 0.0]]))
    _fly(dyn, rng.uniform(-80.0, 80.0, size=(15, 3)))  # episode A
    for dirty in ("none", "nan", "crash"):
        if dirty == "nan":
            dyn._fdm(0)["position/h-sl-ft"] = math.nan
            _fly(dyn, np.zeros((2, 3)))
        elif dirty == "crash":
            dyn.reset(np.array([[0.0, 0.0, 150.0]]), np.array([[200.0, 0.0, -80.0]]))
            _fly(dyn, np.tile([0.0, 0.0, -9.8], (20, 1)))
        dyn.reset(*state)
        np.testing.assert_array_equal(_fly(dyn, cmds), reference, err_msg=dirty)


def test_gym_env_checker_passes():
    gym = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    import fdm_explorer  # noqa: F401  (registers the env)

    env = gym.make("fdm_explorer/Explorer-v0", dynamics="jsbsim", level=3)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize(
    "speed_mps, height_m, seed, hold",
    [
        (250.0, 6000.0, 1, 3),
        (350.0, 6000.0, 2, 3),
        (250.0, 1500.0, 2, 1),
        (150.0, 4000.0, 1003, 3),
        (250.0, 4000.0, 1001, 3),
        (250.0, 1500.0, 2002, 3),
    ],
)
def test_saturated_commands_respect_load_limits(profile, dyn, speed_mps, height_m, seed, hold):
    """Random corners (70 %) or interior points of the command box, held ``hold`` agent
    steps each, for 30 s (a subset of the kind of episodes NZ_TOL_G was measured on)."""
    rng = np.random.default_rng(seed)
    box = AccelerationCommand(profile.n_f, profile.n_g)
    dyn.reset(np.array([[0.0, 0.0, height_m]]), np.array([[speed_mps, 0.0, 0.0]]))
    peak = peak_y = 0.0
    for k in range(round(30.0 / TAU_S)):
        if k % hold == 0:
            action = (
                rng.choice([-1.0, 1.0], size=(1, 3))
                if rng.random() < 0.7
                else rng.uniform(-1.0, 1.0, size=(1, 3))
            )
        dyn.step(box.to_enu(action, dyn.vel_mps))
        if dyn.status[0] == Status.CRASHED:
            break  # random commands may fly into the ground (the contact step is not counted)
        assert dyn.status[0] == Status.OK
        peak = max(peak, abs(dyn.nz[0]))
        peak_y = max(peak_y, abs(dyn.ny[0]))
    assert peak <= profile.n_f + NZ_TOL_G
    assert peak_y <= NY_MAX_G
    assert peak > 0.6 * profile.n_f  # it did pull hard (less at 150 m/s: alpha limit)


@pytest.mark.parametrize(
    "dive_deg, height_m, rotate_rad",
    [
        (45.0, 1500.0, 0.0),
        (60.0, 2000.0, 0.0),
        (60.0, 3000.0, 0.2),
        (84.0, 3500.0, 0.2),
    ],
)
def test_steep_fast_dive_pull_out_respects_load_limits(
    profile, dyn, dive_deg, height_m, rotate_rad
):
    """Saturated upward command from a steep dive at 380 m/s and low altitude (dynamic
    pressure up to ~85 kPa, three times the nz gains' reference): the case of guidance
    pulling out toward the map's floor. The lift direction may first rotate (``rotate_rad``
    per agent step, as guidance turning in the dive does), which near the vertical is
    where the Euler bank is singular. The back end's ``nz``/``ny`` are the largest |.| over
    each agent step's FDM steps, so every FDM step is checked. Before the fix, the nz loop's
    proportional gain at this dynamic pressure sustained an elevator limit cycle (nz
    swinging between -3 g and 12.8 g every 0.4 s) once a large transient had excited it."""
    box = AccelerationCommand(profile.n_f, profile.n_g)
    gamma = math.radians(-dive_deg)
    dyn.reset(
        np.array([[0.0, 0.0, height_m]]),
        np.array([[0.0, 380.0 * math.cos(gamma), 380.0 * math.sin(gamma)]]),
    )
    peak = peak_y = 0.0
    for k in range(30):
        ang = rotate_rad * min(k, 10)
        action = (
            np.array([[math.sin(ang), 0.0, math.cos(ang)]])
            if k < 10
            else np.array([[0.0, 0.0, 1.0]])
        )
        dyn.step(box.to_enu(action, dyn.vel_mps))
        assert dyn.status[0] == Status.OK, (k, dyn.pos_m[0])
        peak = max(peak, abs(dyn.nz[0]))
        peak_y = max(peak_y, abs(dyn.ny[0]))
    assert peak <= profile.n_f + NZ_TOL_G
    assert peak_y <= NY_MAX_G
    assert peak > 0.8 * profile.n_f  # it did pull hard
    assert dyn.vel_mps[0, 2] > -0.1 * np.linalg.norm(dyn.vel_mps[0])  # and pulled out


# ------------------------------------------------------------------ reset contract, envelope


def test_masked_reset_takes_rows_of_the_mask(profile):
    """The Dynamics contract: with a mask of k rows, (k, 3) arrays are those rows in order
    (what TrackingSim's partial reset passes; it used to fail with a reshape error), and
    (n, 3) arrays have their other rows ignored."""
    d = JsbsimDynamics(3, TAU_S, profile, OriginConfig())
    d.reset(
        np.array([[0.0, 0.0, 3000.0], [1000.0, 0.0, 4000.0], [0.0, 1000.0, 5000.0]]),
        np.array([[250.0, 0.0, 0.0], [0.0, 250.0, 0.0], [-250.0, 0.0, 0.0]]),
    )
    d.step(np.zeros((3, 3)))
    middle = d.pos_m[1].copy()
    mask = np.array([True, False, True])
    d.reset(
        np.array([[10.0, 20.0, 2000.0], [30.0, 40.0, 6000.0]]),
        np.array([[0.0, 200.0, 0.0], [200.0, 0.0, 0.0]]),
        mask,
    )
    np.testing.assert_allclose(
        d.pos_m[[0, 2]], [[10.0, 20.0, 2000.0], [30.0, 40.0, 6000.0]], atol=0.5
    )
    np.testing.assert_allclose(d.vel_mps[0], [0.0, 200.0, 0.0], atol=0.5)
    np.testing.assert_array_equal(d.pos_m[1], middle)
    with pytest.raises(ValueError, match=r"shape \(1, 3\), expected \(3, 3\) or \(2, 3\)"):
        d.reset(np.zeros((1, 3)), np.zeros((1, 3)), mask)
    with pytest.raises(ValueError, match="bool array of shape"):
        d.reset(np.zeros((2, 3)), np.zeros((2, 3)), np.array([0, 2]))


def test_step_before_reset_raises(profile):
    """A fresh back end has no initial state (JSBSim would fly from the Earth's centre)."""
    d = JsbsimDynamics(2, TAU_S, profile, OriginConfig())
    with pytest.raises(ResetNeeded, match=r"aircraft \[0, 1\] were never reset.*reset\("):
        d.step(np.zeros((2, 3)))
    d.reset(POS_M, VEL_MPS, np.array([True, False]))
    with pytest.raises(ValueError, match=r"aircraft \[1\] were never reset"):
        d.step(np.zeros((2, 3)))
    with pytest.raises(ResetNeeded):
        d.step_hold_targets()
    d.reset(POS_M, VEL_MPS, np.array([False, True]))
    d.step(np.zeros((2, 3)))
    assert (d.status == Status.OK).all()


@pytest.mark.parametrize(
    "pos, vel, words",
    [
        ([0.0, 0.0, -100.0], [250.0, 0.0, 0.0], ["h = -100 m", "ground contact", "(6, 15240]"]),
        ([0.0, 0.0, CRASH_HEIGHT_M], [250.0, 0.0, 0.0], ["h = 6 m", "ground contact"]),
        ([0.0, 0.0, 15300.0], [250.0, 0.0, 0.0], ["h = 15300 m", "above the ceiling", "15240"]),
        ([0.0, 0.0, 3000.0], [100.0, 0.0, 0.0], ["speed 100 m/s", "[120, 400]"]),
        ([0.0, 0.0, 3000.0], [0.0, 0.0, 450.0], ["speed 450 m/s", "[120, 400]"]),
        ([0.0, 0.0, 3000.0], [0.0, 0.0, 0.0], ["zero velocity"]),
        ([0.0, math.nan, 3000.0], [250.0, 0.0, 0.0], ["non-finite"]),
    ],
)
def test_start_outside_envelope_rejected(profile, pos, vel, words):
    """Underground, above the profile's ceiling, outside [v_min, v_max]: one line, and no
    aircraft changed (the good row 0 of the same reset is not applied either)."""
    d = JsbsimDynamics(2, TAU_S, profile, OriginConfig())
    d.reset(np.array([[0.0, 0.0, 3000.0]] * 2), np.array([[250.0, 0.0, 0.0]] * 2))
    before = d.pos_m.copy()
    with pytest.raises(ValueError) as err:
        d.reset(np.array([[500.0, 0.0, 2000.0], pos]), np.array([[250.0, 0.0, 0.0], vel]))
    msg = str(err.value)
    assert "\n" not in msg and "aircraft 1" in msg and all(w in msg for w in words), msg
    np.testing.assert_array_equal(d.pos_m, before)


def test_envelope_edges_accepted(profile):
    d = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    d.check_start(np.array([[0.0, 0.0, 15240.0]]), np.array([[400.0, 0.0, 0.0]]))
    d.check_start(np.array([[0.0, 0.0, CRASH_HEIGHT_M + 0.01]]), np.array([[120.0, 0.0, 0.0]]))


def test_ceiling_is_above_sea_level(profile):
    """The ceiling is an altitude: over high ground less height above the map is flyable."""
    d = JsbsimDynamics(1, TAU_S, profile, OriginConfig(ground_alt_m=5000.0))
    assert d.start_h_max_m == pytest.approx(10240.0)
    with pytest.raises(ValueError, match="h = 11000 m is above the ceiling"):
        d.check_start(np.array([[0.0, 0.0, 11000.0]]), np.array([[250.0, 0.0, 0.0]]))
    no_ceiling = dataclasses.replace(profile, jsbsim=JsbsimSettings(model="f16"))
    assert JsbsimDynamics(1, TAU_S, no_ceiling, OriginConfig()).start_h_max_m == (
        MAX_PLAUSIBLE_HEIGHT_M
    )


@pytest.mark.parametrize(
    "change, kwargs, words",
    [
        (
            {},
            {"start_heights_m": (1000.0, 16000.0)},
            ["start heights [1000, 16000] m", "(6, 15240]"],
        ),
        ({}, {"start_heights_m": (0.0, 7500.0)}, ["start heights [0, 7500] m"]),
        ({"initial_speed_mps": 100.0}, {}, ["start speed 100 m/s", "[120, 400]"]),
        (
            {"jsbsim": JsbsimSettings(model="f16", ceiling_m=3000.0)},
            {"geo": 4000.0},
            ["ceiling_m = 3000 m", "no start height"],
        ),
    ],
)
def test_unflyable_setup_fails_at_construction(profile, change, kwargs, words):
    """A spawn band or start speed the aircraft can never start at fails when the back end
    is built, not at some random reset."""
    bad = dataclasses.replace(profile, **change)
    geo = OriginConfig(ground_alt_m=kwargs.pop("geo", 0.0))
    with pytest.raises(ValueError) as err:
        JsbsimDynamics(1, TAU_S, bad, geo, **kwargs)
    msg = str(err.value)
    assert "\n" not in msg and "'f16'" in msg and all(w in msg for w in words), msg


# ------------------------------------------------------------------ g-limit (mutation audit)
# Command patterns that broke the old limit (8.5-13 g), flown from fixed starts: fresh
# bang-bang actions every agent step, bang-bang held for random spells, saturated pulls
# while rolling (lateral +-1 alternating, normal +1) with the speed brake asked for, and a
# braked rolling dive. What they exercise: rolling at high g (the F-16's flaperons add up to
# ~2 g of lift when rolling left, take it when rolling right), the speed brake's lift at low
# alpha, pushes and pulls at 30-70 kPa. Every FDM step is checked (``dyn.nz`` is the agent
# step's largest |Nz|).


def _pattern_action(kind: str, k: int, rng: np.random.Generator, held: list) -> np.ndarray:
    if kind == "bang":
        return rng.choice([-1.0, 1.0], size=3)
    if kind == "held":
        if not held or held[1] <= 0:
            held[:] = [rng.choice([-1.0, 1.0], size=3), int(rng.integers(1, 9))]
        held[1] -= 1
        return held[0]
    if kind == "roll-pull":
        return np.array([(-1.0) ** (k // 2), rng.choice([-1.0, 1.0]), 1.0])
    # braked rolling dive: the lift direction rolls 5 deg per agent step, then full brake
    lift = math.radians(150.0 - 5.0 * k)
    return np.array([math.sin(lift), 1.0 if k < 5 else -1.0, math.cos(lift)])


@pytest.mark.parametrize(
    "kind, speed_mps, height_m, gamma_deg, seed",
    [
        ("bang", 250.0, 3000.0, 0.0, 4),
        ("bang", 320.0, 1500.0, 0.0, 5),
        ("held", 250.0, 3000.0, 0.0, 6),
        ("held", 300.0, 2000.0, 0.0, 7),
        ("held", 350.0, 2500.0, -20.0, 8),
        ("roll-pull", 250.0, 3000.0, 0.0, 9),
        ("roll-pull", 330.0, 2000.0, -10.0, 10),
        ("braked-roll", 360.0, 2500.0, -20.0, 0),
        ("braked-roll", 375.0, 3500.0, -40.0, 0),
    ],
)
def test_harsh_commands_hold_the_g_limit(profile, dyn, kind, speed_mps, height_m, gamma_deg, seed):
    box = AccelerationCommand(profile.n_f, profile.n_g)
    rng = np.random.default_rng(seed)
    gamma = math.radians(gamma_deg)
    dyn.reset(
        np.array([[0.0, 0.0, height_m]]),
        np.array([[0.0, speed_mps * math.cos(gamma), speed_mps * math.sin(gamma)]]),
    )
    nz, ny, held = [], [], []
    for k in range(12 if kind == "braked-roll" else 40):
        dyn.step(box.to_enu(_pattern_action(kind, k, rng, held)[None, :], dyn.vel_mps))
        if dyn.status[0] == Status.CRASHED:
            break
        assert dyn.status[0] == Status.OK
        nz.append(abs(dyn.nz[0]))
        ny.append(abs(dyn.ny[0]))
    assert max(nz) <= profile.n_f + NZ_TOL_G, (int(np.argmax(nz)), np.round(nz, 2))
    assert max(ny) <= NY_MAX_G
    # it did pull near the limit (fresh bang-bang, a new corner every 0.4 s, less: since
    # issue 25 the roll authority comes back gradually after a pull, so each roll, and the
    # pull after it, waits longer; 6.0 g at 250 m/s / 3 km, seed 4)
    assert max(nz) > profile.n_f - (2.5 if kind == "bang" else 1.5)


@pytest.mark.parametrize("speed_mps, height_m", [(300.0, 3000.0), (350.0, 2000.0)])
def test_sustained_full_pull_uses_the_authority(profile, dyn, speed_mps, height_m):
    """Normal action +1 held for 3 s from level flight, where the F-16 has the energy:
    |Nz| reaches n_f - NZ_AUTHORITY_G (the limit is a clamp, not a target far below it)."""
    box = AccelerationCommand(profile.n_f, profile.n_g)
    dyn.reset(np.array([[0.0, 0.0, height_m]]), np.array([[0.0, speed_mps, 0.0]]))
    nz = []
    for _ in range(8):
        dyn.step(box.to_enu(np.array([[0.0, 0.0, 1.0]]), dyn.vel_mps))
        assert dyn.status[0] == Status.OK
        nz.append(dyn.property_value(0, "accelerations/Nz"))  # at the agent step's end
    assert max(nz[-3:]) >= profile.n_f - NZ_AUTHORITY_G, np.round(nz, 2)
    assert max(nz) <= profile.n_f + NZ_TOL_G


def test_speed_brake_stays_in_at_high_g(profile, dyn):
    """A full deceleration command during a hard pull at 360 m/s: the speed brake (whose
    lift kicks nz up) stays in while the nz reference is above ``speedbrake_max_nz_g``."""
    box = AccelerationCommand(profile.n_f, profile.n_g)
    dyn.reset(np.array([[0.0, 0.0, 3000.0]]), np.array([[0.0, 360.0, 0.0]]))
    for _ in range(6):
        dyn.step(box.to_enu(np.array([[0.0, -1.0, 1.0]]), dyn.vel_mps))
    assert dyn.autopilots[0].nz_ref_g > dyn.autopilots[0].gains.speedbrake_max_nz_g
    assert dyn.property_value(0, "fcs/speedbrake-cmd-norm") == 0.0
    for _ in range(4):  # level off: now it may brake
        dyn.step(box.to_enu(np.array([[0.0, -1.0, 0.0]]), dyn.vel_mps))
    assert dyn.property_value(0, "fcs/speedbrake-cmd-norm") == 1.0


@pytest.mark.parametrize("gamma_deg", [-10.0, 10.0])
def test_climb_and_dive_read_back_with_their_sign(dyn, gamma_deg):
    """A reset in a 10 deg climb (dive) at 250 m/s reads back +43 m/s (-43 m/s) up, and a
    zero command keeps the straight line: the height changes by about that rate."""
    gamma = math.radians(gamma_deg)
    vel = np.array([[0.0, 250.0 * math.cos(gamma), 250.0 * math.sin(gamma)]])
    dyn.reset(POS_M, vel)
    np.testing.assert_allclose(dyn.vel_mps[0], vel[0], atol=0.5)
    h0 = dyn.pos_m[0, 2]
    for _ in range(5):  # 2 s
        dyn.step(np.zeros((1, 3)))
        assert dyn.status[0] == Status.OK
    assert dyn.pos_m[0, 2] - h0 == pytest.approx(2.0 * vel[0, 2], rel=0.15)
    assert dyn.vel_mps[0, 2] == pytest.approx(vel[0, 2], abs=3.0)


@pytest.mark.parametrize("speed_mps, height_m", [(300.0, 3000.0), (380.0, 2000.0)])
def test_g_limiter_holds_an_nz_target_beyond_the_limit(profile, dyn, speed_mps, height_m):
    """The g-limiter is the last line: with the autopilot's nz target forced to 11 g (past
    the command clamp, which cannot ask for it), the achieved |Nz| stays within n_f + the
    tolerance (without the limiter's upper branch it reaches 8.4-8.9 g)."""
    dyn.reset(np.array([[0.0, 0.0, height_m]]), np.array([[speed_mps, 0.0, 0.0]]))
    ap = dyn.autopilots[0]
    peak = 0.0
    for _ in range(8):
        ap.nz_target_g, ap.bank_target_rad = 11.0, 0.0
        dyn.step_hold_targets()
        assert dyn.status[0] == Status.OK
        peak = max(peak, abs(dyn.nz[0]))
    assert profile.n_f - 0.5 < peak <= profile.n_f + NZ_TOL_G


def test_reported_load_factor_is_the_largest_magnitude_with_its_sign(dyn):
    """``nz`` is the extreme of the agent step, sign kept: pushing from level flight to
    -1.5 g and pulling back, it is never smaller in magnitude than Nz at the end of the step
    (a step from -1 g to -1.8 g reports -1.8 g, not the -1 g it started at), and negative
    while the push lasts."""
    dyn.reset(POS_M, VEL_MPS)
    f_push = (-1.5 - 1.0) * 9.8  # kinematic normal acceleration of a -1.5 g push
    for k, a_up in enumerate((f_push, f_push, f_push, f_push, 3.0 * 9.8, 3.0 * 9.8)):
        dyn.step(np.array([[0.0, 0.0, a_up]]))
        nz_end = dyn.property_value(0, "accelerations/Nz")
        assert abs(dyn.nz[0]) >= abs(nz_end) - 1e-12, (k, dyn.nz[0], nz_end)
        if 0 < k < 4:
            assert dyn.nz[0] < -1.0, (k, dyn.nz[0])


def test_a_pitch_rate_overshoot_found_in_1000_random_episodes_holds_the_limit():
    """The worst episode of the random baseline over 1000 ``explorer-f16`` episodes (seed 0,
    episode 829, in the chunk of episodes 824-831): a full right roll with a pull after a
    left one at 269 m/s, 944 m, 40 kPa reached 8.46 g before the g-limiter led on the
    pitch rate (``nz_limit_q_lead_s``). Flown again here, every step within the limit."""
    from legacy_starts import legacy_initial_states

    from fdm_explorer.evaluation.runner import resolve
    from fdm_explorer.policies.baselines import make_baseline
    from fdm_explorer.sim.engine import TrackingSim

    sc, prof = resolve("jsbsim", level=3, target="random", scenario="explorer-f16")
    starts = legacy_initial_states(sc, prof, 1000, 0)  # (the starts of that run)
    lo, hi = 824, 832
    policy = make_baseline("random", sc, prof, seed=[0, lo])  # (its chunk's one generator)
    sim = TrackingSim(sc, prof, "jsbsim", hi - lo)
    obs = sim.reset(
        np.random.default_rng([0, lo]),
        ucav_state=(starts["ucav_pos"][lo:hi], starts["ucav_vel"][lo:hi]),
        target_state=(starts["target_pos"][lo:hi], starts["target_vel"][lo:hi]),
    )
    live = np.ones(hi - lo, dtype=bool)
    peak = np.zeros(hi - lo)
    for _ in range(400):
        res = sim.step(policy.act(obs))
        flying = live & (sim.ucav.status != Status.CRASHED)
        peak[flying] = np.maximum(peak[flying], np.abs(sim.ucav.nz[flying]))
        live &= ~(res.terminated | res.truncated)
        if not live.any():
            break
        obs = res.obs
    assert not live.any()  # (every one left the map, as in the 1000-episode run)
    assert peak.max() <= prof.n_f + NZ_TOL_G, peak


def test_a_jsbsim_env_refuses_copies_in_one_line():
    """``copy.deepcopy`` and ``pickle`` of a JSBSim env name the problem and the way out
    (Cython's own "no default __reduce__" says neither)."""
    import copy
    import pickle

    import gymnasium as gym

    import fdm_explorer  # noqa: F401  (registers the env)

    env = gym.make("fdm_explorer/Explorer-v0", dynamics="jsbsim")
    try:
        env.reset(seed=0)
        for fn in (copy.deepcopy, pickle.dumps):
            with pytest.raises(
                TypeError, match="cannot be copied or pickled: each aircraft is a live JSBSim FDM"
            ) as err:
                fn(env)
            assert "\n" not in str(err.value) and "gym.make" in str(err.value)
    finally:
        env.close()
