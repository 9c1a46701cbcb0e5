"""The paper's first claim as a regression test: radar aiding keeps the alignment inside
its own bounds where wheel slip ruins odometer aiding.

Short version (CI): the wheel-slip scenario cut to its first 100 s (rear wheels spin on
ice at 40 s, lock on ice at 80 s), one seed, radar and odometer aiding on the same drive.
Full version (slow): three of the slip suite's scenarios over three seeds; the numbers
were recorded by the campaigns in ``docs/results/slip-suite.md``.

The bounds are the filter's own: radar inside 3 sigma on every axis of every drive; the
odometer's attitude error refuted by its own covariance, its NEES above the 97.5 % point
of its chi-square: of chi-square(3) for the one drive of the short version
(:data:`NEES_REFUTED`), of the mean of three chi-square(3) over the full version's three
seeds (:data:`MEAN_NEES_REFUTED_3`). Per drive the full version held until the DR's turn
through its wrong velocity became noise on its attitude (d824f86): that took away the
false heading and level information a slipping wheel gave the odometer's filter (slip-spin
seed 102: north 1.83' -> 0.82' at a sigma of 0.32', NEES 34.3 -> 7.8), so a single drive
may now fall short of 9.35 while the odometer's mean over drives stays far out (slip-spin
and slip-lock at seeds 101-103: 15.4 and 12.7; over 20 seeds 14.3-286 in every scenario,
docs/results/slip-suite-20-seeds-2026-12-18.md).
"""

from __future__ import annotations

import pytest

from align.kalman import chi2_quantile
from vehiclesim.analysis.trials import seed_trials
from vehiclesim.scenario import load_scenario, with_overrides

NEES_REFUTED = chi2_quantile(0.975, 3)  # 9.35: an attitude error its sigma does not cover
MEAN_NEES_REFUTED_3 = chi2_quantile(0.975, 9) / 3.0  # 6.34: the same for a mean of three
_AXES = ("east", "north", "up")


def _rows(name: str, duration_s: float | None, seed: int) -> dict[str, dict]:
    sc = load_scenario(name)
    if duration_s is not None:
        sc = with_overrides(sc, duration_s=duration_s)
    results = seed_trials(sc.model_dump_json(), ("full", "odometer"), seed)
    return {r.row["variant"]: r.row for r in results}


def _check_radar_inside(rows: dict[str, dict]) -> None:
    """Both aidings ran without a failure, and the radar's error is inside 3 sigma."""
    radar, odometer = rows["full"], rows["odometer"]
    assert not radar["failure"] and not odometer["failure"], (radar["failure"], odometer["failure"])
    for axis in _AXES:
        err, sigma = radar[f"error_{axis}_arcmin"], radar[f"sigma_{axis}_arcmin"]
        assert abs(err) <= 3.0 * sigma, f"radar {axis}: {err:.2f}' outside 3 x {sigma:.2f}'"


def test_radar_survives_wheel_slip_and_the_odometer_does_not() -> None:
    rows = _rows("wheel-slip", 100.0, 4)
    _check_radar_inside(rows)
    nees = rows["odometer"]["nees"]
    assert nees > NEES_REFUTED, f"odometer NEES {nees:.2f}: its own sigma covers its error"


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.parametrize("scenario", ["slip-spin", "slip-lock", "slip-mixed"])
def test_the_slip_suite_keeps_the_claim(scenario: str) -> None:
    """600 s drives at seeds 101-103, excluded from the default run: ``pytest -m campaign
    tests/test_slip_claims.py`` (4.8 min on two cores, -n 2); the whole suite over 20 seeds
    is ``vehiclesim campaign`` (see docs/results/slip-suite.md)."""
    drives = [_rows(scenario, None, seed) for seed in (101, 102, 103)]
    for rows in drives:
        _check_radar_inside(rows)
    nees = [rows["odometer"]["nees"] for rows in drives]
    assert sum(nees) / 3.0 > MEAN_NEES_REFUTED_3, f"odometer NEES {nees}: its sigma covers it"
