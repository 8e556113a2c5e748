"""The acceleration command layer: overload bounds, the C rotation, action validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fdm_explorer.config import G_MPS2
from fdm_explorer.core.command import (
    ACTION_NAMES,
    AccelerationCommand,
    accel_command_enu,
    accel_enu_rows,
    validate_action,
)
from fdm_explorer.core.geometry import constraint_frame

comp = st.floats(-400.0, 400.0, allow_nan=False)
velocity = st.tuples(comp, comp, comp).map(np.array)
action = arrays(np.float64, 3, elements=st.floats(-1.5, 1.5, allow_nan=False))
overload = st.floats(1.01, 12.0)


def theta_of(v: np.ndarray) -> float:
    n = np.linalg.norm(v)
    return math.asin(v[2] / n) if n > 1e-6 else 0.0


@given(action, velocity, overload, overload)
def test_constraint_components_within_bounds(a, v, n_f, n_g):
    """C^T a_enu has each component within g sqrt(n_f^2-1), g (n_g - sin th), g (n_f - cos th)."""
    a_e = accel_command_enu(a, v, n_f, n_g)[0]
    a_c = constraint_frame(v)[0].T @ a_e
    th = theta_of(v)
    bound = np.array(
        [
            G_MPS2 * math.sqrt(n_f**2 - 1),
            G_MPS2 * (n_g - math.sin(th)),
            G_MPS2 * (n_f - math.cos(th)),
        ]
    )
    assert np.all(np.abs(a_c) <= bound * (1 + 1e-9) + 1e-9)
    # and it is exactly the clipped fraction of those bounds
    np.testing.assert_allclose(a_c, np.clip(a, -1, 1) * bound, atol=1e-8)


@given(action, velocity, overload, overload)
def test_kernel_agrees_with_constraint_frame(a, v, n_f, n_g):
    """``accel_enu_rows`` (kernel form) equals C @ (a * a_max) with C from ``constraint_frame``."""
    a = np.clip(a, -1, 1)
    out = np.empty((1, 3))
    accel_enu_rows(a[None, :], v[None, :], np.array([n_f]), np.array([n_g]), out)
    cmd = AccelerationCommand(n_f, n_g)
    expected = constraint_frame(v)[0] @ (a * cmd.bounds(v[None, :])[0])
    np.testing.assert_allclose(out[0], expected, atol=1e-9)


@given(velocity.filter(lambda v: np.linalg.norm(v) > 1.0), action, overload, overload)
def test_to_action_inverts_to_enu(v, a, n_f, n_g):
    """``to_action`` recovers an in-range action from its acceleration."""
    cmd = AccelerationCommand(n_f, n_g)
    a = np.clip(a, -1, 1)[None, :]
    np.testing.assert_allclose(cmd.to_action(cmd.to_enu(a, v[None, :]), v[None, :]), a, atol=1e-9)


@given(
    velocity.filter(lambda v: np.linalg.norm(v) > 1.0),
    arrays(np.float64, 3, elements=st.floats(-500.0, 500.0, allow_nan=False)),
)
def test_to_action_keep_turn_direction(v, accel):
    """``keep_turn_direction`` scales (lateral, normal) together: in range, same direction."""
    cmd = AccelerationCommand(8.0, 8.0)
    a = cmd.to_action(accel[None, :], v[None, :], keep_turn_direction=True)[0]
    assert (np.abs(a) <= 1.0).all()
    want = constraint_frame(v)[0].T @ accel / cmd.bounds(v[None, :])[0]
    if max(abs(want[0]), abs(want[2])) > 1e-9:
        cross_2d = a[0] * want[2] - a[2] * want[0]
        assert cross_2d == pytest.approx(0.0, abs=1e-9)
        assert np.dot([a[0], a[2]], [want[0], want[2]]) > 0
    assert a[1] == pytest.approx(np.clip(want[1], -1, 1), abs=1e-12)


def test_level_flight_bounds():
    """Level flight at n_f = n_g = 8: lateral g sqrt(63), tangential 8 g, normal 7 g."""
    b = AccelerationCommand(8.0, 8.0).bounds(np.array([[300.0, 0.0, 0.0]]))[0]
    np.testing.assert_allclose(b, [G_MPS2 * math.sqrt(63), 8 * G_MPS2, 7 * G_MPS2])


def test_axes_directions():
    """Flying east: +lateral points south (right), +tangential east, +normal up."""
    v = np.array([[300.0, 0.0, 0.0]])
    for i, direction in enumerate(([0, -1, 0], [1, 0, 0], [0, 0, 1])):
        a = np.zeros((1, 3))
        a[0, i] = 1.0
        out = accel_command_enu(a, v, 8.0, 8.0)[0]
        assert out @ np.array(direction) == pytest.approx(np.linalg.norm(out))


def test_out_of_range_is_clipped():
    a = validate_action([3.0, -2.0, 0.5], 1)
    np.testing.assert_array_equal(a, [[1.0, -1.0, 0.5]])
    assert a.dtype == np.float64 and a.shape == (1, 3)


@given(velocity, action)
def test_zero_velocity_and_any_velocity_give_finite_command(v, a):
    """Any velocity, zero included, gives a finite command."""
    for vel in (v, np.zeros(3)):
        assert np.isfinite(accel_command_enu(a, vel, 8.0, 8.0)).all()


def test_zero_velocity_uses_level_east_frame():
    """At zero speed the frame is level flight east: normal = g (n_f - 1) straight up."""
    out = accel_command_enu(np.array([0.0, 0.0, 1.0]), np.zeros(3), 8.0, 8.0)[0]
    np.testing.assert_allclose(out, [0.0, 0.0, 7 * G_MPS2], atol=1e-12)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("j", range(3))
def test_non_finite_action_names_component(bad, j):
    """A NaN/inf component raises ValueError naming that component."""
    a = np.zeros(3)
    a[j] = bad
    with pytest.raises(ValueError, match=rf"non-finite {ACTION_NAMES[j]} component"):
        validate_action(a, 1)


def test_non_finite_batched_names_row():
    a = np.zeros((4, 3))
    a[2, 1] = math.nan
    with pytest.raises(ValueError, match=r"action\[2\] has a non-finite tangential"):
        validate_action(a, 4)


@pytest.mark.parametrize(
    "shape, n",
    [((2,), 1), ((4,), 1), ((1, 2), 1), ((2, 3), 1), ((3,), 2), ((3, 3), 2), ((2, 3, 1), 2)],
)
def test_wrong_shape_names_shape(shape, n):
    """A mis-shaped action raises ValueError naming its shape and the one expected."""
    with pytest.raises(ValueError) as exc:
        validate_action(np.zeros(shape), n)
    msg = str(exc.value)
    assert str(shape) in msg
    assert ("(3,)" if n == 1 else f"({n}, 3)") in msg


def test_wrong_shape_nan_reports_shape():
    """Shape is checked before finiteness: a mis-shaped NaN action names the shape."""
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        validate_action(np.full(4, np.nan), 1)


@pytest.mark.parametrize("n_f, n_g", [(0.9, 8.0), (8.0, 1.0), (8.0, 0.5)])
def test_bad_overloads(n_f, n_g):
    with pytest.raises(ValueError, match="overloads"):
        AccelerationCommand(n_f, n_g)


# ------------------------------------------------------------------ physical meaning of the bounds


@given(velocity.filter(lambda v: math.hypot(v[0], v[1]) > 1e-3), overload, overload)
def test_full_commands_give_the_overloads_as_specific_force(v, n_f, n_g):
    """What the bounds mean, for any flight-path angle: at full normal command the specific
    force (a - g_enu, g_enu pointing down) along the upward normal Z_c is n_f g; at full
    tangential command the specific force along the velocity is n_g g; the full lateral
    command with no normal command leaves a total load of n_f g (sqrt(lat^2 + cos^2) at
    the most, level flight). (Not exactly vertical: there the heading is a convention.)"""
    up_g = np.array([0.0, 0.0, G_MPS2])
    u = v / np.linalg.norm(v)
    c = constraint_frame(v)[0]
    nor = accel_command_enu(np.array([0.0, 0.0, 1.0]), v, n_f, n_g)[0]
    assert (nor + up_g) @ c[:, 2] == pytest.approx(n_f * G_MPS2, rel=1e-9, abs=1e-9)
    tan = accel_command_enu(np.array([0.0, 1.0, 0.0]), v, n_f, n_g)[0]
    assert (tan + up_g) @ u == pytest.approx(n_g * G_MPS2, rel=1e-9, abs=1e-9)
    lat = accel_command_enu(np.array([1.0, 0.0, 0.0]), v, n_f, n_g)[0]
    level = np.hypot(np.linalg.norm(lat), G_MPS2)  # lateral part and 1 g of lift
    assert level == pytest.approx(n_f * G_MPS2, rel=1e-9)
    assert lat @ u == pytest.approx(0.0, abs=1e-9)  # the turn does not change the speed


def test_axes_directions_in_a_climb():
    """Flying north in a 30 deg climb: +normal points up and back (toward south),
    +lateral east (the right), +tangential along the climb."""
    g = math.radians(30.0)
    v = np.array([[0.0, 300.0 * math.cos(g), 300.0 * math.sin(g)]])
    expected = ([1.0, 0.0, 0.0], [0.0, math.cos(g), math.sin(g)], [0.0, -math.sin(g), math.cos(g)])
    for i, direction in enumerate(expected):
        a = np.zeros((1, 3))
        a[0, i] = 1.0
        out = accel_command_enu(a, v, 8.0, 8.0)[0]
        np.testing.assert_allclose(out / np.linalg.norm(out), direction, atol=1e-12)
