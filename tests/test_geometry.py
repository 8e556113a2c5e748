"""Frames: the constraint frame C, the Earth-centred z <-> h form, map <-> geodetic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fdm_explorer.config import OriginConfig
from fdm_explorer.core.geometry import (
    MIN_SPEED_FOR_DIRECTION_MPS,
    constraint_frame,
    constraint_to_local,
    enu_to_ned,
    frame_angles,
    frame_of,
    geodetic_to_map,
    h_from_xyz,
    local_to_constraint,
    map_to_geodetic,
    ned_to_enu,
    z_from_h,
)

R_M = 6_371_000.0
speed = st.floats(-400.0, 400.0, allow_nan=False)
velocity = st.tuples(speed, speed, speed).map(np.array)
nonzero_velocity = velocity.filter(lambda v: np.linalg.norm(v) > 1e-3)


def spec_c(v: np.ndarray) -> np.ndarray:
    """C as printed in SPEC section 2, from theta = asin(v^_z) (computed as the equal, better
    conditioned atan2(v_z, |v_h|)) and phi = atan2(v^_y, v^_x)."""
    th, ph = math.atan2(v[2], math.hypot(v[0], v[1])), math.atan2(v[1], v[0])
    st_, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    return np.array([[sp, cp * ct, -cp * st_], [-cp, sp * ct, -sp * st_], [0.0, st_, ct]])


@given(velocity)
def test_constraint_frame_orthonormal_right_handed(v):
    """C^T C = I, X_c x Y_c = Z_c, det C = +1, Z_c points up (z-component cos theta >= 0)."""
    c = constraint_frame(v)[0]
    np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(c[:, 0], c[:, 1]), c[:, 2], atol=1e-12)
    assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-12)
    assert c[2, 2] >= 0.0
    assert c[2, 0] == 0.0  # X_c is horizontal


@given(nonzero_velocity)
def test_constraint_frame_axes(v):
    """Y_c is the unit velocity, Z_c z-component is cos(theta), X_c points to the right."""
    c = constraint_frame(v)[0]
    u = v / np.linalg.norm(v)
    # below MIN_SPEED horizontally the heading is taken as east: Y_c is off by at most that
    tol = 2 * MIN_SPEED_FOR_DIRECTION_MPS / np.linalg.norm(v) + 1e-12
    np.testing.assert_allclose(c[:, 1], u, rtol=0, atol=tol)
    theta = math.atan2(v[2], math.hypot(v[0], v[1]))  # = asin(v^_z)
    assert math.sin(theta) == pytest.approx(u[2], abs=1e-12)
    assert c[2, 2] == pytest.approx(math.cos(theta), abs=1e-12)
    horiz = np.array([v[0], v[1], 0.0])
    if np.linalg.norm(horiz) > 1e-6:  # heading defined (else phi = 0 by convention)
        np.testing.assert_allclose(c, spec_c(v), atol=1e-9)
        right = np.cross(horiz, [0.0, 0.0, 1.0])  # right of the heading: heading x up
        assert right @ c[:, 0] > 0


def test_frame_of_known_headings():
    """East: theta = phi = 0; north: phi = 90 deg (X_c points east, the aircraft's right)."""
    np.testing.assert_allclose(
        constraint_frame(np.array([100.0, 0, 0]))[0], [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-15
    )
    c_north = constraint_frame(np.array([0, 100.0, 0]))[0]
    np.testing.assert_allclose(c_north[:, 0], [1, 0, 0], atol=1e-15)
    c_climb = constraint_frame(np.array([100.0, 0, 100.0]))[0]
    np.testing.assert_allclose(c_climb[:, 2], [-math.sqrt(0.5), 0, math.sqrt(0.5)], atol=1e-12)


@given(velocity)
def test_kernel_frame_matches_batched(v):
    """The scalar kernel ``frame_of`` and the batched ``frame_angles`` agree."""
    batched = np.array([a[0] for a in frame_angles(v[None, :])])
    np.testing.assert_allclose(frame_of(*v), batched, atol=1e-15)


def test_zero_and_vertical_velocity_frames_are_defined():
    """A zero velocity gives level flight east; a vertical one phi = 0; both orthonormal."""
    for v in ([0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [0.0, 0.0, -50.0], [1e-9, 0.0, 0.0]):
        c = constraint_frame(np.array(v))[0]
        assert np.isfinite(c).all()
        np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(np.cross(c[:, 0], c[:, 1]), c[:, 2], atol=1e-12)
    np.testing.assert_array_equal(
        constraint_frame(np.zeros(3))[0], [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]
    )


@given(velocity, st.tuples(speed, speed, speed).map(np.array))
def test_constraint_local_round_trip(v, a):
    """``constraint_to_local`` is C @ a and ``local_to_constraint`` is C^T @ a."""
    c = constraint_frame(v)[0]
    ang = frame_angles(v[None, :])
    a_e = constraint_to_local(a[None, :], *ang)[0]
    np.testing.assert_allclose(a_e, c @ a, atol=1e-9)
    np.testing.assert_allclose(local_to_constraint(a_e[None, :], *ang)[0], a, atol=1e-9)


xy = st.floats(-7600.0, 7600.0, allow_nan=False)
height = st.floats(0.0, 9000.0, allow_nan=False)


@given(xy, xy, height)
def test_z_h_round_trip(x, y, h):
    """h -> z -> h returns h (the Earth-centred form of the paper)."""
    z = z_from_h(np.array(x), np.array(y), np.array(h), R_M)
    assert z > 0
    assert h_from_xyz(np.array(x), np.array(y), z, R_M) == pytest.approx(h, abs=1e-6)
    assert math.sqrt(x * x + y * y + z * z) == pytest.approx(R_M + h, abs=1e-6)


def test_curvature_drop_at_map_corner():
    """At the map corner the sphere drops a few metres below the tangent plane."""
    hw = 7500.0
    z = z_from_h(np.array(hw), np.array(hw), np.array(0.0), R_M)
    drop = R_M - z
    assert 1.0 < drop < 20.0
    assert drop == pytest.approx((2 * hw**2) / (2 * R_M), rel=1e-3)


@given(xy, xy, height, st.floats(-60.0, 60.0), st.floats(-179.0, 179.0), st.floats(-100.0, 3000.0))
def test_geodetic_round_trip(x, y, h, lat0, lon0, alt0):
    """map -> WGS-84 -> map returns the point within 1 cm, altitude within 1e-6 m."""
    origin = OriginConfig(lat_deg=lat0, lon_deg=lon0, ground_alt_m=alt0)
    lat, lon, alt = map_to_geodetic(np.array([x]), np.array([y]), np.array([h]), origin)
    assert np.all(np.abs(lat) <= 90) and alt[0] == pytest.approx(alt0 + h, abs=1e-6)
    x2, y2, h2 = geodetic_to_map(lat, lon, alt, origin)
    assert math.hypot(x2[0] - x, y2[0] - y) < 0.01
    assert h2[0] == pytest.approx(h, abs=1e-6)


def test_geodetic_axes():
    """Map x is east (longitude grows), y is north (latitude grows), origin maps to origin."""
    o = OriginConfig()
    lat, lon, alt = map_to_geodetic(
        np.array([0.0, 1000.0, 0.0]), np.array([0.0, 0.0, 1000.0]), np.array([0.0, 0.0, 0.0]), o
    )
    assert lat[0] == pytest.approx(o.lat_deg) and lon[0] == pytest.approx(o.lon_deg)
    assert lon[1] > o.lon_deg and lat[1] == pytest.approx(o.lat_deg, abs=1e-6)
    assert lat[2] > o.lat_deg and lon[2] == pytest.approx(o.lon_deg, abs=1e-9)


def test_ned_enu():
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(ned_to_enu(v), [[2.0, 1.0, -3.0]])
    np.testing.assert_array_equal(enu_to_ned(ned_to_enu(v)), v)


# ------------------------------------------------------------------ independent references


@given(nonzero_velocity.filter(lambda v: math.hypot(v[0], v[1]) > 1e-3))
def test_constraint_frame_equals_cross_product_construction(v):
    """C built another way, from vectors only: Y_c = v^, X_c = (v^ x up) / |.| (to the right,
    horizontal), Z_c = X_c x Y_c (upward normal)."""
    y = v / np.linalg.norm(v)
    x = np.cross(y, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    np.testing.assert_allclose(constraint_frame(v)[0], np.column_stack([x, y, z]), atol=1e-9)


@pytest.mark.parametrize("lat0", [0.0, 47.0, -60.0])
def test_geodetic_scale(lat0):
    """1 km east / north of the origin is 1 km on the ellipsoid: the longitude step times
    the parallel's radius N cos(lat), the latitude step times the meridian radius M
    (WGS-84), to 2 mm (the ENU plane vs the ellipsoid over 1 km: < 1 mm)."""
    a, f = 6378137.0, 1.0 / 298.257223563
    e2 = f * (2.0 - f)
    s = math.sin(math.radians(lat0))
    n_rad = a / math.sqrt(1.0 - e2 * s * s)
    m_rad = a * (1.0 - e2) / (1.0 - e2 * s * s) ** 1.5
    o = OriginConfig(lat_deg=lat0, lon_deg=10.0, ground_alt_m=0.0)
    lat, lon, _ = map_to_geodetic(np.array([1000.0, 0.0]), np.array([0.0, 1000.0]), np.zeros(2), o)
    east_m = math.radians(lon[0] - 10.0) * n_rad * math.cos(math.radians(lat0))
    north_m = math.radians(lat[1] - lat0) * m_rad
    assert east_m == pytest.approx(1000.0, abs=2e-3)
    assert north_m == pytest.approx(1000.0, abs=2e-3)


def test_enu_to_ned_known_vector():
    """East 1, north 2, up 3 is north 2, east 1, down -3."""
    np.testing.assert_array_equal(enu_to_ned(np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])
