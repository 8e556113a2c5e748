"""Autopilot: gains validation, command -> targets geometry, and step responses in JSBSim."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fdm_explorer.config import G_MPS2, load_aircraft
from fdm_explorer.dynamics.autopilot import Autopilot, AutopilotGains
from fdm_explorer.studies import autopilot_steps as steps


@pytest.fixture(scope="module")
def profile():
    return load_aircraft("f16")


@pytest.fixture()
def ap(profile):
    gains = AutopilotGains.from_mapping(profile.autopilot)
    return Autopilot(gains, profile.n_f, profile.v_min_mps, profile.v_max_mps, 1.0 / 120.0)


def test_profile_gains_validate(profile):
    gains = AutopilotGains.from_mapping(profile.autopilot)
    assert gains.nz_kp_per_g > 0


def test_unknown_gain_one_line_error(profile):
    with pytest.raises(
        ValueError,
        match=r"aircraft profile 'f16': unknown autopilot gain 'xyz'"
        r" \(known: .*bank_kp_per_rad",
    ) as err:
        AutopilotGains.from_mapping({**profile.autopilot, "xyz": 1.0})
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "1.0"])
def test_non_finite_gain(profile, bad):
    with pytest.raises(ValueError, match="nz_kp_per_g"):
        AutopilotGains.from_mapping({**profile.autopilot, "nz_kp_per_g": bad})


def test_missing_gain(profile):
    table = dict(profile.autopilot)
    del table["speed_kp_per_mps"]
    with pytest.raises(ValueError, match="missing.*speed_kp_per_mps"):
        AutopilotGains.from_mapping(table)


def test_zero_command_targets_level(ap):
    ap.reset(250.0, 0.3)
    ap.set_command((0.0, 0.0, 0.0), (250.0, 0.0, 0.0))
    assert ap.nz_target_g == pytest.approx(1.0)
    assert ap.bank_target_rad == pytest.approx(0.0)
    assert ap.speed_rate_mps2 == pytest.approx(0.0)


def test_zero_command_in_a_climb(ap):
    v = 250.0 * np.array([math.cos(0.3), 0.0, math.sin(0.3)])
    ap.set_command((0.0, 0.0, 0.0), tuple(v))
    assert ap.nz_target_g == pytest.approx(math.cos(0.3))  # straight line: nz = cos(gamma)
    assert ap.bank_target_rad == pytest.approx(0.0, abs=1e-12)
    assert ap.speed_rate_mps2 == pytest.approx(0.0, abs=1e-9)


def test_right_turn_banks_right(ap):
    # flying north, accelerate east (right) by 3 g: a level 3 g turn needs sqrt(10) g at
    # bank atan(3) to the right
    ap.set_command((3 * G_MPS2, 0.0, 0.0), (0.0, 250.0, 0.0))
    assert ap.bank_target_rad == pytest.approx(math.atan(3.0))
    assert ap.nz_target_g == pytest.approx(math.sqrt(10.0))


def test_perpendicular_force_clamped(ap, profile):
    # a corner of the command box asks for sqrt(2) n_f; the target stops at the ceiling
    a_lat = G_MPS2 * math.sqrt(profile.n_f**2 - 1)
    ap.set_command((a_lat, 0.0, G_MPS2 * (profile.n_f - 1)), (0.0, 250.0, 0.0))
    assert ap.nz_target_g == pytest.approx(profile.n_f - ap.gains.nz_margin_g)


def test_small_downward_force_pushes(ap):
    ap.set_command((0.0, 0.0, -2.0 * G_MPS2), (250.0, 0.0, 0.0))  # f_perp = 1 g down
    assert ap.nz_target_g == pytest.approx(-1.0)
    assert ap.bank_target_rad == pytest.approx(0.0)


def test_large_downward_force_rolls_inverted(ap):
    ap.set_command((0.0, 0.0, -6.0 * G_MPS2), (250.0, 0.0, 0.0))  # 5 g down
    assert ap.nz_target_g == pytest.approx(5.0)
    assert abs(ap.bank_target_rad) == pytest.approx(math.pi)


def test_inner_loop_signs(ap):
    ap.reset(250.0, 0.3)
    ap.bank_target_rad = 0.5
    ap.nz_target_g = 3.0
    ap.speed_ref_mps = 260.0
    ail, elev, rud, thr, sb = ap.step(0.0, 1.0, 0.0, 250.0)
    assert ail > 0  # roll right
    assert elev < 0  # JSBSim: negative elevator pulls
    assert thr > 0.3 and sb == 0.0


def test_step_responses_meet_targets():
    pytest.importorskip("jsbsim")
    dyn = steps.make_dynamics({})
    for kind, target in steps.TARGETS.items():
        t, y, y0, y1 = steps.fly(dyn, kind)
        m = steps.step_metrics(t, y, y0, y1)
        assert m.rise_s <= target.rise_max_s, (kind, m)
        assert m.overshoot_pct <= target.overshoot_max_pct, (kind, m)
        assert m.settling_s <= target.settling_max_s, (kind, m)


def test_step_metrics_on_known_signal():
    t = np.linspace(0.0, 10.0, 10001)
    y = 1.0 - np.exp(-t)  # first order, time constant 1 s
    m = steps.step_metrics(t, y, 0.0, 1.0)
    assert m.rise_s == pytest.approx(math.log(9.0), abs=2e-3)
    assert m.overshoot_pct == 0.0
    assert m.settling_s == pytest.approx(-math.log(0.05), abs=2e-3)


def test_climb_protection_pushes_when_slow_and_nose_high(ap, profile):
    # 30 deg climb at v_min + 10 m/s with a full pull-up command: the flight path must
    # turn down (nz target below the straight-line cos(gamma)), not up
    gamma = math.radians(30.0)
    speed = profile.v_min_mps + 10.0
    v = speed * np.array([math.cos(gamma), 0.0, math.sin(gamma)])
    ap.set_command((0.0, 0.0, G_MPS2 * profile.n_f), tuple(v))
    assert ap.gamma_protect_active
    assert ap.gamma_limit_rad < gamma
    assert ap.nz_target_g < math.cos(gamma)
    assert ap.nz_ceiling_g < ap.nz_max_g


def test_protections_idle_when_fast(ap, profile):
    gamma = math.radians(30.0)
    v = 300.0 * np.array([math.cos(gamma), 0.0, math.sin(gamma)])
    ap.set_command((0.0, 0.0, 3.0 * G_MPS2), tuple(v))
    assert not ap.gamma_protect_active
    assert ap.nz_ceiling_g == pytest.approx(ap.nz_max_g)


def test_speed_trend_anticipates_the_floor(ap, profile):
    # same speed, decelerating: the predicted speed is lower, so the nz ceiling is lower
    v = (0.0, profile.v_min_mps + 30.0, 0.0)
    ap.set_command((3.0 * G_MPS2, 0.0, 0.0), v)
    steady = ap.nz_ceiling_g
    ap.speed_trend_mps2 = -5.0
    ap.set_command((3.0 * G_MPS2, 0.0, 0.0), v)
    assert ap.nz_ceiling_g < steady


def test_full_throttle_below_speed_floor(ap, profile):
    ap.reset(profile.v_min_mps, 0.0)
    ap.speed_ref_mps = profile.v_min_mps  # even a reference at the floor: full throttle
    *_, thr, _ = ap.step(0.0, 1.0, 0.0, profile.v_min_mps)
    assert thr == 1.0


def test_kp_falls_faster_than_one_over_qbar_above_knee(ap):
    g = ap.gains
    qref, knee = g.nz_gain_ref_qbar_pa, g.nz_kp_knee_qbar_pa
    ap.schedule(qref)
    assert ap._nz_kp == pytest.approx(g.nz_kp_per_g)
    ap.schedule(0.5 * qref)  # below qref: 1/q (clamped)
    assert ap._nz_kp == pytest.approx(min(2.0, g.nz_gain_scale_max) * g.nz_kp_per_g)
    ap.schedule(knee)  # still 1/q at the knee
    assert ap._nz_kp == pytest.approx(qref / knee * g.nz_kp_per_g)
    q = 80000.0  # ~380 m/s near sea level: faster than 1/q for kp, 1/q for the rest
    ap.schedule(q)
    expected = qref / knee * (knee / q) ** g.nz_gain_scale_power
    assert ap._nz_kp == pytest.approx(max(expected, g.nz_gain_scale_min) * g.nz_kp_per_g)
    assert ap._nz_kp < qref / q * g.nz_kp_per_g
    assert ap._nz_ki_dt == pytest.approx(qref / q * g.nz_ki_per_g_s * ap.dt_s)
    assert ap._nz_klim == pytest.approx(qref / q * g.nz_limit_gain_per_g)


def test_gain_scale_power_below_one_rejected(profile):
    with pytest.raises(ValueError, match="nz_gain_scale_power"):
        AutopilotGains.from_mapping({**profile.autopilot, "nz_gain_scale_power": 0.5})


def test_vertical_dive_rolls_on_vectors_not_euler_bank(ap, profile):
    # straight down (Euler bank undefined), body up axis pointing north; a command to
    # accelerate east needs the lift east: roll 90 deg right (north -> east about "down")
    v = (0.0, 1.0, -380.0)
    ap.set_command((5.0 * G_MPS2, 0.0, 0.0), v, lift_dir_enu=(0.0, 1.0, 0.0))
    assert ap.vertical_mode
    assert ap.vertical_roll_err_rad == pytest.approx(math.pi / 2, abs=0.01)
    assert ap.nz_target_g == pytest.approx(5.0, abs=0.05)
    # lift already east: no roll, nz target the (clamped) force
    ap.set_command((profile.n_f * G_MPS2, 0.0, 0.0), v, lift_dir_enu=(1.0, 0.0, 0.0))
    assert ap.vertical_roll_err_rad == pytest.approx(0.0, abs=0.01)
    assert ap.nz_target_g == pytest.approx(ap.nz_max_g)
    # inner loop: constant roll-rate demand to the right, no Euler bank used
    ap.set_command((5.0 * G_MPS2, 0.0, 0.0), v, lift_dir_enu=(0.0, 1.0, 0.0))
    ail, *_ = ap.step(-3.0, 1.0, 0.0, 380.0)  # (a wild Euler bank is ignored)
    assert ail > 0.0


def test_not_vertical_below_threshold(ap):
    gamma = math.radians(ap.gains.vertical_above_gamma_deg - 5.0)
    v = 380.0 * np.array([0.0, math.cos(gamma), -math.sin(gamma)])
    ap.set_command((0.0, 0.0, 5.0 * G_MPS2), tuple(v), lift_dir_enu=(0.0, 0.0, 1.0))
    assert not ap.vertical_mode


# ------------------------------------------------------------------ gain ranges

# One value just outside each gain's documented range (n_f = 8 for the F-16): written out
# here, not derived from the code's ranges, so a range that went missing or got wider fails.
BAD_GAINS = {
    "bank_kp_per_rad": 0.0,
    "aileron_max_at_nf": 1.1,
    "aileron_per_g_headroom": 0.0,
    "aileron_free_above_headroom_g": -0.1,
    "aileron_recovery_per_s": 0.0,
    "nz_kp_per_g": -0.1,
    "nz_ki_per_g_s": -0.1,
    "nz_gain_ref_qbar_pa": 0.0,
    "nz_kp_knee_qbar_pa": 0.0,
    "nz_gain_scale_power": 0.9,
    "nz_gain_scale_min": 0.0,
    "nz_gain_scale_max": 0.0,
    "nz_ff_per_g": -0.1,
    "nz_integrator_limit": 1.5,
    "nz_margin_g": 7.5,  # n_f - margin < 1 g: cannot hold level flight
    "nz_min_g": 0.5,
    "nz_target_rate_g_per_s": 0.0,
    "nz_limit_margin_g": 7.5,
    "nz_limit_lead_s": -0.05,
    "nz_limit_q_lead_s": -0.1,
    "nz_limit_gain_per_g": -1.0,
    "nz_rate_filter_s": -0.02,  # dt / (T + dt) divides by zero at T = -dt
    "roll_unload_power": -1.0,
    "bank_hold_below_g": -0.1,
    "vertical_above_gamma_deg": 0.0,
    "vertical_roll_fraction": 0.0,
    "beta_kp_per_rad": 0.5,
    "speed_kp_per_mps": -0.1,
    "speed_ki_per_mps_s": -0.01,
    "speed_ref_window_mps": 0.0,
    "speedbrake_below_error_mps": -1.0,
    "speedbrake_max_nz_g": 0.0,
    "speed_ref_margin_mps": -1.0,
    "v_protect_band_mps": 0.0,  # divides above / band
    "nz_max_at_v_min_g": -1.0,
    "v_protect_lead_s": -1.0,
    "gamma_protect_band_mps": 0.0,  # divides above / band
    "gamma_max_at_v_min_deg": -91.0,
    "gamma_recovery_time_s": 0.0,  # divides (gamma_lim - gamma) / T
    "gamma_push_rate_max_deg_s": 0.0,
}
# Values on a closed bound of the range: accepted.
EDGE_GAINS = {
    "nz_rate_filter_s": 0.0,
    "nz_integrator_limit": 1.0,
    "nz_margin_g": 7.0,
    "aileron_max_at_nf": 1.0,
    "vertical_above_gamma_deg": 90.0,
    "gamma_max_at_v_min_deg": 90.0,
    "nz_min_g": 0.0,
    "beta_kp_per_rad": 0.0,
    "nz_gain_scale_power": 1.0,
    "nz_kp_per_g": 0.0,
    "aileron_free_above_headroom_g": 0.0,
}


def test_every_gain_has_a_bad_value_case():
    assert set(BAD_GAINS) == {f.name for f in dataclasses.fields(AutopilotGains)}


@pytest.mark.parametrize("key", sorted(BAD_GAINS))
def test_gain_out_of_range_fails_at_construction(profile, key):
    """Each gain outside its range fails when the JSBSim back end is built (before any
    FDM), with one line naming profile, gain, value and range."""
    from fdm_explorer.config import OriginConfig
    from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

    bad = dataclasses.replace(profile, autopilot={**profile.autopilot, key: BAD_GAINS[key]})
    with pytest.raises(ValueError) as err:
        JsbsimDynamics(1, 0.4, bad, OriginConfig())
    msg = str(err.value)
    assert "\n" not in msg
    assert "'f16'" in msg and repr(key) in msg and f"{BAD_GAINS[key]:g}" in msg, msg
    assert "range" in msg and ("inf" in msg or "]" in msg), msg


def test_range_bounds_are_documented_in_the_message(profile):
    with pytest.raises(ValueError, match=r"'gamma_recovery_time_s' = 0 is out of range \(0, inf\)"):
        AutopilotGains.from_mapping({**profile.autopilot, "gamma_recovery_time_s": 0.0})
    with pytest.raises(ValueError, match=r"'nz_margin_g' = 7.5 .*\[0, n_f - 1\] = \[0, 7\]"):
        AutopilotGains.from_mapping({**profile.autopilot, "nz_margin_g": 7.5}, n_f=8.0)


@pytest.mark.parametrize("key", sorted(EDGE_GAINS))
def test_gain_on_closed_bound_accepted(profile, key):
    gains = AutopilotGains.from_mapping({**profile.autopilot, key: EDGE_GAINS[key]}, n_f=8.0)
    assert getattr(gains, key) == EDGE_GAINS[key]


def test_gain_scale_min_above_max_rejected(profile):
    with pytest.raises(ValueError, match=r"nz_gain_scale_min' = 2 must be <= nz_gain_scale_max"):
        AutopilotGains.from_mapping({**profile.autopilot, "nz_gain_scale_min": 2.0})


def test_shipped_f16_gains_in_range(profile):
    from fdm_explorer.config import OriginConfig
    from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

    gains = AutopilotGains.from_mapping(profile.autopilot, "f16", n_f=profile.n_f)
    assert gains.gamma_recovery_time_s == profile.autopilot["gamma_recovery_time_s"]
    assert JsbsimDynamics(1, 0.4, profile, OriginConfig()).n == 1


# ------------------------------------------------------------------ mutation audit (properties)
# Behavioural checks added by the test-suite audit of issue 6 ("tests that catch real bugs"):
# properties of the gain schedule and of the command -> targets geometry, not the formulas.


def test_gain_schedule_properties(ap):
    """The nz loop's gains: their profile values at the reference dynamic pressure; the
    integrator and g-limiter gains scale as 1/qbar between the clamps (gain x qbar is
    constant); the proportional gain is continuous at the knee and, above it, falls faster
    than 1/qbar (kp x qbar decreases); every gain stays within the clamps at any qbar."""
    g = ap.gains
    qref, knee = g.nz_gain_ref_qbar_pa, g.nz_kp_knee_qbar_pa

    def gains(q: float) -> np.ndarray:
        ap.schedule(q)
        return np.array(
            [
                ap._nz_kp / g.nz_kp_per_g,
                ap._nz_ki_dt / (g.nz_ki_per_g_s * ap.dt_s),
                ap._nz_klim / g.nz_limit_gain_per_g,
            ]
        )  # scale of each gain

    np.testing.assert_allclose(gains(qref), 1.0)
    for q in (0.8 * qref, 1.5 * qref, 2.5 * qref, 3.5 * qref):  # inside the clamps
        np.testing.assert_allclose(gains(q)[1:] * q, qref, rtol=1e-12)
    below, above = gains(knee * (1 - 1e-9)), gains(knee * (1 + 1e-9))
    np.testing.assert_allclose(below, above, rtol=1e-6)
    kp_q = [gains(q)[0] * q for q in (1.1 * knee, 1.4 * knee, 1.8 * knee)]
    assert kp_q[0] > kp_q[1] > kp_q[2]
    for q in (0.0, 1.0, 1e3, 1e5, 1e7):  # clamped, never zero, negative or huge
        s = gains(q)
        assert (s >= g.nz_gain_scale_min * (1 - 1e-12)).all()
        assert (s <= g.nz_gain_scale_max * (1 + 1e-12)).all()


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 200.0, 315.0])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_level_turn_bank_for_any_heading(ap, heading_deg, side):
    """A level turn of 3 g to the right (left) of any heading banks right (left) by
    atan(3) with sqrt(10) g: the geometry does not depend on the heading."""
    h = math.radians(heading_deg)
    v = (250.0 * math.sin(h), 250.0 * math.cos(h), 0.0)  # heading from north, clockwise
    right = (math.cos(h), -math.sin(h), 0.0)
    a = tuple(side * 3.0 * G_MPS2 * c for c in right)
    ap.set_command(a, v)
    assert ap.bank_target_rad == pytest.approx(side * math.atan(3.0))
    assert ap.nz_target_g == pytest.approx(math.sqrt(10.0))
    assert ap.speed_rate_mps2 == pytest.approx(0.0, abs=1e-9)


def test_tangential_command_moves_the_speed_reference(ap):
    """Accelerating (decelerating) along the velocity ramps the speed reference up (down),
    in a climb too (the command is the kinematic acceleration, gravity excluded)."""
    gamma = math.radians(20.0)
    u = (0.0, math.cos(gamma), math.sin(gamma))
    for sign in (1.0, -1.0):
        ap.set_command(tuple(sign * 5.0 * c for c in u), tuple(250.0 * c for c in u))
        assert ap.speed_rate_mps2 == pytest.approx(sign * 5.0)
        assert ap.nz_target_g == pytest.approx(math.cos(gamma))  # no turn: straight line


def test_idle_and_speed_brake_when_well_above_the_reference(ap):
    """50 m/s faster than the speed reference: throttle idle and the speed brake out (and in
    again once the speed is back near the reference)."""
    ap.reset(300.0, 0.5)
    ap.speed_ref_mps = 250.0
    *_, thr, sb = ap.step(0.0, 1.0, 0.0, 300.0)
    assert thr == 0.0 and sb == 1.0
    *_, thr, sb = ap.step(0.0, 1.0, 0.0, 252.0)
    assert sb == 0.0


def test_full_throttle_just_below_the_speed_floor_whatever_the_pi(ap, profile):
    """1 m/s below the speed floor (v_min + speed_ref_margin_mps), with an idle throttle
    integrator, the speed PI alone would ask for a little throttle: the floor gives full
    afterburner."""
    floor = profile.v_min_mps + ap.gains.speed_ref_margin_mps
    ap.reset(floor - 1.0, 0.0)
    *_, thr, _ = ap.step(0.0, 1.0, 0.0, floor - 1.0)
    assert thr == 1.0


def test_gain_ranges_come_from_the_one_schema(profile):
    """A gain outside its interval is one line naming it, the interval and, for a bound in
    n_f, the bound it resolves to; without n_f that bound is not checked."""
    table = {**profile.autopilot, "nz_margin_g": 7.5}
    with pytest.raises(
        ValueError,
        match=r"aircraft profile 'f16': autopilot gain "
        r"'nz_margin_g' = 7\.5 is out of range \[0, n_f - 1\] = \[0, 7\] for "
        r"n_f = 8",
    ) as err:
        AutopilotGains.from_mapping(table, n_f=8.0)
    assert "\n" not in str(err.value)
    assert AutopilotGains.from_mapping(table).nz_margin_g == 7.5
    with pytest.raises(ValueError, match=r"'aileron_max_at_nf' = 0 is out of range \(0, 1\]"):
        AutopilotGains.from_mapping({**profile.autopilot, "aileron_max_at_nf": 0.0})
    with pytest.raises(ValueError, match=r"'nz_kp_per_g' = '1\.0' must be a number"):
        AutopilotGains.from_mapping({**profile.autopilot, "nz_kp_per_g": "1.0"})


def test_roll_authority_comes_back_at_its_rate_after_the_g_limit(ap):
    """At the g-limit the headroom leaves the aileron no authority; when nz falls away it
    comes back at ``aileron_recovery_per_s``, not at once (issue 25: a limit that followed
    nz step by step was a relay that pumped a pitch limit cycle), and falls at once."""
    ap.reset(250.0, 0.5, 1.0)
    ap.bank_target_rad = 1.0  # a large bank error: the aileron sits on its limit
    rate = ap.gains.aileron_recovery_per_s
    assert ap.step(0.0, ap.n_f - ap.gains.nz_limit_margin_g, 0.0, 250.0)[0] == 0.0
    ail = [ap.step(0.0, 1.0, 0.0, 250.0)[0] for _ in range(round(0.5 / ap.dt_s))]
    assert ail[0] == pytest.approx(rate * ap.dt_s)
    assert ail[-1] == pytest.approx(0.5 * rate, rel=0.05)
    assert ap.step(0.0, ap.n_f - ap.gains.nz_limit_margin_g, 0.0, 250.0)[0] == 0.0
