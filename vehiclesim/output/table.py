"""``alignment.csv``: the filter's history at its update rate, one schema, one reader.

Units: angles arcmin, gyro drift deg/h, accelerometer bias micro-g, scale factor
dimensionless. ``err_*`` are the true residual SINS attitude errors E, N, U (empty
without truth); ``p_*`` the filter's attitude covariance block (arcmin^2), for NEES;
``*_true_*`` what the sensors really had (empty on a log without truth). Numbers to
:data:`TABLE_DIGITS` significant digits.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from align.aligner import AlignerEstimate
from align.units import ARCMIN, MPS2_TO_UG, RADPS_TO_DEGPH

FILE_NAME = "alignment.csv"
TABLE_DIGITS = 12
"""Significant digits of the table's numbers (relative rounding 5e-13)."""

ALIGNMENT_COLUMNS: tuple[str, ...] = (
    ("t", "err_e", "err_n", "err_u", "sigma_e", "sigma_n", "sigma_u")
    + tuple(f"alpha_{a}" for a in "xyz")
    + tuple(f"alpha_sigma_{a}" for a in "xyz")
    + tuple(f"alpha_true_{a}" for a in "xyz")
    + ("dk", "dk_sigma", "dk_true")
    + tuple(f"eps_{a}" for a in "xyz")
    + tuple(f"eps_sigma_{a}" for a in "xyz")
    + tuple(f"eps_true_{a}" for a in "xyz")
    + tuple(f"nabla_{a}" for a in "xyz")
    + tuple(f"nabla_sigma_{a}" for a in "xyz")
    + tuple(f"nabla_true_{a}" for a in "xyz")
    + ("rejected_total",)
    + ("p_ee", "p_nn", "p_uu", "p_en", "p_eu", "p_nu")
)


@dataclass(frozen=True)
class TrueSensorValues:
    """What the sensors really had, in the filter's units (rad, rad/s, m/s^2): installation
    angles ``alpha`` (3,), gyro drift ``eps`` (3,) and accelerometer bias ``nabla`` (3,)."""

    alpha: np.ndarray
    eps: np.ndarray
    nabla: np.ndarray


def alignment_row(
    est: AlignerEstimate,
    err: np.ndarray | None,
    true: TrueSensorValues | None,
    dk_true: float | None,
    P_phi: np.ndarray,
) -> list[float]:
    """One row in the units of :data:`ALIGNMENT_COLUMNS`; ``err`` (3,) rad or None,
    ``P_phi`` (3, 3) rad^2. The values in SI as floats, times each column's unit (the
    same products as numpy's: 11 us a row against 19 us through one array)."""
    no_truth = true is None
    P = P_phi.tolist()
    values = (
        [est.t]
        + (_NAN3 if err is None else err.tolist())
        + est.phi_sigma.tolist()
        + est.alpha.tolist()
        + est.alpha_sigma.tolist()
        + (_NAN3 if no_truth else true.alpha.tolist())
        + [est.dK, est.dK_sigma, math.nan if dk_true is None else dk_true]
        + est.eps.tolist()
        + est.eps_sigma.tolist()
        + (_NAN3 if no_truth else true.eps.tolist())
        + est.nabla.tolist()
        + est.nabla_sigma.tolist()
        + (_NAN3 if no_truth else true.nabla.tolist())
        + [float(sum(est.rejected.values()))]
        + [P[0][0], P[1][1], P[2][2], P[0][1], P[0][2], P[1][2]]  # p_ee p_nn p_uu p_en p_eu p_nu
    )
    return [v * u for v, u in zip(values, _UNITS, strict=True)]


_NAN3 = [math.nan] * 3
_UNITS: list[float] = (
    [1.0]
    + [1.0 / ARCMIN] * 15
    + [1.0] * 3
    + [RADPS_TO_DEGPH] * 9
    + [MPS2_TO_UG] * 9
    + [1.0]
    + [(1.0 / ARCMIN) ** 2] * 6
)  # per column of ALIGNMENT_COLUMNS: SI to the table's units
assert len(_UNITS) == len(ALIGNMENT_COLUMNS)


def read_alignment_table(path: str | Path) -> dict[str, np.ndarray]:
    """``alignment.csv`` -> column name -> (N,) float64 array; empty or ``nan`` cells are
    NaN. Raises ValueError naming the file if it has no header or no ``t`` column."""
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected a header line") from None
        if "t" not in header:
            raise ValueError(f"{path}: no 't' column (header: {', '.join(header)})")
        rows = [r for r in reader if r]
    data = np.full((len(rows), len(header)), np.nan)
    for i, r in enumerate(rows):
        for j, cell in enumerate(r[: len(header)]):
            cell = cell.strip()
            if cell:
                try:
                    data[i, j] = float(cell)
                except ValueError:
                    raise ValueError(
                        f"{path}, line {i + 2}, column {header[j]!r}: {cell!r} is not a number"
                    ) from None
    return {h: data[:, j] for j, h in enumerate(header)}
