"""JSBSim back end: files, FDM reuse, level flight, NaN/crash, argument errors, nz bound."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("jsbsim")

from fdm_explorer.command import AccelerationCommand  # noqa: E402
from fdm_explorer.config import JsbsimSettings, OriginConfig, load_aircraft  # noqa: E402
from fdm_explorer.dynamics.base import Status  # noqa: E402
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics  # noqa: E402

TAU_S = 0.4
POS_M = np.array([[0.0, 0.0, 3000.0]])
VEL_MPS = np.array([[250.0, 0.0, 0.0]])  # east
# Straight and level under a zero command over 20 s: JSBSim's trim leaves residual
# pitch/thrust errors of order 1e-3, i.e. a few metres of height per 20 s at 250 m/s.
LEVEL_DH_TOL_M = 15.0
LEVEL_HEADING_TOL_DEG = 0.5
LEVEL_SPEED_TOL_MPS = 1.0
# Achieved |Nz| may pass n_f by this much under saturated commands: the nz reference
# stops at n_f - nz_margin_g, but the F-16's tail makes nz non-minimum-phase, so fast
# reversals spike nz briefly (measured up to ~0.7 g above n_f); n_f + 1 g = 9 g is the
# F-16 FBW's own limit.
NZ_TOL_G = 1.0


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
    assert np.all(np.isfinite(dyn.pos_m)) and dyn.pos_m[0, 2] < 5.0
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
    d.reset(np.array([[0.0, 0.0, 3000.0], [1000.0, 0.0, 4000.0]]),
            np.array([[250.0, 0.0, 0.0], [0.0, 250.0, 0.0]]))
    d.step(np.zeros((2, 3)))
    other = d.pos_m[1].copy()
    d.reset(np.array([[0.0, 0.0, 2000.0], [0.0, 0.0, 0.0]]), np.zeros((2, 3)) + 200.0,
            mask=np.array([True, False]))
    np.testing.assert_allclose(d.pos_m[0, 2], 2000.0, atol=0.5)
    np.testing.assert_array_equal(d.pos_m[1], other)


@pytest.mark.parametrize("speed_mps, seed", [(250.0, 1), (350.0, 2)])
def test_saturated_commands_respect_nz_limit(profile, dyn, speed_mps, seed):
    """Random corners of the command box, held 3 agent steps each, for 30 s."""
    rng = np.random.default_rng(seed)
    box = AccelerationCommand(profile.n_f, profile.n_g)
    dyn.reset(np.array([[0.0, 0.0, 6000.0]]), np.array([[speed_mps, 0.0, 0.0]]))
    peak = 0.0
    for k in range(round(30.0 / TAU_S)):
        if k % 3 == 0:
            action = rng.choice([-1.0, 1.0], size=(1, 3))
        dyn.step(box.to_enu(action, dyn.vel_mps))
        assert dyn.status[0] == Status.OK
        peak = max(peak, abs(dyn.nz[0]))
    assert peak <= profile.n_f + NZ_TOL_G
    assert peak > 0.7 * profile.n_f  # it did pull hard
