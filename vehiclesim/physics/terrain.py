"""Terrain: height and friction as analytic functions of world position.

The terrain is a closed-form function, not a stored grid, so a 10 km route costs no
memory and every query is exact. World frame w: x East, y North, z Up (m).

With ``(s, l)`` the route distance and the lateral offset (+ left of travel) of a point
(:meth:`RoutePath.project`), the height is

    z = G(s) + rho(l) B(s) + X(l) + (1 - rho(l)) H(x, y) + R(x, y)

G   road elevation: the integral of the scenario ``grades`` (percent, + uphill in the
    direction of travel); each grade's edges are ramped over up to 20 m, so the road has
    parabolic vertical curves (continuous slope, bounded vertical curvature) and no kink.
    G applies across the whole terrain, so the land rises and falls with the road.
B   cosine ``bumps`` across the road, ``height_m * (1 + cos(2 pi (s - s_m) / length_m)) / 2``
    for ``|s - s_m| < length_m / 2`` (centred on ``s_m``; zero slope at the edges).
X   the road's cross-section (:mod:`vehiclesim.physics.cross_section`): cross slope
    (+ rises to the left of travel), crown and ruts, each eased to level beside the road.
H   rolling hills (6 seeded waves, rms ``hills_amplitude_m / sqrt 2``, wavelengths
    0.5..2 x ``hills_wavelength_m``), faded out near the route: zero for |l| <= 5 m,
    full beyond 5 m + max(7 m, 4 x hills_amplitude_m) (so the bank stays below ~1:3).
R   roughness everywhere, including the road: 16 seeded plane waves with wavelengths
    log-spaced over [1, 8] x ``roughness_min_wavelength_m``, amplitude proportional to the
    wavelength (a road-like spectrum), scaled to ``roughness_rms_m``.
rho road weight: 1 for |l| <= 5 m, a C1 smoothstep to 0 at |l| = 12 m.

Friction is ``terrain.mu`` with each patch blended in over a 0.5 m ramp at its edges
(in s and in l). Far from the route, where the nearest route point jumps (the medial
axis between two branches of a looping route), G(s) may be discontinuous; the road and
its 12 m shoulders are always smooth.
"""

from __future__ import annotations

import math

import numpy as np

from vehiclesim.physics.cross_section import MAX_RUTS, RUT_COLUMNS, cross_section_many
from vehiclesim.physics.road_kernels import (
    PATCH_RAMP_M,
    RAY_DTYPE,
    ROAD_DTYPE,
    ROAD_HALF_WIDTH_M,
    SHOULDER_M,
    friction_patch_table,
    ray_cast_road,
    ray_outputs,
)
from vehiclesim.physics.road_profile import META_N, RoadProfile
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.terrain_shapes import (
    Waves,
    nearest_point,
    normal_from_gradient,
    ramp_integral,
    smooth_box,
    smoothstep_down,
)
from vehiclesim.scenario import Terrain as TerrainConfig

GRADE_RAMP_M = 20.0  # m: longest vertical-curve length at a grade change
N_ROUGH_WAVES = 16
N_HILL_WAVES = 6
_NEAR_ROUTE_M = 15.0  # m: points closer than this get the exact (Newton) projection


SURFACE_RGBA = {
    "road": (70, 70, 75, 255),
    "ground": (96, 128, 64, 255),
    "ice": (190, 225, 255, 255),
    "snow": (245, 245, 250, 255),
    "wet": (35, 35, 45, 255),
    "gravel": (140, 105, 70, 255),
    "dry": (110, 110, 110, 255),
}


class Terrain:
    """The analytic terrain of a scenario (see the module docstring for the model).

    All queries are vectorised over k points; positions are world xy (k, 2), m.
    """

    def __init__(
        self,
        cfg: TerrainConfig,
        route: RoutePath,
        rough: Waves,
        hills: Waves,
        profile: RoadProfile | None = None,
    ):
        self.cfg = cfg
        self.route = route
        self.rough = rough
        self.hills = hills
        self.profile = profile
        g = cfg.grades
        self._g_a = np.array([x.s_start_m for x in g])
        self._g_b = np.array([x.s_end_m for x in g])
        self._g_val = np.array([x.grade_percent / 100.0 for x in g])
        self._g_w = np.minimum(GRADE_RAMP_M, self._g_b - self._g_a)
        b = cfg.bumps
        self._b_s = np.array([x.s_m for x in b])
        self._b_h = np.array([x.height_m for x in b])
        self._b_L = np.array([x.length_m for x in b])
        self._has_hills = cfg.hills_amplitude_m > 0.0
        # Hills fade in over at least 4 amplitudes, so the bank beside the road is no
        # steeper than about 1 in 3 however high the hills are.
        self._hills_fade_m = max(SHOULDER_M, 4.0 * cfg.hills_amplitude_m)
        self._has_rough = cfg.roughness_rms_m > 0.0
        self.last_ray_s: np.ndarray | None = None
        self.ray_newton_steps = 3  # the normal is taken at the second estimate
        self.fast_ray_newton_steps = 2  # from the roughness-free hit (see _ray_cast_fast)
        self.ray_fallbacks = 0  # hinted ray casts that needed the general (numpy) path
        self.kernel_tables = self._kernel_tables()

    def _kernel_tables(self) -> tuple[np.ndarray, ...]:
        """The road model for the compiled kernels: (road record (0-d ROAD_DTYPE),
        grades, bumps, waves, patches), the arguments of :func:`ray_cast_road`."""
        cfg = self.cfg
        if self._g_val.size:
            # Grade profile as a piecewise-quadratic G(s) on sorted breakpoints, so the
            # scalar path costs one bisection whatever the number of grades.
            h = 0.5 * self._g_w
            bp = np.unique(
                np.concatenate((self._g_a - h, self._g_a + h, self._g_b - h, self._g_b + h))
            )
            Ra, ra = ramp_integral(bp[:, None] - self._g_a, self._g_w)
            Rb, rb = ramp_integral(bp[:, None] - self._g_b, self._g_w)
            g = (ra - rb) @ self._g_val
            slope = np.append(np.diff(g) / np.diff(bp), 0.0)
            grades = np.column_stack((bp, (Ra - Rb) @ self._g_val, g, slope))
        else:
            grades = np.zeros((0, 4))
        start = self._b_s - 0.5 * self._b_L
        order = np.argsort(start)
        bumps = np.column_stack((start, self._b_s, self._b_h, self._b_L))[order]
        if self._has_rough:
            k, A, ph = self.rough.k_xy, self.rough.amp, self.rough.phase
            kx, ky = k[:, 0], k[:, 1]
            waves = np.column_stack(
                (kx, ky, ph, A, -A * kx, -A * ky, -A * kx**2, -A * kx * ky, -A * ky**2)
            )
        else:
            waves = np.zeros((0, 9))
        patches = friction_patch_table(cfg.patches)
        ruts = np.zeros((MAX_RUTS, RUT_COLUMNS))
        for j, r in enumerate(cfg.ruts):
            ruts[j] = (r.s_start_m, r.s_end_m, r.depth_m, r.width_m, r.spacing_m)
        road = np.array(
            (
                float(self._b_L.max()) if self._b_L.size else 0.0,
                cfg.cross_slope_percent / 100.0,
                self._has_hills,
                cfg.mu,
                cfg.crown_percent / 100.0,
                cfg.crown_offset_m,
                len(cfg.ruts),
                ruts,
            ),
            dtype=ROAD_DTYPE,
        )
        tables = (
            road,
            *(np.ascontiguousarray(t, dtype=float) for t in (grades, bumps, waves, patches)),
        )
        for t in tables:
            t.flags.writeable = False
        return (*tables, *self._profile_tables())

    def _profile_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(pmeta, ptab) of the road profile's current window (no rows: no profile)."""
        if self.profile is None:
            return np.zeros(META_N), np.zeros((0, 2))
        return self.profile.meta, self.profile.samples

    def cover_profile(self, s_lo: float, s_hi: float) -> None:
        """Make the road profile's kernel window cover route distances [s_lo, s_hi] m
        (the rays of this step); cheap when it already does."""
        p = self.profile
        if p is not None and (s_lo < p.window_lo_m or s_hi > p.window_hi_m):
            p.window(s_lo, s_hi)
            self.kernel_tables = (*self.kernel_tables[:5], *self._profile_tables())

    @classmethod
    def from_scenario(
        cls,
        cfg: TerrainConfig,
        route: RoutePath,
        rng: np.random.Generator,
        track_m: float = 1.55,
    ) -> Terrain:
        """Terrain of a scenario's ``[terrain]`` section; ``rng`` draws the waves (and
        the road profile's seed); ``track_m`` m, the wheel track the profile's two tracks
        follow."""
        lam = cfg.roughness_min_wavelength_m
        rough = Waves.random(rng, N_ROUGH_WAVES, lam, 8.0 * lam, cfg.roughness_rms_m, 1.0)
        hl = cfg.hills_wavelength_m
        hills = Waves.random(
            rng, N_HILL_WAVES, 0.5 * hl, 2.0 * hl, cfg.hills_amplitude_m / math.sqrt(2.0), 0.0
        )
        profile = None
        if cfg.road_class != "none":
            # Drawn after the waves, and only with a profile: the waves stay the same.
            profile = RoadProfile(
                cfg.road_class,
                int(rng.integers(0, 2**62)),
                track_m,
                cfg.road_min_wavelength_m,
                cfg.road_max_wavelength_m,
                cfg.contact_patch_m,
            )
        return cls(cfg, route, rough, hills, profile)

    # -- route coordinates ---------------------------------------------------------------

    def route_coords(
        self, xy: np.ndarray, s_hint: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(s, l, t, kappa)``: route distance (k,), lateral (k,), unit tangent (k, 2) and
        curvature (k,) of the nearest route point of each xy (k, 2)."""
        xy = np.asarray(xy, dtype=float)
        k = xy.shape[0]
        route = self.route
        s = np.empty(k)
        lat = np.empty(k)
        t = np.empty((k, 2))
        kap = np.empty(k)
        todo = []
        if s_hint is not None:
            for j in range(k):
                x, y = float(xy[j, 0]), float(xy[j, 1])
                res = route.project_xy(x, y, float(s_hint[j]))
                if res is None:
                    todo.append(j)
                    continue
                s[j], lat[j] = res
                _, _, t[j, 0], t[j, 1], kap[j] = route._point_scalar(s[j])
        else:
            todo = list(range(k))
        if todo:
            idx = np.asarray(todo)
            s_b, lat_b = self._project_bulk(xy[idx])
            s[idx], lat[idx] = s_b, lat_b
            t[idx] = route.tangent(s_b)
            kap[idx] = route.curvature(s_b)
        return s, lat, t, kap

    def _project_bulk(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest route point for many points without hints (meshes)."""
        route = self.route
        # Coarse search on every 10th sample (5 m), then project_many's +/- 6 m window
        # refines: 10x cheaper than searching all samples, same answer near the route.
        stride = 10
        pts = route.samples_xy[::stride]
        centre = xy.mean(axis=0)
        radius = float(np.max(np.linalg.norm(xy - centre, axis=1)))
        d_c = np.linalg.norm(pts - centre, axis=1)
        # Any point's nearest sample lies within d(centre) + 2 radius of the centre.
        cand = np.flatnonzero(d_c <= d_c.min() + 2.0 * radius + 2.0 * stride * route.spacing_m)
        s = cand[nearest_point(np.ascontiguousarray(xy), np.ascontiguousarray(pts[cand]))] * (
            stride * route.spacing_m
        )
        s_out, lat = route.project_many(xy, s)
        # Far from the route Newton with curvature is not needed (nor always unique): one
        # straight-line step from the nearest sample keeps s continuous there.
        tan = route.tangent(s)
        rel = xy - route.point(s)
        lat_far = tan[:, 0] * rel[:, 1] - tan[:, 1] * rel[:, 0]
        far = np.abs(lat_far) > _NEAR_ROUTE_M
        s_out[far] = s[far] + (rel[far] * tan[far]).sum(axis=1)
        lat[far] = lat_far[far]
        return s_out, lat

    # -- the surface -----------------------------------------------------------------

    def _surface(
        self, xy: np.ndarray, s: np.ndarray, lat: np.ndarray, t: np.ndarray, kap: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Height (k,) and gradient dz/dxy (k, 2) given the route coordinates."""
        # numpy, not the scalar kernels: it also has the hills, and serves the large grids
        # (meshes) and the general ray cast; the kernels are the per-step path.
        dz_ds = np.zeros_like(s)
        z = np.zeros_like(s)
        if self._g_val.size:
            Ra, ra = ramp_integral(s[:, None] - self._g_a, self._g_w)
            Rb, rb = ramp_integral(s[:, None] - self._g_b, self._g_w)
            z += (Ra - Rb) @ self._g_val
            dz_ds += (ra - rb) @ self._g_val
        rho, drho = smoothstep_down(np.abs(lat), ROAD_HALF_WIDTH_M, ROAD_HALF_WIDTH_M + SHOULDER_M)
        drho *= np.sign(lat)
        dz_dl = np.zeros_like(s)
        if self._b_h.size:
            u = 2.0 * np.pi * (s[:, None] - self._b_s) / self._b_L
            on = np.abs(u) < np.pi
            Bz = np.where(on, 0.5 * (1.0 + np.cos(u)), 0.0) @ self._b_h
            dB = np.where(on, -np.pi * np.sin(u), 0.0) @ (self._b_h / self._b_L)
            z += rho * Bz
            dz_ds += rho * dB
            dz_dl += drho * Bz
        rd = self.kernel_tables[0][()]
        zx, zxs, zxl = cross_section_many(
            float(rd["cross"]),
            float(rd["crown"]),
            float(rd["crown_l0"]),
            int(rd["n_ruts"]),
            np.ascontiguousarray(rd["ruts"]),
            np.ascontiguousarray(s, dtype=float),
            np.ascontiguousarray(lat, dtype=float),
        )
        z += zx
        dz_ds += zxs
        dz_dl += zxl
        grad = np.zeros((len(s), 2))
        if self._has_hills and np.max(np.abs(lat)) > ROAD_HALF_WIDTH_M:
            rho_h, drho_h = smoothstep_down(
                np.abs(lat), ROAD_HALF_WIDTH_M, ROAD_HALF_WIDTH_M + self._hills_fade_m
            )
            drho_h *= np.sign(lat)
            Hz, Hg = self.hills.eval(xy)
            z += (1.0 - rho_h) * Hz
            grad += (1.0 - rho_h)[:, None] * Hg
            dz_dl -= drho_h * Hz
        if self._has_rough:
            Rz, Rg = self.rough.eval(xy)
            z += Rz
            grad += Rg
        if self.profile is not None:
            on = np.abs(lat) < ROAD_HALF_WIDTH_M + SHOULDER_M
            if np.any(on):
                zp, zps, zpl = self.profile.eval(s[on], lat[on])
                r_on, dr_on = rho[on], drho[on]
                z[on] += r_on * zp
                dz_ds[on] += r_on * zps
                dz_dl[on] += r_on * zpl + dr_on * zp
        # Chain rule: grad s = t / (1 - kappa l), grad l = left normal (-t_y, t_x).
        gs = dz_ds / np.maximum(1.0 - kap * lat, 0.1)
        grad[:, 0] += gs * t[:, 0] - dz_dl * t[:, 1]
        grad[:, 1] += gs * t[:, 1] + dz_dl * t[:, 0]
        return z, grad

    def height(self, xy: np.ndarray, s_hint: np.ndarray | None = None) -> np.ndarray:
        """Terrain height z (k,), m, at world xy (k, 2)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return self._surface(xy, *self.route_coords(xy, s_hint))[0]

    def gradient(self, xy: np.ndarray, s_hint: np.ndarray | None = None) -> np.ndarray:
        """Analytic slope (dz/dx, dz/dy) (k, 2) at world xy (k, 2)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return self._surface(xy, *self.route_coords(xy, s_hint))[1]

    def normal(self, xy: np.ndarray, s_hint: np.ndarray | None = None) -> np.ndarray:
        """Unit upward surface normal (k, 3), world frame, at xy (k, 2)."""
        return normal_from_gradient(self.gradient(xy, s_hint))

    def _friction_sl(self, s: np.ndarray, lat: np.ndarray) -> np.ndarray:
        # road_friction over arrays would round the patch blend differently: kept in numpy
        # with _surface (the general path) so the grids stay bit for bit what they were.
        mu = np.full_like(s, self.cfg.mu)
        for p in self.cfg.patches:
            w = smooth_box(s, p.s_start_m, p.s_end_m, PATCH_RAMP_M) * smooth_box(
                lat, p.lateral_min_m, p.lateral_max_m, PATCH_RAMP_M
            )
            mu += w * (p.mu - mu)
        return mu

    def friction(self, xy: np.ndarray, s_hint: np.ndarray | None = None) -> np.ndarray:
        """Tyre-road friction coefficient mu (k,) at world xy (k, 2)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        s, lat, _, _ = self.route_coords(xy, s_hint)
        return self._friction_sl(s, lat)

    # -- ray casts -------------------------------------------------------------------

    def _ray_cast_fast(
        self, o: np.ndarray, d: np.ndarray, max_length: float, s_hint: np.ndarray
    ) -> tuple[np.ndarray, ...] | None:
        """Per-step path of :meth:`ray_cast` (rays near the road, with hints): the
        compiled :func:`ray_cast_road`. None when a ray needs the general path."""
        route = self.route
        out = np.empty(len(o), RAY_DTYPE)
        if not ray_cast_road(
            o,
            d,
            max_length,
            s_hint,
            route.table,
            route.spacing_m,
            route.length_m,
            *self.kernel_tables,
            self.fast_ray_newton_steps,
            out,
        ):
            return None
        self.last_ray_s = out["s"].copy()
        return ray_outputs(out)

    def ray_cast(
        self,
        origins_w: np.ndarray,
        directions_w: np.ndarray,
        max_length: float | np.ndarray,
        s_hint: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact ray-surface intersections for k rays (wheel rays point roughly down).

        origins_w (k, 3), directions_w (k, 3) unit, max_length m (scalar or (k,)).
        ``s_hint`` (k,): route distances near the rays (the previous call's
        :attr:`last_ray_s`, which this call updates); then the cost is a few microseconds
        per ray. Returns ``hit`` (k,) bool, ``distance`` (k,) m along the ray (max_length
        where no hit), ``point_w`` (k, 3), ``normal_w`` (k, 3) unit up, ``mu`` (k,).

        Method: Newton on f(t) = o_z + t d_z - z(o_xy + t d_xy) from the origin, with the
        route coordinates linearised about the origin's projection (the horizontal
        travel along a near-vertical ray is centimetres, so the linearisation error is
        ~kappa * (1 cm)^2). The first step uses the surface at the origin's xy, the
        next ones the surface at the previous estimate; after the default three the
        residual is ~1e-7 m and the normal (taken at the second estimate) is good to
        ~1e-6 (``ray_newton_steps`` sets the count).
        """
        o = np.asarray(origins_w, dtype=float)
        d = np.asarray(directions_w, dtype=float)
        if s_hint is not None and np.ndim(max_length) == 0:
            fast = self._ray_cast_fast(
                np.ascontiguousarray(o),
                np.ascontiguousarray(d),
                float(max_length),
                np.asarray(s_hint, dtype=float),
            )
            if fast is not None:
                return fast
            self.ray_fallbacks += 1  # off the road with hills, or a hint far off
        oxy = o[:, :2]
        s0, l0, t, kap = self.route_coords(oxy, s_hint)
        self.last_ray_s = s0
        inv = 1.0 / np.maximum(1.0 - kap * l0, 0.1)
        tx, ty = t[:, 0], t[:, 1]
        dist = np.zeros(len(o))
        for _ in range(self.ray_newton_steps):
            pxy = oxy + dist[:, None] * d[:, :2]
            dxy = pxy - oxy
            s = s0 + (dxy[:, 0] * tx + dxy[:, 1] * ty) * inv
            lat = l0 + (-dxy[:, 0] * ty + dxy[:, 1] * tx)
            z, grad = self._surface(pxy, s, lat, t, kap)
            f = o[:, 2] + dist * d[:, 2] - z
            df = d[:, 2] - (grad * d[:, :2]).sum(axis=1)
            step = -f / np.minimum(df, -1e-3)  # rays point down: df < 0
            dist = dist + step
        max_length = np.broadcast_to(np.asarray(max_length, dtype=float), dist.shape)
        hit = (dist >= 0.0) & (dist <= max_length)
        point = o + dist[:, None] * d
        normal = normal_from_gradient(grad)
        mu = self._friction_sl(s, lat)
        dist = np.where(hit, dist, max_length)
        return hit, dist, point, normal, mu

    # -- drawing ---------------------------------------------------------------------

    def _sample_grid(
        self, center_xy: np.ndarray, size_m: float, resolution_m: float
    ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(n, xs, ys, xy (n*n, 2), s, lateral, z)`` on a square grid of n samples a side."""
        center_xy = np.asarray(center_xy, dtype=float)
        n = round(size_m / resolution_m) + 1
        half = 0.5 * (n - 1) * resolution_m
        xs = center_xy[0] - half + resolution_m * np.arange(n)
        ys = center_xy[1] - half + resolution_m * np.arange(n)
        X, Y = np.meshgrid(xs, ys)
        xy = np.column_stack((X.ravel(), Y.ravel()))
        s, lat, t, kap = self.route_coords(xy)
        z, _ = self._surface(xy, s, lat, t, kap)
        return n, xs, ys, xy, s, lat, z

    def mesh(
        self, center_xy: np.ndarray, size_m: float, resolution_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A triangle mesh of the terrain for drawing.

        Returns vertices (n*n, 3) float32 m world, faces (2 (n-1)^2, 3) uint32 and
        vertex colours (n*n, 4) uint8 RGBA: ground, road, and friction patches
        (ice light blue, wet dark, gravel brown, snow white).
        """
        n, _, _, xy, s, lat, z = self._sample_grid(center_xy, size_m, resolution_m)
        vertices = np.column_stack((xy, z)).astype(np.float32)
        i = np.arange(n - 1)
        a = (i[:, None] * n + i[None, :]).ravel()
        faces = np.concatenate(
            (np.column_stack((a, a + 1, a + n + 1)), np.column_stack((a, a + n + 1, a + n)))
        ).astype(np.uint32)
        rho, _ = smoothstep_down(np.abs(lat), ROAD_HALF_WIDTH_M, ROAD_HALF_WIDTH_M + 1.0)
        col = (1.0 - rho)[:, None] * np.array(SURFACE_RGBA["ground"], float) + rho[
            :, None
        ] * np.array(SURFACE_RGBA["road"], float)
        for p in self.cfg.patches:
            w = smooth_box(s, p.s_start_m, p.s_end_m, PATCH_RAMP_M) * smooth_box(
                lat, p.lateral_min_m, p.lateral_max_m, PATCH_RAMP_M
            )
            col += w[:, None] * (np.array(SURFACE_RGBA[p.surface], float) - col)
        return vertices, faces, np.clip(col, 0, 255).astype(np.uint8)
