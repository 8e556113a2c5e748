"""The compiled fast loop (fdm_explorer.dynamics.jsbsim_native): in use where it can be,
bit-for-bit the Python loop's flight, and refused (the Python loop flown) where its checks
on jsbsim's objects fail."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.config import OriginConfig, load_aircraft
from fdm_explorer.core.jit import JIT_ENABLED
from fdm_explorer.dynamics import jsbsim_native
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

#: The autopilot's state that carries from one agent step to the next.
AP_STATE = (
    "nz_ref_g",
    "nz_integral",
    "nz_prev_g",
    "nz_rate_g_per_s",
    "throttle_integral",
    "speed_ref_mps",
    "speed_trend_mps2",
    "nz_target_g",
    "bank_target_rad",
    "vertical_mode",
    "vertical_roll_err_rad",
    "nz_ceiling_g",
    "gamma_limit_rad",
)


def make(n: int = 3) -> JsbsimDynamics:
    return JsbsimDynamics(n, 0.4, load_aircraft("f16"), OriginConfig())


def fly(dyn: JsbsimDynamics, steps: int, seed: int) -> list[np.ndarray]:
    """Fly hard random commands (rolls, pulls, pushes, dives into the ground, climbs to
    the vertical) from three starts; every state array and autopilot state, each step."""
    rng = np.random.default_rng(seed)
    dyn.reset(
        np.array([[0.0, 0.0, 3000.0], [1000.0, 0.0, 700.0], [0.0, -500.0, 8000.0]]),
        np.array([[250.0, 0.0, 0.0], [0.0, 200.0, -20.0], [90.0, 90.0, 30.0]]),
    )
    out = []
    for k in range(steps):
        cmd = rng.uniform(-90.0, 90.0, size=(dyn.n, 3))
        if k % 40 > 30:
            cmd[:, 2] = 80.0  # a long pull: loops and vertical flight
        cmd[1] = (0.0, 0.0, -60.0)  # aircraft 1 dives into the ground
        dyn.step(cmd)
        aps = [[float(getattr(ap, key)) for key in AP_STATE] for ap in dyn.autopilots]
        out.append(
            np.concatenate(
                [
                    dyn.pos_m.ravel(),
                    dyn.vel_mps.ravel(),
                    dyn.acc_mps2.ravel(),
                    dyn.nz,
                    dyn.ny,
                    dyn.status,
                    np.ravel(aps),
                ]
            )
        )
    return out


needs_jit = pytest.mark.skipif(not JIT_ENABLED, reason="numba off: the Python loop is flown")


@needs_jit
def test_the_compiled_loop_is_in_use():
    ok, why = jsbsim_native.native_available()
    assert ok, why
    assert all(craft.native is not None for craft in make(2)._aircraft)


@needs_jit
def test_the_compiled_loop_flies_the_python_loop_bit_for_bit():
    native, python = make(), make()
    for craft in python._aircraft:
        craft.native = None
    a, b = fly(native, 120, 7), fly(python, 120, 7)
    assert native.status[1] != 0  # aircraft 1 ended (the loop stopped at the ground)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert np.array_equal(x, y, equal_nan=True), f"agent step {k}: {x - y}"


def test_the_python_loop_is_flown_when_asked(monkeypatch):
    monkeypatch.setenv(jsbsim_native.PYTHON_LOOP_ENV, "1")
    monkeypatch.setattr(jsbsim_native, "_functions", None)
    monkeypatch.setattr(jsbsim_native, "_why_not", None)
    ok, why = jsbsim_native.native_available()
    assert not ok and jsbsim_native.PYTHON_LOOP_ENV in why
    dyn = make()
    assert all(craft.native is None for craft in dyn._aircraft)
    fly(dyn, 3, 0)  # and it flies


@pytest.mark.parametrize("attr", ["EXEC_WORD", "NODE_WORD"])
def test_pointers_that_fail_their_checks_are_refused(monkeypatch, attr):
    """Another layout of jsbsim's Cython objects (here: the word before the right one)
    is detected, and the back end falls back to the Python loop instead of calling into
    a wrong address."""
    monkeypatch.setattr(jsbsim_native, attr, getattr(jsbsim_native, attr) - 1)
    dyn = make()
    assert all(craft.native is None for craft in dyn._aircraft)
    fly(dyn, 3, 0)


@pytest.mark.parametrize(
    "origin", [OriginConfig(), OriginConfig(-33.9, 151.2, 600.0), OriginConfig(0.0, 0.0, 0.0)]
)
def test_the_map_frame_is_geodetic_to_map_bit_for_bit(origin):
    """The back end's cached geodetic -> map conversion gives geodetic_to_map's numbers."""
    from fdm_explorer.core.geometry import geodetic_to_map
    from fdm_explorer.dynamics.jsbsim_fdm import MapFrame

    frame = MapFrame(origin)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        lat = origin.lat_deg + rng.uniform(-0.2, 0.2)
        lon = origin.lon_deg + rng.uniform(-0.2, 0.2)
        alt = origin.ground_alt_m + rng.uniform(0.0, 12_000.0)
        want = tuple(float(v) for v in geodetic_to_map(lat, lon, alt, origin))
        assert frame.to_map(lat, lon, alt) == want


@needs_jit
def test_the_per_step_constants_are_those_of_the_python_loop():
    """The compiled loop refreshes only the constants that change between agent steps
    (Autopilot.native_fill); after it, all are what native_constants (the Python loop's
    expressions) gives."""
    dyn = make()
    craft = dyn._aircraft[2]
    fly(dyn, 0, 0)
    rng = np.random.default_rng(5)
    for k in range(40):
        dyn.step(rng.uniform(-90.0, 90.0, size=(3, 3)) if k % 9 else np.full((3, 3), 90.0))
        ap = craft.autopilot
        ap.schedule(float(rng.uniform(5e3, 9e4)))
        p = craft.native._p.copy()
        ap.native_fill(p, 48, 1.25e-4)
        want = np.array(ap.native_constants(48, 1.25e-4, craft.io.min_height_m))
        assert np.array_equal(p, want), np.flatnonzero(p != want)


@needs_jit
def test_one_pointer_read_for_two_properties_is_refused(monkeypatch):
    """A layout whose word holds what every node shares (here: every node read as the
    aileron command's pointer) is refused, even though that pointer is a real node, the
    twin check agrees and the two properties' values happen to be equal."""
    craft = make(1)._aircraft[0]
    a, b = craft.write_nodes[0], craft.write_nodes[2]  # aileron and rudder commands
    assert a.get_double_value() == b.get_double_value()
    assert jsbsim_native.native_pointers(craft.fdm, [a, b]) is not None  # as laid out
    real, node_type = jsbsim_native._word, type(a)
    shared = real(a, jsbsim_native.NODE_WORD)
    monkeypatch.setattr(
        jsbsim_native,
        "_word",
        lambda obj, k: shared if isinstance(obj, node_type) else real(obj, k),
    )
    assert jsbsim_native.native_pointers(craft.fdm, [a, b]) is None
