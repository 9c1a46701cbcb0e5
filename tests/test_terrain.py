"""Terrain: analytic gradient, exact ray casts, grades, bumps, friction patches."""

import math

import numpy as np
import pytest

from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.terrain import Terrain
from vehiclesim.scenario import Bump, FrictionPatch, Grade, Route, RouteSegment, Rut
from vehiclesim.scenario import Terrain as TerrainConfig

ROUTE = Route(
    segments=[
        RouteSegment(length_m=80.0),
        RouteSegment(length_m=120.0, turn_deg=60.0),
        RouteSegment(length_m=300.0),
    ],
    transition_m=20.0,
)
FD_STEP_M = 1e-5
GRAD_TOL = 1e-6  # central differences of a smooth surface at 1e-5 m: ~1e-8, plus rounding
RAY_TOL_M = 1e-5  # m: the ray-cast hit lies on height() to this (Newton, 2 steps)


def _terrain(**cfg) -> Terrain:
    path = RoutePath.from_scenario(ROUTE, heading_deg=45.0)
    return Terrain.from_scenario(TerrainConfig(**cfg), path, np.random.default_rng(7))


FULL = {
    "roughness_rms_m": 0.02,
    "roughness_min_wavelength_m": 3.0,
    "hills_amplitude_m": 3.0,
    "cross_slope_percent": 3.0,
    "crown_percent": 2.0,
    "ruts": [Rut(s_start_m=20, s_end_m=300, depth_m=0.03)],
    "grades": [
        Grade(s_start_m=40, s_end_m=120, grade_percent=6.0),
        Grade(s_start_m=120, s_end_m=200, grade_percent=-4.0),
    ],
    "bumps": [Bump(s_m=150, height_m=0.15, length_m=4.0)],
    "patches": [
        FrictionPatch(s_start_m=60, s_end_m=90, mu=0.1, lateral_min_m=-2.0, lateral_max_m=1.0)
    ],
}


def _road_points(ter: Terrain, n: int, lat_max: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(5.0, 480.0, n)
    lat = rng.uniform(-lat_max, lat_max, n)
    t = ter.route.tangent(s)
    return ter.route.point(s) + lat[:, None] * np.column_stack((-t[:, 1], t[:, 0])), s, lat


def test_gradient_matches_finite_differences_on_and_beside_the_road():
    ter = _terrain(**FULL)
    xy, _, _ = _road_points(ter, 300, 12.0)
    g = ter.gradient(xy)
    gx = (ter.height(xy + [FD_STEP_M, 0]) - ter.height(xy - [FD_STEP_M, 0])) / (2 * FD_STEP_M)
    gy = (ter.height(xy + [0, FD_STEP_M]) - ter.height(xy - [0, FD_STEP_M])) / (2 * FD_STEP_M)
    np.testing.assert_allclose(g[:, 0], gx, atol=GRAD_TOL)
    np.testing.assert_allclose(g[:, 1], gy, atol=GRAD_TOL)
    n = ter.normal(xy)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    np.testing.assert_allclose(n[:, :2] / n[:, 2:], -g, atol=1e-12)


def test_hinted_and_global_queries_agree():
    ter = _terrain(**FULL)
    xy, s, _ = _road_points(ter, 100, 4.0, seed=1)
    np.testing.assert_allclose(ter.height(xy, s + 0.3), ter.height(xy), atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("hinted", [False, True])
def test_ray_cast_hits_the_surface(hinted):
    ter = _terrain(**FULL)
    rng = np.random.default_rng(2)
    for _ in range(50):
        xy, s, _ = _road_points(ter, 4, 4.0, seed=int(rng.integers(1 << 30)))
        above = rng.uniform(0.1, 0.8, 4)
        o = np.column_stack((xy, ter.height(xy) + above))
        d = np.column_stack((rng.normal(0.0, 0.1, (4, 2)), -np.ones(4)))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        hit, dist, p, n, mu = ter.ray_cast(o, d, 1.0, s + 0.05 if hinted else None)
        assert hit.all()
        np.testing.assert_allclose(p, o + dist[:, None] * d, atol=1e-12)
        np.testing.assert_allclose(p[:, 2], ter.height(p[:, :2]), atol=RAY_TOL_M)
        np.testing.assert_allclose(n, ter.normal(p[:, :2]), atol=1e-4)  # normal at ~1e-5 m
        np.testing.assert_allclose(mu, ter.friction(p[:, :2]), atol=1e-6)
    # A ray that ends above the ground misses and reports max_length.
    hit, dist, *_ = ter.ray_cast(o, d, 0.05, s if hinted else None)
    assert not hit.any() and np.all(dist == 0.05)


def test_grade_climbs_by_grade_times_length_and_bump_has_its_height():
    ter = _terrain(
        roughness_rms_m=0.0,
        grades=[Grade(s_start_m=100, s_end_m=300, grade_percent=5.0)],
        bumps=[Bump(s_m=400, height_m=0.2, length_m=5.0)],
    )
    path = ter.route
    z = ter.height(path.point(np.array([50.0, 200.0, 350.0, 400.0, 402.5, 420.0])))
    assert z[0] == pytest.approx(0.0, abs=1e-12)
    assert z[1] == pytest.approx(0.05 * 100.0, abs=1e-9)  # ramps are symmetric about the ends
    assert z[2] == pytest.approx(0.05 * 200.0, abs=1e-9)
    assert z[3] - z[2] == pytest.approx(0.2, abs=1e-9)
    assert z[4] - z[2] == pytest.approx(0.0, abs=1e-9)
    # Slope along the road on the grade: 5 %, continuous through the 20 m vertical curve.
    s = np.linspace(80.0, 130.0, 501)
    dz = np.diff(ter.height(path.point(s))) / np.diff(s)
    assert dz[-1] == pytest.approx(0.05, abs=1e-6)
    assert np.max(np.abs(np.diff(dz))) < 0.05 / 20.0 * 0.1 * 1.01  # bounded vertical curvature


def test_friction_patch_with_smooth_edges():
    ter = _terrain(**FULL)
    p = ter.route.point
    t = ter.route.tangent(75.0)
    left = np.array([-t[1], t[0]])
    pts = np.array([p(75.0), p(75.0) + 3.0 * left, p(30.0), p(60.0), p(75.0) + 1.0 * left])
    mu = ter.friction(pts)
    np.testing.assert_allclose(mu[:3], [0.1, 0.9, 0.9], atol=1e-12)
    assert mu[3] == pytest.approx(0.5, abs=1e-9)  # halfway up the 0.5 m ramp at the edge
    assert mu[4] == pytest.approx(0.5, abs=1e-9)


def test_same_seed_same_terrain_and_roughness_rms():
    a, b = _terrain(roughness_rms_m=0.02), _terrain(roughness_rms_m=0.02)
    xy = np.random.default_rng(5).uniform(-300, 300, (20000, 2))
    np.testing.assert_array_equal(a.rough.eval(xy)[0], b.rough.eval(xy)[0])
    # rms of a sum of 16 waves over a 600 m square: within 15 % of the configured value.
    assert np.std(a.rough.eval(xy)[0]) == pytest.approx(0.02, rel=0.15)
    assert math.isclose(math.sqrt(0.5 * float(a.rough.amp @ a.rough.amp)), 0.02)


def test_mesh_shapes_and_patch_colour():
    ter = _terrain(**FULL)
    v, f, c = ter.mesh(ter.route.point(75.0), 20.0, 1.0)
    assert v.shape == (21 * 21, 3) and f.shape == (2 * 20 * 20, 3) and c.shape == (21 * 21, 4)
    assert f.max() == len(v) - 1
    np.testing.assert_allclose(v[:, 2], ter.height(v[:, :2].astype(float)), atol=1e-5)
    centre = np.argmin(np.linalg.norm(v[:, :2] - ter.route.point(75.0), axis=1))
    assert tuple(c[centre]) == (190, 225, 255, 255)  # ice, light blue


def test_compiled_kernels_equal_their_python_source():
    """numba's compiled route projection and road ray cast and the same functions run as
    Python agree (ALIGN_NUMBA=0 runs the Python)."""
    from vehiclesim.physics.road_kernels import RAY_DTYPE, ray_cast_road
    from vehiclesim.physics.route import route_project_many

    t = _terrain(**{k: v for k, v in FULL.items() if k != "hills_amplitude_m"})
    route = t.route
    rng = np.random.default_rng(5)
    s = rng.uniform(0.0, route.length_m, 64)
    tan = route.tangent(s)
    xy = route.point(s) + rng.uniform(-4, 4, 64)[:, None] * np.column_stack((-tan[:, 1], tan[:, 0]))
    hint = np.ascontiguousarray(s + rng.normal(0, 1.0, 64))
    a, b = np.empty((64, 2)), np.empty((64, 2))
    for window in (0, 12):
        route_project_many(
            route.table,
            route._knots,
            route.spacing_m,
            route.length_m,
            np.ascontiguousarray(xy),
            hint,
            window,
            a,
        )
        getattr(route_project_many, "py_func", route_project_many)(
            route.table,
            route._knots,
            route.spacing_m,
            route.length_m,
            np.ascontiguousarray(xy),
            hint,
            window,
            b,
        )
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)  # m; last-bit rounding only
    o = np.column_stack((xy, t.height(xy) + 0.6))
    d = np.tile([0.0, 0.0, -1.0], (64, 1)) + rng.normal(0, 0.05, (64, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ra, rb = np.empty(64, RAY_DTYPE), np.empty(64, RAY_DTYPE)
    args = (
        o,
        d,
        0.66,
        np.ascontiguousarray(s),
        route.table,
        route.spacing_m,
        route.length_m,
        *t.kernel_tables,
        2,
    )
    assert ray_cast_road(*args, ra)
    assert getattr(ray_cast_road, "py_func", ray_cast_road)(*args, rb)
    np.testing.assert_allclose(
        ra.view(np.float64), rb.view(np.float64), rtol=0, atol=1e-9
    )  # m, unit normals, mu, s
    # And the kernel's hits lie on the numpy surface model.
    hit = ra["hit"] != 0.0
    assert hit.all()
    np.testing.assert_allclose(ra["point"][:, 2], t.height(ra["point"][:, :2]), atol=RAY_TOL_M)


def test_crown_and_ruts_have_their_shape():
    """The crown falls at its slope to both sides of its crown line (rounded at the
    crest); each rut is a trough of its depth at +-spacing / 2, entered over 10 m."""
    ter = _terrain(
        roughness_rms_m=0.0,
        crown_percent=2.0,
        crown_offset_m=1.75,
        ruts=[Rut(s_start_m=300, s_end_m=480, depth_m=0.03, width_m=0.6, spacing_m=1.9)],
    )
    t = ter.route.tangent(350.0)
    left = np.array([-t[1], t[0]])

    def z(s: float, lat: float) -> float:
        return float(ter.height((ter.route.point(s) + lat * left)[None, :])[0])

    k, r = 0.02, 0.5  # slope, crest rounding (m)
    assert z(250.0, 1.75) == pytest.approx(-k * r / 2, abs=1e-9)
    for lat in (0.0, -2.0, 4.5):  # 1.75, 3.75, 2.75 m from the crown line
        assert z(250.0, lat) == pytest.approx(-k * abs(lat - 1.75), abs=1e-9)
    crown_at = {lat: z(350.0, lat) - z(250.0, lat) for lat in (-0.95, 0.95, 0.0, -1.25, 0.65)}
    assert crown_at[-0.95] == pytest.approx(-0.03, abs=1e-9)  # trough bottoms
    assert crown_at[0.95] == pytest.approx(-0.03, abs=1e-9)
    for lat in (0.0, -1.25, 0.65):  # between and beside the troughs: no rut
        assert crown_at[lat] == pytest.approx(0.0, abs=1e-9)
    assert z(305.0, 0.95) - z(250.0, 0.95) == pytest.approx(-0.015, abs=1e-9)  # mid-ramp
    assert z(295.0, 0.95) == pytest.approx(z(250.0, 0.95), abs=1e-9)  # before the section


def test_the_scenarios_rut_limit_is_the_kernels():
    from vehiclesim.physics.cross_section import MAX_RUTS
    from vehiclesim.scenario import Terrain as Cfg

    rut = {"s_start_m": 0.0, "s_end_m": 10.0, "depth_m": 0.01}
    Cfg(ruts=[rut] * MAX_RUTS)
    with pytest.raises(ValueError, match="ruts"):
        Cfg(ruts=[rut] * (MAX_RUTS + 1))
