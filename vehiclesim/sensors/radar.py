"""Virtual Doppler ground-speed radar.

Measures the speed over ground along the vehicle's forward axis y_m at its mounting
point ``r`` (``sensors.radar.lever_arm_m``, m frame from the rear axle centre), from the
chassis motion, never from the wheels, so it is blind to wheel slip:

    V_true = e_y . (C_m_n^T v_n + omega_wm_m x r)
    V_meas = V_true (1 + dK(t)) + sigma_v n

``dK`` is a first-order Gauss-Markov process (steady-state sigma, correlation time tau),
discretised exactly: ``dK_k = exp(-dt/tau) dK_{k-1} + sigma sqrt(1 - exp(-2 dt/tau)) n``,
started from its stationary distribution.

That is ``sensors.radar.geometry = "axis"``. With ``"single"`` or ``"janus"`` the speed
comes from the beams of :mod:`vehiclesim.sensors.radar_geometry` instead,

    V_meas = (1 + dK) sum_k w_k (u_k . v_m) + sum_k w_k sigma_k n_k

with each beam's noise ``sigma_k`` from its return's SNR, and a sample whose beams do not
all have a return is sent with ``valid = False`` (speed 0, as units report a lost
signal). ``samples()`` keeps, per sample, the speed along y_m (what the filter models),
the measured speed, the validity and the surface code under the footprint.
"""

from __future__ import annotations

import math

import numpy as np

from align.messages import SpeedSample
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.scenario import Scenario
from vehiclesim.sensors.base import DecimatingSensor, GaussMarkovError, gauss_markov_step
from vehiclesim.sensors.radar_geometry import SURFACE_CODES, BeamGeometry, SurfaceMap
from vehiclesim.truth.truth_log import TruthColumns
from vehiclesim.truth.truth_row import TruthRow


def forward_speed_at(row: TruthRow, r_m: tuple[float, float, float]) -> float:
    """y_m component of the ground velocity at the point r_m (m frame), m/s."""
    C = row.C_m_n
    v = row.v_n
    w = row.omega_wm_m
    # e_y . C_m_n^T v_n is the dot product of C's second column with v
    v_fwd = C[0, 1] * v[0] + C[1, 1] * v[1] + C[2, 1] * v[2]
    return float(v_fwd + w[2] * r_m[0] - w[0] * r_m[2])


def forward_speeds(
    C_m_n: np.ndarray, v_n: np.ndarray, omega_wm_m: np.ndarray, r_m: tuple[float, float, float]
) -> np.ndarray:
    """:func:`forward_speed_at` of k rows at once ((k, 3, 3), (k, 3), (k, 3) -> (k,)),
    the same arithmetic element by element."""
    C, v, w = C_m_n, v_n, omega_wm_m
    v_fwd = C[:, 0, 1] * v[:, 0] + C[:, 1, 1] * v[:, 1] + C[:, 2, 1] * v[:, 2]
    return v_fwd + w[:, 2] * r_m[0] - w[:, 0] * r_m[2]


class VirtualRadar(DecimatingSensor[SpeedSample]):
    """Feed every physics step's TruthRow; get a radar SpeedSample at its rate (from
    step 0 on). ``dK_series()`` returns the true scale-factor error at each sample."""

    name = "radar"

    def __init__(
        self,
        cfg: RadarConfig,
        physics_rate_hz: int,
        rng: np.random.Generator,
        ideal: bool = False,
        scenario: Scenario | None = None,
    ) -> None:
        super().__init__(cfg.rate_hz, physics_rate_hz)
        self.r_m = tuple(float(x) for x in cfg.lever_arm_m)
        self.scale_factor = GaussMarkovError(
            0.0 if ideal else float(cfg.scale_factor_sigma), float(cfg.scale_factor_correlation_s)
        )
        self.noise_mps = 0.0 if ideal else float(cfg.noise_mps)
        self._rng = rng
        self.geometry = cfg.geometry
        self._beams: BeamModel | None = None
        if cfg.geometry != "axis":
            if scenario is None:
                raise ValueError(f"radar geometry {cfg.geometry!r} needs the scenario")
            self._beams = BeamModel(cfg, scenario, self.noise_mps, ideal, physics_rate_hz)

    @property
    def tracks_every_step(self) -> bool:
        """True for the beam geometries: their footprints follow every physics step, so
        the radar must be stepped, not sampled on its own rows (:meth:`sample_rows`)."""
        return self._beams is not None

    def step(self, row: TruthRow) -> SpeedSample | None:
        if self._beams is not None:
            self._beams.track(row)
        return super().step(row)

    def samples(self) -> dict[str, np.ndarray]:
        """Per emitted sample (beam geometries only): ``t``, ``true`` (speed along y_m
        at the mounting point, m/s), ``measured``, ``valid`` (bool), ``surface`` (code,
        :data:`SURFACE_CODES`, of the forward beam's footprint), ``snr_db``."""
        if self._beams is None:
            raise ValueError("samples() are kept for the beam geometries only")
        return {k: np.array(v) for k, v in self._beams.history.items()}

    def sample(self, row: TruthRow) -> SpeedSample:
        if self._beams is not None:
            return self._beams.sample(row, self.r_m, self.scale_factor, self._rng)
        return self._emit([row.t], [forward_speed_at(row, self.r_m)])[0]

    def sample_block(self, truth: TruthColumns, rows: range) -> list[SpeedSample]:
        if self._beams is not None:
            raise ValueError("a radar with beam geometry tracks every step: step it")
        v = forward_speeds(truth.C_m_n[rows], truth.v_n[rows], truth.omega_wm_m[rows], self.r_m)
        return self._emit(truth.scalars[rows, 0].tolist(), v.tolist())

    def _emit(self, t: list[float], v: list[float]) -> list[SpeedSample]:
        """The samples at times ``t`` (s) of the true speeds ``v`` (m/s), the scale
        factor and the noise drawn in order."""
        sf = self.scale_factor
        if sf.sigma == 0.0 and self.noise_mps == 0.0:
            return [
                SpeedSample(ti, vi * (1.0 + sf.hold(ti, 0.0)) + 0.0, "radar")
                for ti, vi in zip(t, v, strict=True)
            ]
        draws = self._rng.standard_normal((len(t), 2))
        dK = sf.steps(t, draws[:, 0].tolist())
        noise = (self.noise_mps * draws[:, 1]).tolist()
        return [
            SpeedSample(ti, vi * (1.0 + dk) + ni, "radar")
            for ti, vi, dk, ni in zip(t, v, dK, noise, strict=True)
        ]

    @property
    def dK(self) -> float:
        """The true scale-factor error of the latest sample (0 before the first)."""
        return self.scale_factor.value

    def dK_series(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, dK)`` arrays, one entry per emitted sample."""
        return self.scale_factor.series()


def velocity_at_m(row: TruthRow, r_m: tuple[float, float, float]) -> np.ndarray:
    """Ground velocity (3,) of the point r_m in the m frame, m/s."""
    w = row.omega_wm_m
    v = row.C_m_n.T @ row.v_n
    return v + np.array(
        (
            w[1] * r_m[2] - w[2] * r_m[1],
            w[2] * r_m[0] - w[0] * r_m[2],
            w[0] * r_m[1] - w[1] * r_m[0],
        )
    )


class BeamModel:
    """The beams, their footprints' surfaces and returns (see the module docstring).
    ``track`` every physics step (the horizontal position of the rear axle in w,
    integrated from v_n from the origin, trapezoidal like the truth's geodesy);
    ``sample`` at the radar's rate."""

    def __init__(
        self,
        cfg: RadarConfig,
        scenario: Scenario,
        noise_mps: float,
        ideal: bool,
        physics_rate_hz: int,
    ) -> None:
        self.beams = BeamGeometry.from_config(cfg)
        self.surfaces = SurfaceMap(scenario)
        self.snr_by_code = np.array([cfg.surface_snr_db[c] for c in SURFACE_CODES])
        self.snr_ref = cfg.snr_reference_db
        self.threshold = cfg.snr_threshold_db
        self.fading_sigma = 0.0 if ideal else cfg.fading_sigma_db
        self.fading_length = cfg.fading_length_m
        self.ideal = ideal
        # noise_mps: the ground-speed noise of one forward beam at the reference SNR, so
        # the radial noise is noise_mps cos(theta) (Janus: noise_mps / sqrt(2) overall)
        self.radial_noise = np.full(
            self.beams.weights.size, noise_mps * math.cos(math.radians(cfg.depression_deg))
        )
        self.xy = np.zeros(2)
        self._v_prev: np.ndarray | None = None
        self._dt = 1.0 / physics_rate_hz
        self.fading = np.zeros(len(self.beams.weights))
        self._t_fade: float | None = None
        self.history: dict[str, list] = {
            k: [] for k in ("t", "true", "measured", "valid", "surface", "snr_db")
        }

    def track(self, row: TruthRow) -> None:
        v = row.v_n[:2]
        if self._v_prev is not None:
            self.xy += 0.5 * self._dt * (self._v_prev + v)
        self._v_prev = np.array(v, dtype=float)

    def _footprint_codes(self, row: TruthRow, r_m: tuple[float, float, float]) -> list[int]:
        C = row.C_m_n
        codes = []
        for off in self.beams.footprints_m:
            p = C[:2, :] @ (np.asarray(r_m) + off)
            codes.append(self.surfaces.code_at(float(self.xy[0] + p[0]), float(self.xy[1] + p[1])))
        return codes

    def _fade(self, t: float, speed: float, rng: np.random.Generator) -> None:
        if self.fading_sigma == 0.0:
            return
        n = rng.standard_normal(self.fading.size)
        if self._t_fade is None:
            self.fading = self.fading_sigma * n
        else:
            dist = abs(speed) * (t - self._t_fade)
            tau = self.fading_length  # in metres of travel: dt -> distance
            for k in range(self.fading.size):
                self.fading[k] = gauss_markov_step(
                    float(self.fading[k]), dist, self.fading_sigma, tau, float(n[k])
                )
        self._t_fade = t

    def sample(
        self,
        row: TruthRow,
        r_m: tuple[float, float, float],
        scale_factor: GaussMarkovError,
        rng: np.random.Generator,
    ) -> SpeedSample:
        v_m = velocity_at_m(row, r_m)
        v_y = float(v_m[1])
        codes = self._footprint_codes(row, r_m)
        self._fade(row.t, v_y, rng)
        snr = self.snr_by_code[codes] + self.fading
        valid = bool(np.all(snr >= self.threshold)) or self.ideal
        if scale_factor.sigma == 0.0:
            dK = scale_factor.hold(row.t, 0.0)
        else:
            dK = scale_factor.step(row.t, float(rng.standard_normal()))
        w = self.beams.weights
        v_r = self.beams.radial_speeds(v_m)
        sigma = self.radial_noise * 10.0 ** ((self.snr_ref - snr) / 20.0)
        noise = rng.standard_normal(w.size) * sigma if np.any(sigma > 0.0) else np.zeros(w.size)
        speed = (1.0 + dK) * float(w @ v_r) + float(w @ noise) if valid else 0.0
        h = self.history
        h["t"].append(row.t)
        h["true"].append(v_y)
        h["measured"].append(speed)
        h["valid"].append(valid)
        h["surface"].append(codes[0])
        h["snr_db"].append(float(snr.min()))
        return SpeedSample(row.t, speed, "radar", valid)
