"""Per-state honesty: every estimated state against its truth and its own sigma.

For the installation angles, gyro drift, accelerometer bias and the speed sensor's scale
factor, :class:`StateConsistency` follows (estimate - truth) / sigma over the run and
reports, per state: the final error, sigma and their ratio, the fraction of updates
inside 3 sigma, the longest stretch outside it, and whether the run observed the state
at all. A state is "not estimated" when the filter never updates it (installation y:
rotation about the direction of motion) and "unobserved" when its sigma ended within
:data:`UNOBSERVED_SIGMA_RATIO` of its prior (a straight drive does not separate some
biases): a flat zero estimate then says nothing, and is marked as such. A state outside
3 sigma for longer than :data:`WARN_OUTSIDE_S` is a warning.

Installation x and z are scored against the physical quantity the states stand for when
the truth has the chassis motion: the angle between the rear axle's velocity and the
vehicle frame m that the filter's constraint model leaves to them. The body rides
pitched on its suspension, so the rear-axle velocity has a vertical component in m of
``beta_z V``; the constraint model removes the part that follows the drive force (the
squat, ``-squat_gain a_forward`` rad) and the filter, which constrains the rest to zero,
sees ``alpha_x - (beta_z + squat_gain a_forward)``; likewise ``alpha_z + beta_x`` less
the rear tyres' expected slip in turns (``expected_slip_gain omega_z V``).
Measured on trajectory 1 with ideal sensors: beta_z alone ranges from -0.3' to -1.2'
(level, grade, acceleration), the residual stays at -0.59' to -0.69' in every stretch,
and the estimate ends at 3.64' against 3.0' configured and 3.59' physical.
:class:`RideAngles` keeps the running median (a slide must not move it); both scores
are reported.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from align.aligner_config import AlignerConfig
from align.constraint import rear_slip_velocity
from align.units import ARCMIN, MPS2_TO_UG, RADPS_TO_DEGPH
from vehiclesim.output.table import TrueSensorValues

UNOBSERVED_SIGMA_RATIO = 0.95  # sigma still above 95 % of its prior at the end
WARN_OUTSIDE_S = 30.0  # s outside 3 sigma that make a warning

# state name -> (unit, scale from SI to it)
UNITS = {
    "installation": ("arcmin", 1.0 / ARCMIN),
    "gyro_drift": ("deg/h", RADPS_TO_DEGPH),
    "accel_bias": ("ug", MPS2_TO_UG),
    "scale_factor": ("ppm", 1e6),
    "baro_bias": ("m", 1.0),
}


@dataclass
class _Track:
    prior_sigma: float
    estimated: bool = True
    n: int = 0
    n_inside: int = 0
    outside_since: float | None = None
    longest_outside_s: float = 0.0
    longest_outside_from_s: float | None = None
    last: tuple[float, float, float] = (np.nan, np.nan, np.nan)  # t, error, sigma
    warned: bool = False

    def add(self, t: float, error: float, sigma: float) -> str | None:
        """One update; returns "outside" when the state just passed WARN_OUTSIDE_S out."""
        self.last = (t, error, sigma)
        if not (math.isfinite(error) and math.isfinite(sigma)):
            return None
        self.n += 1
        if abs(error) <= 3.0 * sigma:
            self.n_inside += 1
            self.outside_since = None
            return None
        if self.outside_since is None:
            self.outside_since = t
        length = t - self.outside_since
        if length > self.longest_outside_s:
            self.longest_outside_s, self.longest_outside_from_s = length, self.outside_since
        if length > WARN_OUTSIDE_S and not self.warned:
            self.warned = True
            return "outside"
        return None


_INSTALLATION = ("installation_x", "installation_y", "installation_z")
STATE_NAMES = (
    *(f"{group}_{ax}" for ax in "xyz" for group in ("installation", "gyro_drift", "accel_bias")),
    "scale_factor",
    "baro_bias",
)
"""The states scored, in the order of the report."""

RIDE_MIN_SPEED = 2.0  # m/s: below it the velocity's direction is not defined
GRAVITY = 9.80665  # m/s^2, for the specific force along y_m (the filter's squat input)


class RideAngles:
    """The rear axle's velocity direction in m, less the constraint model's known deviation: per
    update at speed ``beta_x = (v_x - slip) / v_y`` (the slip in turns,
    :func:`~align.constraint.rear_slip_velocity`) and ``beta_z = v_z / v_y + squat_gain f_y``
    (rad), f_y the specific force along y_m from the truth's acceleration; the installation
    they leave to alpha is their running median. The median, not the mean: a slide on ice
    turns the velocity degrees off the axis for seconds, which the filter's gate and slip
    noise leave out but a mean does not (trajectory 3, seed 104: mean beta_x -1.61', median
    +0.001'; on the turns of trajectory 2 the two agree to 0.01'). Feed every estimate's
    physics truth row (``C_m_n``, ``v_n`` and ``omega_z`` of the m origin, the rear axle)."""

    def __init__(
        self, squat_gain: float = 0.0, expected_slip_gain: float = 0.0, friction: float = 0.0
    ) -> None:
        self.squat_gain, self.expected_slip_gain = squat_gain, expected_slip_gain
        self.friction = friction
        # beta_x, beta_z in ascending order: the median at every estimate costs a look-up,
        # not a sort of the whole run (0.76 s over the 6,000 estimates of a 600 s run)
        self._sorted: tuple[list[float], list[float]] = ([], [])
        self._last: tuple[float, list[float]] | None = None  # t, v_n

    def add(self, t: float, C_m_n: np.ndarray, v_n: np.ndarray, omega_z: float = 0.0) -> None:
        # plain floats: numpy on 3-vectors cost 20 us here, 10 times a second (the sums in
        # the order of numpy's C_m_n.T @ v_n and C_m_n[:, 1] @ a_n: the same bits)
        v = np.asarray(v_n, dtype=float).tolist()
        last, self._last = self._last, (t, v)
        c = np.asarray(C_m_n, dtype=float).tolist()
        v_m = [c[0][i] * v[0] + c[1][i] * v[1] + c[2][i] * v[2] for i in range(3)]
        if last is None or t <= last[0] or v_m[1] < RIDE_MIN_SPEED:
            return
        dt, v_last = t - last[0], last[1]
        a = [(v[k] - v_last[k]) / dt for k in range(3)]
        f_y = c[0][1] * a[0] + c[1][1] * a[1] + c[2][1] * a[2] + GRAVITY * c[2][1]
        slip = rear_slip_velocity(omega_z, v_m[1], self.expected_slip_gain, self.friction)
        bisect.insort(self._sorted[0], (v_m[0] - slip) / v_m[1])
        bisect.insort(self._sorted[1], v_m[2] / v_m[1] + self.squat_gain * f_y)

    @property
    def n(self) -> int:
        """Ride angles so far (updates at speed after the first)."""
        return len(self._sorted[0])

    def installation(self, configured: np.ndarray) -> np.ndarray:
        """The installation the velocity sees (rad, x y z); the configured one until the
        car has moved."""
        return np.array(self.installation_of(np.asarray(configured, dtype=float).tolist()))

    def installation_of(self, configured: list[float]) -> list[float]:
        """:meth:`installation` on floats: ``configured`` (x, y, z) rad."""
        if self.n == 0:
            return configured
        beta_x, beta_z = (_median_of_sorted(b) for b in self._sorted)
        # the sums numpy's configured + [-beta_z, 0, beta_x] takes
        return [configured[0] + -beta_z, configured[1] + 0.0, configured[2] + beta_x]


def _median_of_sorted(values: list[float]) -> float:
    """The median of ascending ``values`` (not empty), to the bit as ``np.median``
    takes it (the mean of the middle two: their sum halved)."""
    n = len(values)
    mid = n // 2
    return values[mid] if n % 2 else (values[mid - 1] + values[mid]) / 2.0


@dataclass
class StateConsistency:
    """Feed :meth:`add` every estimate; :meth:`report` at the end (JSON-ready)."""

    true: TrueSensorValues
    scale_factor_name: str  # "radar" or "odometer": whose scale factor the state is
    estimate_alpha_y: bool = False
    squat_gain: float = 0.0  # the filter's constraint model, see RideAngles
    expected_slip_gain: float = 0.0
    road_friction: float = 0.0
    tracks: dict[str, _Track] = field(default_factory=dict)
    ride: RideAngles = field(init=False)
    configured_error: dict[str, float] = field(default_factory=dict)  # last, SI
    _alpha_true: list[float] | None = field(init=False, default=None)  # the last add's
    # the last estimate scored and its events: the summary and the recording share one
    # StateConsistency, and the second to see an estimate gets the first one's result
    _last: tuple[object, list[tuple[float, str, str]]] | None = field(init=False, default=None)
    _true_floats: tuple[list[float], ...] = field(init=False, default=())  # alpha, eps, nabla

    def __post_init__(self) -> None:
        self.ride = RideAngles(self.squat_gain, self.expected_slip_gain, self.road_friction)
        self._true_floats = tuple(
            np.asarray(v, dtype=float).tolist()
            for v in (self.true.alpha, self.true.eps, self.true.nabla)
        )

    @classmethod
    def for_filter(cls, true: TrueSensorValues, config: AlignerConfig) -> StateConsistency:
        """Scored against what this filter configuration's constraint model leaves to
        the states."""
        return cls(
            true,
            config.aiding,
            config.estimate_alpha_y,
            squat_gain=config.nhc_squat_gain,
            expected_slip_gain=config.nhc_expected_slip_gain,
            road_friction=config.nhc_road_friction,
        )

    def add(self, estimate: object) -> list[tuple[float, str, str]]:
        """Score one estimate; events (t, text, level) for states that just left 3 sigma
        for longer than WARN_OUTSIDE_S. The same estimate again is not scored twice: the
        events of its first call come back."""
        if self._last is not None and self._last[0] is estimate:
            return self._last[1]
        f = estimate.filter  # type: ignore[attr-defined]
        truth = estimate.truth  # type: ignore[attr-defined]
        dk_true = estimate.dk_true  # type: ignore[attr-defined]
        row = None if truth is None else truth.row
        if row is not None:
            self.ride.add(f.t, np.asarray(row.C_m_n), np.asarray(row.v_n), float(row.omega_wm_m[2]))
        # plain floats: numpy scalars cost 80 us an estimate here (the same differences)
        true_alpha, true_eps, true_nabla = self._true_floats
        alpha, eps, nabla = f.alpha.tolist(), f.eps.tolist(), f.nabla.tolist()
        alpha_true = self._alpha_true = self.ride.installation_of(true_alpha)
        sigmas = f.alpha_sigma.tolist(), f.eps_sigma.tolist(), f.nabla_sigma.tolist()
        errors: list[float] = []
        for i in range(3):
            self.configured_error[_INSTALLATION[i]] = alpha[i] - true_alpha[i]
            errors += (alpha[i] - alpha_true[i], eps[i] - true_eps[i], nabla[i] - true_nabla[i])
        errors.append(math.nan if dk_true is None else f.dK - dk_true)
        baro_true = None if truth is None else truth.baro_bias_true
        errors.append(math.nan if baro_true is None else f.baro_bias - baro_true)
        sigma = [sg[i] for i in range(3) for sg in sigmas] + [f.dK_sigma, f.baro_bias_sigma]
        events = []
        for name, error, sig in zip(STATE_NAMES, errors, sigma, strict=True):
            track = self.tracks.get(name)
            if track is None:
                track = self.tracks[name] = _Track(float(sig))
                track.estimated = name != "installation_y" or self.estimate_alpha_y
            if track.add(f.t, float(error), float(sig)) == "outside" and track.estimated:
                label = self._label(name)
                events.append(
                    (
                        f.t,
                        f"{label} outside its 3 sigma for {WARN_OUTSIDE_S:g} s "
                        f"(since t = {track.outside_since:.1f} s)",
                        "WARN",
                    )
                )
        self._last = (estimate, events)
        return events

    def installation_truth(self) -> np.ndarray:
        """The installation (rad, x y z) the last :meth:`add` scored against: the physical
        one where the truth has the chassis motion, else the configured one."""
        if self._alpha_true is None:
            return np.asarray(self.true.alpha, dtype=float)
        return np.array(self._alpha_true)

    def _label(self, name: str) -> str:
        if name == "scale_factor":
            return f"{self.scale_factor_name} scale factor"
        if name == "baro_bias":
            return "barometer bias"
        group, ax = name.rsplit("_", 1)
        return f"{group.replace('_', ' ')} {ax}"

    def report(self) -> dict[str, dict[str, object]]:
        out: dict[str, dict[str, object]] = {}
        for name, tr in self.tracks.items():
            group = name if name in UNITS else name.rsplit("_", 1)[0]  # per-axis states
            unit, scale = UNITS[group]
            _, error, sigma = tr.last
            if not tr.estimated:
                status = "not estimated"
            elif sigma >= UNOBSERVED_SIGMA_RATIO * tr.prior_sigma:
                status = "unobserved"
            else:
                status = "estimated"
            key = f"{self.scale_factor_name}_scale_factor" if name == "scale_factor" else name
            out[key] = {
                "status": status,
                "unit": unit,
                "error": None if not np.isfinite(error) else float(error * scale),
                "sigma": None if not np.isfinite(sigma) else float(sigma * scale),
                "error_over_sigma": (
                    None if not (np.isfinite(error) and sigma > 0) else float(error / sigma)
                ),
                "inside_3sigma_fraction": None if tr.n == 0 else tr.n_inside / tr.n,
                "longest_outside_3sigma_s": float(tr.longest_outside_s),
                "longest_outside_from_s": tr.longest_outside_from_s,
                "warning": bool(tr.estimated and tr.longest_outside_s > WARN_OUTSIDE_S),
            }
            if name in ("installation_x", "installation_z") and self.ride.n:
                out[key]["truth"] = (
                    "physical: configured + median ride angle less the squat and slip models"
                )
                out[key]["error_vs_configured"] = float(self.configured_error[name] * scale)
        return out
