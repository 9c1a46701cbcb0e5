"""Route geometry: arcs end where geometry says, heading and curvature, projection."""

import math

import numpy as np
import pytest

from vehiclesim.physics.route import RoutePath
from vehiclesim.scenario import Route, RouteSegment

POS_TOL_M = 1e-3  # m: sample interpolation at a curvature step is ~1e-4 m
ANGLE_TOL_RAD = 1e-9  # heading is integrated analytically
PROJ_TOL_M = 1e-6  # m: Newton stops at 1e-6 m steps


def _route(transition_m: float, turn_deg: float = 90.0, arc_m: float = 100.0) -> Route:
    return Route(
        segments=[
            RouteSegment(length_m=50.0),
            RouteSegment(length_m=arc_m, turn_deg=turn_deg),
            RouteSegment(length_m=50.0),
        ],
        transition_m=transition_m,
    )


def test_quarter_circle_ends_at_the_geometric_point():
    path = RoutePath.from_scenario(_route(0.0), heading_deg=0.0)
    R = 100.0 / (math.pi / 2)
    # North 50 m, a left quarter circle of radius R (centre to the west), then west 50 m.
    np.testing.assert_allclose(path.point(50.0), [0.0, 50.0], atol=POS_TOL_M)
    np.testing.assert_allclose(path.point(150.0), [-R, 50.0 + R], atol=POS_TOL_M)
    np.testing.assert_allclose(path.point(200.0), [-R - 50.0, 50.0 + R], atol=POS_TOL_M)
    assert path.yaw(200.0) == pytest.approx(math.pi / 2, abs=ANGLE_TOL_RAD)
    np.testing.assert_allclose(path.tangent(200.0), [-1.0, 0.0], atol=1e-12)
    assert path.length_m == pytest.approx(200.0)


def test_transition_keeps_the_total_turn_and_makes_curvature_continuous():
    path = RoutePath.from_scenario(_route(20.0), heading_deg=90.0)  # starts east
    assert path.yaw(path.length_m) - path.yaw(0.0) == pytest.approx(math.pi / 2, abs=ANGLE_TOL_RAD)
    np.testing.assert_allclose(path.tangent(0.0), [1.0, 0.0], atol=1e-12)
    s = np.linspace(0.0, path.length_m, 4001)
    k = path.curvature(s)
    k_arc = (math.pi / 2) / 100.0
    # Largest jump between samples 0.05 m apart: the ramp slope times the spacing.
    assert np.max(np.abs(np.diff(k))) <= k_arc / 20.0 * (s[1] - s[0]) * 1.01
    assert path.curvature(100.0) == pytest.approx(k_arc)
    assert path.curvature(50.0) == pytest.approx(k_arc / 2)


def test_heading_matches_the_direction_of_the_points():
    path = RoutePath.from_scenario(_route(20.0, turn_deg=-120.0), heading_deg=30.0)
    s = np.linspace(1.0, path.length_m - 1.0, 50)
    h = 1e-4
    chord = (path.point(s + h) - path.point(s - h)) / (2 * h)
    # Cubic Hermite between 0.5 m samples: its slope is good to ~h^2 kappa^2, 1e-5.
    np.testing.assert_allclose(chord, path.tangent(s), atol=2e-5)


@pytest.mark.parametrize("with_hint", [False, True])
def test_project_round_trips_point(with_hint):
    path = RoutePath.from_scenario(_route(20.0, turn_deg=160.0, arc_m=60.0), heading_deg=200.0)
    rng = np.random.default_rng(3)
    for s in rng.uniform(-10.0, path.length_m + 10.0, 40):
        lat = rng.uniform(-5.0, 5.0)
        t = path.tangent(s)
        xy = path.point(s) + lat * np.array([-t[1], t[0]])  # left normal
        s_hat, lat_hat = path.project(xy, s + 1.5 if with_hint else None)
        assert s_hat == pytest.approx(s, abs=PROJ_TOL_M)
        assert lat_hat == pytest.approx(lat, abs=PROJ_TOL_M)


def test_straight_extension_beyond_the_ends():
    path = RoutePath.from_scenario(_route(0.0), heading_deg=0.0)
    end, t_end = path.point(path.length_m), path.tangent(path.length_m)
    np.testing.assert_allclose(path.point(path.length_m + 30.0), end + 30.0 * t_end, atol=1e-9)
    np.testing.assert_allclose(path.point(-7.0), [0.0, -7.0], atol=1e-9)
    assert path.curvature(path.length_m + 1.0) == 0.0
