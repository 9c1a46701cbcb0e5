"""A Doppler ground-speed radar's beams: what each one measures, how the unit turns that
into ground speed, and what surface its footprint lights.

Beams (m frame: x right, y forward, z up). A beam at depression ``theta`` below the
vehicle's x-y plane and azimuth ``a`` from the forward axis (+ left) points along

    u = (-cos(theta) sin(a), cos(theta) cos(a), -sin(theta))

The ground is still, so the Doppler shift of beam k gives the radar's own velocity at its
mounting point ``r`` along the beam, ``v_r,k = u_k . v_m`` with
``v_m = C_m_n^T v_n + omega_wm_m x r`` (``f_D = 2 v_r / lambda``; the wavelength is the
unit's business, its error is the scale factor).

Conversion, as the unit does it (it knows only its own mounting angles):

- single beam, level ground assumed: ``V = v_r / (cos(theta) cos(a))``. With
  ``v_m = (v_x, v_y, v_z)`` this is ``v_y - tan(a) v_x - tan(theta) v_z / cos(a)``: the
  vertical velocity of the mounting point in the vehicle frame (body bounce, ride pitch
  with the drive force, the chassis chord against the road at a change of grade) and,
  off the axis, the lateral velocity (side slip) become errors, ``tan 35 deg = 0.70`` of
  the vertical velocity.
- Janus, a forward and an aft beam at the same depression: ``V = (v_r,f - v_r,a) /
  (2 cos(theta))`` is ``v_y`` exactly: the vertical term cancels (the horizontal ground
  speed differs from v_y by ``V (1 - cos(pitch))``, second order in the pitch).

Footprint: where the beam meets level ground ``mount_height_m`` below the mounting point,
``mount_height_m / tan(theta)`` ahead along the beam's horizontal direction. The surface
there is the road's ("dry") or the last friction patch of the scenario holding the point
(route coordinates s, lateral; the physics' patches without their 0.5 m friction ramp).

Return quality: the mean signal-to-noise ratio of the surface (``surface_snr_db``; rough
surfaces scatter back, smooth ones reflect the beam away like a mirror: gravel > snow >
dry asphalt > wet > ice) plus fading, a Gauss-Markov process in dB correlated over
``fading_length_m`` of travel (a new patch of scatterers every footprint length; frozen at
rest). Below ``snr_threshold_db`` a beam has no usable return; a sample needs every beam.
The frequency estimate's noise scales as ``1 / sqrt(SNR)`` (Cramer-Rao for a tone in
white noise): ``noise_mps`` is the ground-speed noise of one beam at ``snr_reference_db``.
The relative SNR values are a model's, chosen to give the qualitative behaviour every
ground-speed radar manual describes (dropouts over ice and standing water, a noisier
reading over smooth asphalt than over gravel), not measured ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehiclesim.physics.route import RoutePath, route_project
from vehiclesim.scenario import Radar as RadarConfig
from vehiclesim.scenario import Scenario

SURFACE_CODES = ("dry", "ice", "snow", "wet", "gravel")  # code 0: the road outside patches


def beam_direction_m(depression_rad: float, azimuth_rad: float) -> np.ndarray:
    """Unit beam direction u (3,), m frame (see the module docstring)."""
    c = math.cos(depression_rad)
    return np.array(
        (-c * math.sin(azimuth_rad), c * math.cos(azimuth_rad), -math.sin(depression_rad))
    )


@dataclass(frozen=True)
class BeamGeometry:
    """The beams of a radar and the unit's conversion to ground speed.

    directions_m : (k, 3) unit beam directions, m frame
    weights      : (k,) ground speed = sum(weights * v_r)
    footprints_m : (k, 3) footprint offsets from the mounting point, m frame (level road)
    """

    directions_m: np.ndarray
    weights: np.ndarray
    footprints_m: np.ndarray

    @classmethod
    def from_config(cls, cfg: RadarConfig) -> BeamGeometry:
        th = math.radians(cfg.depression_deg)
        if cfg.geometry == "single":
            az = math.radians(cfg.azimuth_deg)
            dirs = [beam_direction_m(th, az)]
            weights = [1.0 / (math.cos(th) * math.cos(az))]
        elif cfg.geometry == "janus":
            dirs = [beam_direction_m(th, 0.0), beam_direction_m(th, math.pi)]
            weights = [0.5 / math.cos(th), -0.5 / math.cos(th)]
        else:
            raise ValueError(f"no beams for radar geometry {cfg.geometry!r}")
        d = np.array(dirs)
        reach = cfg.mount_height_m / math.tan(th)
        horiz = d[:, :2] / np.linalg.norm(d[:, :2], axis=1, keepdims=True)
        foot = np.column_stack((reach * horiz, np.full(len(d), -cfg.mount_height_m)))
        return cls(d, np.array(weights), foot)

    def radial_speeds(self, v_m: np.ndarray) -> np.ndarray:
        """(k,) speed of the mounting point along each beam, m/s, from its m-frame
        velocity v_m (3,)."""
        return self.directions_m @ v_m

    def ground_speed(self, v_r: np.ndarray) -> float:
        """The unit's ground speed from the beams' radial speeds (k,), m/s."""
        return float(self.weights @ v_r)


class SurfaceMap:
    """Surface code (index into :data:`SURFACE_CODES`) at a horizontal point of the
    flat world w, from the scenario's route and friction patches."""

    def __init__(self, scenario: Scenario) -> None:
        self.route = RoutePath.from_scenario(scenario.route, scenario.origin.heading_deg)
        self.patches = [
            (
                p.s_start_m,
                p.s_end_m,
                p.lateral_min_m,
                p.lateral_max_m,
                SURFACE_CODES.index(p.surface),
            )
            for p in scenario.terrain.patches
        ]
        self._s_hint = 0.0

    def code_at(self, x: float, y: float) -> int:
        """Surface code at (x, y), m, w."""
        if not self.patches:
            return 0
        r = self.route
        ok, s, lat, _, _, _ = route_project(r.table, r.spacing_m, r.length_m, x, y, self._s_hint)
        if not ok:
            s, lat = r.project(np.array((x, y)))
            s, lat = float(s), float(lat)
        self._s_hint = s
        code = 0
        for a, b, lo, hi, c in self.patches:
            if a <= s <= b and lo <= lat <= hi:
                code = c
        return code
