"""Road roughness from ISO 8608: two wheel tracks with a continuous spectrum, streamed.

ISO 8608:2016 classifies road roughness by the displacement power spectral density of
the profile (one-sided, m^3 = m^2 per cycle/m) at the reference spatial frequency
``n0 = 0.1 cycle/m``, with the fitted slope ``w = 2``: ``G_d(n) = G_d(n0) (n / n0)^-2``.
The class means are A 16e-6, B 64e-6, C 256e-6, D 1024e-6 m^3 (each class spans a factor
of 4 around its mean; H is 16384e-6). Here the spectrum is continuous (Gaussian random
Fourier amplitudes on a 0.025 m grid, not a few lines) from ``1 / max_wavelength_m`` to
``1 / min_wavelength_m`` (default 0.01 to 10 cycle/m: wavelengths 100 m to 0.1 m).

Two tracks, left and right, ``track_m`` apart. Their coherence is that of a homogeneous
isotropic surface with the ISO slope w = 2 (Dodds and Robson, "The description of road
surface roughness", J. Sound Vib. 31(2), 1973; Kamash and Robson, J. Sound Vib. 57(1),
1978): ``gamma(n) = x K_1(x)`` with ``x = 2 pi n b`` and K_1 the modified Bessel
function of the second kind (1 at long wavelengths, 0.6 at 10 m, 0.006 at 1.5 m for a
1.55 m track). The right track is ``gamma X_L + sqrt(1 - gamma^2) X_2`` in the
frequency domain with X_2 independent of X_L, so both tracks keep the class's PSD.

Contact-patch filter: a tyre does not follow texture shorter than its contact length;
its first-order enveloping is the moving average over the patch length ``a`` (the
transfer function ``sin(pi n a) / (pi n a)``), applied to both tracks here, so the
stored profile is the effective road the tyre's ray meets.

Streaming and seams: the profile is a sum of grains of 4096 samples (102.4 m), one
every 51.2 m, each an independent random field (seeded by ``(entropy, grain index)``, so
the road at a distance never depends on when or in which order it was made) multiplied
by the power-complementary Vorbis window ``sin(pi/2 sin^2(pi (i + 1/2) / N))``: the
squares of two overlapping windows sum to 1, so the variance is the same everywhere,
and the window and all its derivatives vanish at the grain ends, so there is no seam in
height, slope or curvature. A bounded cache of grains and a window of samples the
compiled ray cast reads (:meth:`RoadProfile.window`) keep memory at a few MB whatever
the route length.

Lateral: ``z(s, l) = rho(l) (z_m(s) + f(l) z_d(s) / b)`` with ``z_m``, ``z_d`` the
mean and the difference (left minus right) of the tracks, ``f(l) = l`` within
``b / 2 + 0.5 m`` of the centre line and eased to a constant over the next metre (the
left track at ``l = +b/2``, the right at ``-b/2``), and rho the road weight of
:mod:`vehiclesim.physics.terrain` (1 on the road, 0 beyond the shoulders).
"""

from __future__ import annotations

import math

import numpy as np

from compiled import jit

ISO_8608_GD_N0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6}  # m^3 at n0
ISO_N0 = 0.1  # cycle/m, the standard's reference spatial frequency
SAMPLE_M = 0.025  # m, profile grid (Nyquist 20 cycle/m, twice the shortest wave)
GRAIN_N = 4096  # samples per grain (102.4 m)
HOP_N = GRAIN_N // 2
WINDOW_N = 8192  # samples in the kernel window (204.8 m)
WINDOW_BEHIND_M = 40.0  # m of window kept behind the rearmost ray
WINDOW_MARGIN_M = 30.0  # m: re-window when a ray comes this close to the window's front
LATERAL_LINEAR_M = 0.5  # m beyond a track where f(l) = l still holds
LATERAL_EASE_M = 1.0  # m over which f(l) eases to a constant
_CACHE_GRAINS = 12
_GRAIN_OFFSET = 1 << 31  # grain indices may be negative (behind the route start)
# Layout of the kernels' meta array (pmeta): s of sample 0, 1 / spacing, half track,
# linear half-width of f, ease width, number of samples.
META_N = 6


def bessel_k1(x: np.ndarray) -> np.ndarray:
    """Modified Bessel function of the second kind K_1(x), x > 0 (Abramowitz and Stegun
    9.8.3, 9.8.7, 9.8.8; relative error below 1e-7)."""
    x = np.asarray(x, dtype=float)
    out = np.empty_like(x)
    lo = x <= 2.0
    xl = x[lo]
    t = xl / 3.75
    t2 = t * t
    i1 = xl * (
        0.5
        + t2
        * (
            0.87890594
            + t2
            * (
                0.51498869
                + t2 * (0.15084934 + t2 * (0.02658733 + t2 * (0.00301532 + t2 * 0.00032411)))
            )
        )
    )
    y = xl * xl / 4.0
    out[lo] = (
        np.log(xl / 2.0) * i1
        + (
            1.0
            + y
            * (
                0.15443144
                + y
                * (
                    -0.67278579
                    + y * (-0.18156897 + y * (-0.01919402 + y * (-0.00110404 - y * 0.00004686)))
                )
            )
        )
        / xl
    )
    xh = x[~lo]
    u = 2.0 / xh
    out[~lo] = (
        np.exp(-xh)
        / np.sqrt(xh)
        * (
            1.25331414
            + u
            * (
                0.23498619
                + u
                * (
                    -0.03655620
                    + u * (0.01504268 + u * (-0.00780353 + u * (0.00325614 - u * 0.00068245)))
                )
            )
        )
    )
    return out


def isotropic_coherence(n: np.ndarray, track_m: float) -> np.ndarray:
    """Coherence (real, 0..1) of two parallel tracks ``track_m`` apart on an isotropic
    surface with a w = 2 profile spectrum, at spatial frequencies n (cycle/m): x K_1(x),
    x = 2 pi n b (1 at n = 0)."""
    n = np.asarray(n, dtype=float)
    x = 2.0 * math.pi * n * track_m
    out = np.ones_like(x)
    pos = x > 1e-12
    out[pos] = x[pos] * bessel_k1(x[pos])
    return np.clip(out, 0.0, 1.0)


def vorbis_window(n: int) -> np.ndarray:
    """Power-complementary window (n,): w[i]^2 + w[i + n/2]^2 = 1, smooth to zero at both
    ends."""
    i = np.arange(n)
    return np.sin(0.5 * math.pi * np.sin(math.pi * (i + 0.5) / n) ** 2)


class RoadProfile:
    """The two-track ISO 8608 profile of a road (see the module docstring).

    road_class "A".."D"; entropy an int (from the terrain's seeded generator); track_m m,
    the wheel track; min_wavelength_m, max_wavelength_m m, the band; patch_m m, the
    contact-patch length of the enveloping filter (0: none).
    """

    def __init__(
        self,
        road_class: str,
        entropy: int,
        track_m: float,
        min_wavelength_m: float = 0.1,
        max_wavelength_m: float = 100.0,
        patch_m: float = 0.18,
    ) -> None:
        if road_class not in ISO_8608_GD_N0:
            raise ValueError(f"road class {road_class!r}: choose one of A, B, C, D")
        self.road_class = road_class
        self.gd_n0 = ISO_8608_GD_N0[road_class]
        self.entropy = int(entropy)
        self.track_m = float(track_m)
        self.min_wavelength_m = float(min_wavelength_m)
        self.max_wavelength_m = float(max_wavelength_m)
        self.patch_m = float(patch_m)
        n = np.fft.rfftfreq(GRAIN_N, SAMPLE_M)  # cycle/m
        dn = n[1] - n[0]
        # Band edges rounded to the nearest line (the lowest line is 1 / 102.4 m).
        band = (n >= 1.0 / max_wavelength_m - 0.5 * dn) & (n <= 1.0 / min_wavelength_m + 0.5 * dn)
        band[0] = False
        g = np.zeros_like(n)
        g[band] = self.gd_n0 * (n[band] / ISO_N0) ** -2.0
        # One-sided PSD -> rfft amplitudes: each line a cos and a sin of variance G dn.
        amp = 0.5 * GRAIN_N * np.sqrt(g * dn)
        if patch_m > 0.0:
            amp *= np.sinc(n * patch_m)  # numpy's sinc(x) = sin(pi x) / (pi x)
        coh = isotropic_coherence(n, self.track_m)
        self._amp = amp
        self._coh = coh
        self._coh_c = np.sqrt(1.0 - coh * coh)
        self._win = vorbis_window(GRAIN_N)
        self._cache: dict[int, np.ndarray] = {}
        self.grains_made = 0
        self.meta = np.zeros(META_N)
        self.samples = np.zeros((0, 2))
        self.window_lo_m = math.inf
        self.window_hi_m = -math.inf

    # -- generation ----------------------------------------------------------------------

    def grain(self, k: int) -> np.ndarray:
        """Grain k (GRAIN_N, 2) m, windowed, left and right track; it starts at sample
        ``k * HOP_N`` (s = k * HOP_N * SAMPLE_M)."""
        g = self._cache.get(k)
        if g is not None:
            return g
        rng = np.random.default_rng([self.entropy, k + _GRAIN_OFFSET])
        nf = self._amp.size
        x1 = self._amp * (rng.standard_normal(nf) - 1j * rng.standard_normal(nf))
        x2 = self._amp * (rng.standard_normal(nf) - 1j * rng.standard_normal(nf))
        left = np.fft.irfft(x1, GRAIN_N)
        right = np.fft.irfft(self._coh * x1 + self._coh_c * x2, GRAIN_N)
        g = np.column_stack((left, right)) * self._win[:, None]
        g.flags.writeable = False
        if len(self._cache) >= _CACHE_GRAINS:
            self._cache.pop(next(iter(self._cache)))  # oldest first (insertion order)
        self._cache[k] = g
        self.grains_made += 1
        return g

    def track_samples(self, i0: int, count: int) -> np.ndarray:
        """Samples i0 .. i0 + count - 1 (count, 2) m of both tracks (sample i at
        s = i * SAMPLE_M)."""
        out = np.zeros((count, 2))
        k_first = (i0 - GRAIN_N) // HOP_N + 1
        k_last = (i0 + count - 1) // HOP_N
        for k in range(k_first, k_last + 1):
            a = k * HOP_N
            lo, hi = max(a, i0), min(a + GRAIN_N, i0 + count)
            if hi > lo:
                out[lo - i0 : hi - i0] += self.grain(k)[lo - a : hi - a]
        return out

    # -- the compiled kernels' window -----------------------------------------------------

    def window(self, s_lo: float, s_hi: float) -> bool:
        """Make the kernel window cover [s_lo, s_hi] (m) with margins; True when it was
        rebuilt (then read :attr:`meta` and :attr:`samples` again)."""
        if s_lo >= self.window_lo_m and s_hi <= self.window_hi_m:
            return False
        i0 = math.floor((s_lo - WINDOW_BEHIND_M) / SAMPLE_M)
        self.samples = np.ascontiguousarray(self.track_samples(i0, WINDOW_N))
        s0 = i0 * SAMPLE_M
        self.meta = np.array(
            (
                s0,
                1.0 / SAMPLE_M,
                0.5 * self.track_m,
                0.5 * self.track_m + LATERAL_LINEAR_M,
                LATERAL_EASE_M,
                float(WINDOW_N),
            )
        )
        # Rays may use samples up to 2 beyond their cell: keep clear of the ends.
        self.window_lo_m = s0 + 2.0 * SAMPLE_M
        self.window_hi_m = s0 + (WINDOW_N - 3) * SAMPLE_M - WINDOW_MARGIN_M
        return True

    # -- numpy evaluation (the general ray cast, meshes, tests) ---------------------------

    def eval(self, s: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Profile height (k,) m and its derivatives d/ds, d/dl (k,) at route coordinates
        (s, l) (k,), without the road weight rho. The maths of :func:`profile_height`."""
        s = np.asarray(s, dtype=float)
        lat = np.asarray(lat, dtype=float)
        z = np.zeros_like(s)
        zs = np.zeros_like(s)
        zl = np.zeros_like(s)
        if s.size == 0:
            return z, zs, zl
        pos = s / SAMPLE_M
        i1 = np.floor(pos).astype(np.int64)
        u = pos - i1
        lo = int(i1.min()) - 1
        tab = self.track_samples(lo, int(i1.max()) + 3 - lo)
        j = i1 - lo
        p0, p1, p2, p3 = tab[j - 1], tab[j], tab[j + 1], tab[j + 2]
        c1 = 0.5 * (p2 - p0)
        c2 = p0 - 2.5 * p1 + 2.0 * p2 - 0.5 * p3
        c3 = 0.5 * (p3 - p0) + 1.5 * (p1 - p2)
        uu = u[:, None]
        val = p1 + uu * (c1 + uu * (c2 + uu * c3))
        der = (c1 + uu * (2.0 * c2 + 3.0 * uu * c3)) / SAMPLE_M
        f, df = lateral_shape(lat, 0.5 * self.track_m + LATERAL_LINEAR_M, LATERAL_EASE_M)
        zm = 0.5 * (val[:, 0] + val[:, 1])
        zd = val[:, 0] - val[:, 1]
        b = self.track_m
        z = zm + f * zd / b
        zs = 0.5 * (der[:, 0] + der[:, 1]) + f * (der[:, 0] - der[:, 1]) / b
        zl = df * zd / b
        return z, zs, zl


def lateral_shape(lat: np.ndarray, c: float, ease: float) -> tuple[np.ndarray, np.ndarray]:
    """f(l) and f'(l): l for |l| <= c, eased (C1) to a constant over ``ease`` beyond."""
    a = np.abs(lat)
    e = np.clip(a - c, 0.0, ease)
    f = np.sign(lat) * (np.minimum(a, c) + e - e * e / (2.0 * ease))
    return f, 1.0 - e / ease


@jit
def profile_height(meta, tab, s, lat):  # type: ignore[no-untyped-def]
    """Profile ``(ok, z, dz/ds, dz/dl)`` (m, 1, 1) at route coordinates (s, l), without the
    road weight, from the window ``tab`` (n, 2) and ``meta`` (META_N,) of
    :meth:`RoadProfile.window`: Catmull-Rom in s on each track, f(l) across. ok False
    when s is outside the window (the caller takes the general path)."""
    pos = (s - meta[0]) * meta[1]
    i1 = int(math.floor(pos))
    if i1 < 1 or i1 + 2 >= tab.shape[0]:
        return False, 0.0, 0.0, 0.0
    u = pos - i1
    inv = meta[1]
    zl_ = 0.0
    zr_ = 0.0
    dl_ = 0.0
    dr_ = 0.0
    for c in range(2):
        p0, p1, p2, p3 = tab[i1 - 1, c], tab[i1, c], tab[i1 + 1, c], tab[i1 + 2, c]
        c1 = 0.5 * (p2 - p0)
        c2 = p0 - 2.5 * p1 + 2.0 * p2 - 0.5 * p3
        c3 = 0.5 * (p3 - p0) + 1.5 * (p1 - p2)
        v = p1 + u * (c1 + u * (c2 + u * c3))
        d = (c1 + u * (2.0 * c2 + 3.0 * u * c3)) * inv
        if c == 0:
            zl_, dl_ = v, d
        else:
            zr_, dr_ = v, d
    b = 2.0 * meta[2]
    cl, ease = meta[3], meta[4]
    al = -lat if lat < 0.0 else lat
    sign = -1.0 if lat < 0.0 else 1.0
    e = min(max(al - cl, 0.0), ease)
    f = sign * (min(al, cl) + e - e * e / (2.0 * ease))
    df = 1.0 - e / ease
    zd = zl_ - zr_
    z = 0.5 * (zl_ + zr_) + f * zd / b
    zs = 0.5 * (dl_ + dr_) + f * (dl_ - dr_) / b
    return True, z, zs, df * zd / b
