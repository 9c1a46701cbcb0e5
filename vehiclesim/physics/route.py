"""The route as a smooth curve in the flat world w (x East, y North).

The scenario gives the route as segments of constant curvature (``turn_deg`` over
``length_m``, + turns left). The curvature steps between segments are blended by a
linear ramp of curvature over ``transition_m`` centred on each joint (a clothoid), so the
curvature is continuous and the steering never jumps. The ramp is symmetric about the
joint, so every segment still turns by exactly its ``turn_deg`` (the integral of
curvature is unchanged); the position after a blended joint differs from the unblended
polyline by O(transition^2 * dkappa), which is the price of continuity.

Heading of the curve is stored as the project's yaw psi (counter-clockwise from north,
see :mod:`align`): the direction of travel is ``t = (-sin psi, cos psi)`` in w, i.e.
the vehicle's forward axis y_m points there when its yaw equals ``yaw(s)``.

Beyond either end the route extends straight along the end tangent, so queries at
``s < 0`` or ``s > length_m`` are valid (the driver may overshoot).
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit
from vehiclesim.scenario import Route

_LOCAL_WINDOW_M = 6.0  # m: how far from the hint project() searches along the route
_NEWTON_STEPS = 3  # refinements on the analytic curve after the polyline search
_MAX_NEWTON = 8  # scalar path: iterations from the hint before falling back to a search


# -- compiled scalar kernels (compiled.jit: numba, or plain Python without it) -----
# The route table ``rows`` (n + 1, 7) holds per sample: s, x, y, tx, ty, yaw, kappa; ``h``
# is the sample spacing (m) and ``L`` the route length (m).


@jit
def route_frame(rows, h, L, s):  # type: ignore[no-untyped-def]
    """Route point, unit tangent and curvature at route distance s (m):
    ``(x, y, tx, ty, kappa)``, w frame (straight extensions beyond the ends).

    Heading and curvature come from the samples (curvature linear inside a cell, exact
    except in the few cells holding a curvature breakpoint); the position is the cubic
    Hermite interpolant with the sample tangents."""
    sc = 0.0 if s < 0.0 else min(s, L)
    n_seg = rows.shape[0] - 1
    i = int(sc / h)
    if i >= n_seg:
        i = n_seg - 1
    s0, x0, y0, tx0, ty0, yaw0, k0 = (
        rows[i, 0],
        rows[i, 1],
        rows[i, 2],
        rows[i, 3],
        rows[i, 4],
        rows[i, 5],
        rows[i, 6],
    )
    x1, y1, tx1, ty1, k1 = (
        rows[i + 1, 1],
        rows[i + 1, 2],
        rows[i + 1, 3],
        rows[i + 1, 4],
        rows[i + 1, 6],
    )
    v = sc - s0
    u = v / h
    dk = (k1 - k0) * u
    yaw = yaw0 + v * (k0 + 0.5 * dk)
    tx, ty = -math.sin(yaw), math.cos(yaw)
    u2 = u * u
    u3 = u2 * u
    h00 = 2 * u3 - 3 * u2 + 1
    h10 = (u3 - 2 * u2 + u) * h
    h01 = -2 * u3 + 3 * u2
    h11 = (u3 - u2) * h
    x = h00 * x0 + h10 * tx0 + h01 * x1 + h11 * tx1
    y = h00 * y0 + h10 * ty0 + h01 * y1 + h11 * ty1
    e = s - sc  # straight extension beyond an end (tangent constant there)
    if e != 0.0:
        return x + e * tx, y + e * ty, tx, ty, 0.0
    return x, y, tx, ty, k0 + dk


@jit
def route_project(rows, h, L, x, y, s_hint):  # type: ignore[no-untyped-def]
    """Foot point of (x, y) (m, w) on the route by Newton from ``s_hint`` (m):
    ``(ok, s, lateral, tx, ty, kappa)`` (lateral + left of travel; tangent and curvature
    at the foot point). ``ok`` is False when Newton does not converge or the point is
    near a centre of curvature (no unique foot point)."""
    s = s_hint
    for _ in range(_MAX_NEWTON):
        px, py, tx, ty, kappa = route_frame(rows, h, L, s)
        rx, ry = x - px, y - py
        lat = tx * ry - ty * rx
        # Newton on f(s) = (xy - p(s)) . t(s): f'(s) = -(1 - kappa * lateral).
        denom = 1.0 - kappa * lat
        if denom < 0.2:
            return False, s, lat, tx, ty, kappa
        ds = (rx * tx + ry * ty) / denom
        s += ds
        if -1e-6 < ds < 1e-6:
            # The lateral offset changes by O(ds^2 kappa) over this last step, and
            # the tangent by kappa ds (< 1e-7).
            return True, s, lat, tx, ty, kappa
    return False, s, 0.0, 0.0, 0.0, 0.0


@jit
def _count_le(rows, x):  # type: ignore[no-untyped-def]
    """Number of leading rows with rows[:, 0] <= x (column 0 sorted): bisect_right."""
    lo, hi = 0, rows.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if x < rows[mid, 0]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@jit
def _yaw_kappa_exact(knots, L, s):  # type: ignore[no-untyped-def]
    """Analytic heading and curvature at s (m) from the curvature breakpoints ``knots``
    (n, 4): s_k, kappa_k, dkappa/ds, yaw_k. Heading constant beyond the ends, curvature
    0 there (RoutePath.yaw and .curvature, over arrays: :func:`_yaw_kappa_many`)."""
    n = knots.shape[0]
    i = min(max(_count_le(knots, s) - 1, 0), n - 2)
    sc = min(max(s, 0.0), L)
    u = sc - knots[i, 0]
    yaw = knots[i, 3] + u * (knots[i, 1] + 0.5 * knots[i, 2] * u)
    kappa = 0.0 if (s < 0.0 or s > L) else knots[i, 1] + knots[i, 2] * u
    return yaw, kappa


@jit
def _yaw_kappa_many(knots, L, s, yaw, kappa):  # type: ignore[no-untyped-def]
    """:func:`_yaw_kappa_exact` of each s (k,) into yaw (k,) and kappa (k,)."""
    for j in range(s.shape[0]):
        yaw[j], kappa[j] = _yaw_kappa_exact(knots, L, s[j])


@jit
def _point_exact(rows, h, L, s):  # type: ignore[no-untyped-def]
    """Route position (x, y) at s (m): cubic Hermite on the samples with their exact
    tangents, straight beyond the ends (the maths of RoutePath.point)."""
    n = rows.shape[0]
    sc = min(max(s, 0.0), L)
    i = min(int(sc / h), n - 2)
    u = (sc - rows[i, 0]) / h
    u2 = u * u
    u3 = u2 * u
    h00 = 2 * u3 - 3 * u2 + 1
    h10 = u3 - 2 * u2 + u
    h01 = -2 * u3 + 3 * u2
    h11 = u3 - u2
    x = (
        h00 * rows[i, 1]
        + (h * h10) * rows[i, 3]
        + h01 * rows[i + 1, 1]
        + (h * h11) * rows[i + 1, 3]
    )
    y = (
        h00 * rows[i, 2]
        + (h * h10) * rows[i, 4]
        + h01 * rows[i + 1, 2]
        + (h * h11) * rows[i + 1, 4]
    )
    before = min(s, 0.0)
    after = max(s - L, 0.0)
    x = x + before * rows[0, 3] + after * rows[n - 1, 3]
    y = y + before * rows[0, 4] + after * rows[n - 1, 4]
    return x, y


@jit
def _points_exact(rows, h, L, s, out):  # type: ignore[no-untyped-def]
    """:func:`_point_exact` of each s (k,) into out (k, 2)."""
    for j in range(s.shape[0]):
        out[j, 0], out[j, 1] = _point_exact(rows, h, L, s[j])


@jit
def route_project_many(rows, knots, h, L, xy, s_start, window, out):  # type: ignore[no-untyped-def]
    """Foot points of many points: ``out`` (k, 2) gets (s, lateral) of each xy (k, 2).

    With ``window`` > 0 the nearest polyline segment within +/- window samples of
    s_start (k,) starts Newton, else s_start itself does; then _NEWTON_STEPS Newton
    steps on the exact curve (the maths of RoutePath.project_many)."""
    n_seg = rows.shape[0] - 1
    for j in range(xy.shape[0]):
        px, py = xy[j, 0], xy[j, 1]
        s = s_start[j]
        if window > 0:
            i_c = min(max(int(s / h), 0), n_seg - 1)
            best = np.inf
            for m in range(-window, window + 1):
                i = min(max(i_c + m, 0), n_seg - 1)
                ax, ay = rows[i, 1], rows[i, 2]
                dx, dy = rows[i + 1, 1] - ax, rows[i + 1, 2] - ay
                rx, ry = px - ax, py - ay
                t = min(max((rx * dx + ry * dy) / (dx * dx + dy * dy), 0.0), 1.0)
                ex, ey = rx - t * dx, ry - t * dy
                e2 = ex * ex + ey * ey
                if e2 < best:  # the first of equal distances, as argmin
                    best = e2
                    s = rows[i, 0] + t * h
        for it in range(_NEWTON_STEPS + 1):
            yaw, kappa = _yaw_kappa_exact(knots, L, s)
            tx, ty = -math.sin(yaw), math.cos(yaw)
            qx, qy = _point_exact(rows, h, L, s)
            rx, ry = px - qx, py - qy
            lat = tx * ry - ty * rx
            out[j, 1] = lat
            if it == _NEWTON_STEPS:
                break
            s = s + (rx * tx + ry * ty) / max(1.0 - kappa * lat, 0.2)
        out[j, 0] = s


def curvature_breakpoints(route: Route) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear curvature profile of a scenario route.

    Returns ``(s_k, kappa_k)``, shapes (n,), route distance in m and curvature in 1/m
    (+ left). Between breakpoints the curvature is linear; a zero transition gives two
    breakpoints at the same s (a step). The first breakpoint is at s = 0 and the last
    at the route length.
    """
    lengths = [seg.length_m for seg in route.segments]
    kappas = [math.radians(seg.turn_deg) / seg.length_m for seg in route.segments]
    joints = np.cumsum([0.0, *lengths])
    s_k = [0.0]
    kap = [kappas[0]]
    for j in range(len(lengths) - 1):
        if kappas[j] == kappas[j + 1]:
            continue
        # At most half of each neighbouring segment, so consecutive ramps never overlap.
        half = 0.5 * min(route.transition_m, lengths[j], lengths[j + 1])
        s_k += [joints[j + 1] - half, joints[j + 1] + half]
        kap += [kappas[j], kappas[j + 1]]
    s_k.append(joints[-1])
    kap.append(kappas[-1])
    return np.asarray(s_k, dtype=float), np.asarray(kap, dtype=float)


def direction_from_yaw(yaw: np.ndarray | float) -> np.ndarray:
    """Unit direction of travel in w, shape (..., 2), of yaw psi (rad, CCW from north)."""
    yaw = np.asarray(yaw, dtype=float)
    return np.stack((-np.sin(yaw), np.cos(yaw)), axis=-1)


class RoutePath:
    """A dense, exact-heading polyline of the route with analytic heading and curvature.

    Sample spacing ``spacing_m`` (default 0.5 m) makes the memory about 56 bytes per
    metre (10 km: 0.6 MB). Positions between samples use cubic Hermite interpolation
    with the exact tangents (error ~ h^4 kappa^3, far below a millimetre).
    """

    def __init__(self, s_k: np.ndarray, kappa_k: np.ndarray, yaw0: float, spacing_m: float):
        self._s_k = s_k
        # Slope of curvature per piece and the heading at each breakpoint (exact integral).
        ds = np.diff(s_k)
        dk = np.diff(kappa_k)
        with np.errstate(divide="ignore", invalid="ignore"):
            dkds = np.where(ds > 0, dk / np.where(ds > 0, ds, 1.0), 0.0)
        yaw_k = yaw0 + np.concatenate(([0.0], np.cumsum(0.5 * (kappa_k[:-1] + kappa_k[1:]) * ds)))
        # The curvature breakpoints (s_k, kappa_k, dkappa/ds, yaw_k) for the exact heading.
        self._knots = np.ascontiguousarray(
            np.column_stack((s_k, kappa_k, np.append(dkds, 0.0), yaw_k))
        )
        self.length_m = float(s_k[-1])
        n = max(math.ceil(self.length_m / spacing_m), 1)
        self.spacing_m = self.length_m / n
        self._s = np.linspace(0.0, self.length_m, n + 1)
        self._yaw, self._kappa = self._yaw_kappa(self._s)
        self._tan = direction_from_yaw(self._yaw)
        self._xy = self._integrate_positions()
        self._dir_end = self._tan[-1].copy()
        self._xy_end = self._xy[-1].copy()
        # The table of the compiled scalar kernels (route_frame, route_project).
        self.table = np.ascontiguousarray(
            np.column_stack((self._s, self._xy, self._tan, self._yaw, self._kappa))
        )

    @classmethod
    def from_scenario(cls, route: Route, heading_deg: float, spacing_m: float = 0.5) -> RoutePath:
        """The route starting at the origin (0, 0) with initial heading ``heading_deg``
        (clockwise from north, as in scenario files)."""
        s_k, kappa_k = curvature_breakpoints(route)
        return cls(s_k, kappa_k, yaw0=-math.radians(heading_deg), spacing_m=spacing_m)

    # -- analytic heading and curvature -------------------------------------------------

    def _yaw_kappa(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic heading and curvature (0 beyond the ends) at s, arrays of s's shape
        (:func:`_yaw_kappa_exact`)."""
        s = np.asarray(s, dtype=float)
        flat = np.ascontiguousarray(s.reshape(-1))
        yaw, kappa = np.empty(flat.shape[0]), np.empty(flat.shape[0])
        _yaw_kappa_many(self._knots, self.length_m, flat, yaw, kappa)
        return yaw.reshape(s.shape), kappa.reshape(s.shape)

    def _integrate_positions(self) -> np.ndarray:
        # Integrate on the uniform grid refined by the curvature breakpoints, so the
        # curvature is linear inside every step; the chord formula is then exact to
        # O(h^3 dkappa/ds) per step, and the heading at the samples is exact, so errors do
        # not accumulate.
        s_fine, inv = np.unique(np.concatenate((self._s, self._s_k)), return_inverse=True)
        yaw = self._yaw_kappa(s_fine)[0]
        dyaw = np.diff(yaw)
        chord = np.diff(s_fine) * np.sinc(dyaw / (2.0 * np.pi))  # sinc(x) = sin(pi x)/(pi x)
        mid = direction_from_yaw(self._yaw_kappa(0.5 * (s_fine[:-1] + s_fine[1:]))[0])
        xy_fine = np.zeros((len(s_fine), 2))
        xy_fine[1:] = np.cumsum(chord[:, None] * mid, axis=0)
        return xy_fine[inv[: len(self._s)]]

    def _point_scalar(self, s: float) -> tuple[float, float, float, float, float]:
        """Fast scalar ``(x, y, tx, ty, kappa)``: point, unit tangent, curvature
        (:func:`route_frame`)."""
        return route_frame(self.table, self.spacing_m, self.length_m, s)

    # -- public queries -----------------------------------------------------------------

    def curvature(self, s: np.ndarray | float) -> np.ndarray | float:
        """Curvature at route distance s (m), 1/m, + left; 0 beyond the ends."""
        k = self._yaw_kappa(s)[1]
        return float(k) if k.ndim == 0 else k

    def yaw(self, s: np.ndarray | float) -> np.ndarray | float:
        """Direction of travel as the project's yaw psi (rad, CCW from north), unwrapped."""
        y = self._yaw_kappa(s)[0]
        return float(y) if y.ndim == 0 else y

    def tangent(self, s: np.ndarray | float) -> np.ndarray:
        """Unit direction of travel in w, shape (2,) (or (k, 2) for an array of s)."""
        return direction_from_yaw(self._yaw_kappa(s)[0])

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Position on the route in w (x East, y North), m, shape (2,) or (k, 2)."""
        s_arr = np.asarray(s, dtype=float)
        flat = np.ascontiguousarray(s_arr.reshape(-1))
        p = np.empty((flat.shape[0], 2))
        _points_exact(self.table, self.spacing_m, self.length_m, flat, p)
        return p.reshape((*s_arr.shape, 2))

    def project(self, xy: np.ndarray, s_hint: float | None = None) -> tuple[float, float]:
        """Closest route point to ``xy`` (shape (2,), m, w): ``(s, lateral)``.

        ``s`` is the route distance (m; may be < 0 or > length_m on the straight
        extensions), ``lateral`` the signed offset from the route, + left of the direction
        of travel. With ``s_hint`` (a route distance within a few metres of the answer,
        e.g. the previous step's) a few Newton steps on the analytic curve are taken
        (~5 us); if they do not converge, or without a hint, the whole route is searched.
        """
        x, y = float(xy[0]), float(xy[1])
        if s_hint is not None:
            res = self.project_xy(x, y, float(s_hint))
            if res is not None:
                return res
        s_arr, lat = self.project_many(np.array([[x, y]]))
        return float(s_arr[0]), float(lat[0])

    def project_xy(self, x: float, y: float, s_hint: float) -> tuple[float, float] | None:
        """Scalar fast path of :meth:`project`; None when Newton from the hint fails."""
        res = self.project_frame_xy(x, y, s_hint)
        return None if res is None else (res[0], res[1])

    def project_frame_xy(
        self, x: float, y: float, s_hint: float
    ) -> tuple[float, float, float, float, float] | None:
        """Like :meth:`project_xy` and also the route's unit tangent and curvature there:
        ``(s, lateral, tx, ty, kappa)``; None when Newton from the hint fails
        (:func:`route_project`)."""
        ok, s, lat, tx, ty, kappa = route_project(
            self.table, self.spacing_m, self.length_m, x, y, s_hint
        )
        return (s, lat, tx, ty, kappa) if ok else None

    def project_many(
        self, xy: np.ndarray, s_hint: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`project`: ``xy`` (k, 2), ``s_hint`` (k,) or None -> (k,), (k,)."""
        xy = np.ascontiguousarray(xy, dtype=float)
        k = xy.shape[0]
        if s_hint is None:
            s0 = np.empty(k)
            for j in range(k):  # global: chunked nearest-segment search over the route
                s0[j] = self._global_nearest(xy[j])
            window = 0
        else:
            s0 = np.ascontiguousarray(s_hint, dtype=float)
            window = math.ceil(_LOCAL_WINDOW_M / self.spacing_m)
        out = np.empty((k, 2))
        route_project_many(
            self.table, self._knots, self.spacing_m, self.length_m, xy, s0, window, out
        )
        return out[:, 0], out[:, 1]

    def _global_nearest(self, p: np.ndarray) -> float:
        a = self._xy[:-1]
        d = self._xy[1:] - a
        r = p - a
        L2 = np.einsum("mi,mi->m", d, d)
        t = np.clip(np.einsum("mi,mi->m", r, d) / L2, 0.0, 1.0)
        e = r - t[:, None] * d
        dist2 = np.einsum("mi,mi->m", e, e)
        i = int(np.argmin(dist2))
        s = self._s[i] + t[i] * self.spacing_m
        # Points beyond the ends project onto the straight extensions.
        if i == 0 and t[i] == 0.0:
            s = float(np.dot(p - self._xy[0], self._tan[0]))
            s = min(s, 0.0)
        elif i == len(a) - 1 and t[i] == 1.0:
            s = self.length_m + max(float(np.dot(p - self._xy_end, self._dir_end)), 0.0)
        return float(s)

    @property
    def end_point(self) -> np.ndarray:
        """Last route point (2,), m, w."""
        return self._xy_end.copy()

    @property
    def samples_xy(self) -> np.ndarray:
        """The dense polyline (n, 2), m, w (read-only view for drawing)."""
        v = self._xy.view()
        v.flags.writeable = False
        return v
