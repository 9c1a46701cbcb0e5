"""The paper's first claim as a regression test: radar aiding keeps the alignment inside
its own bounds where wheel slip ruins odometer aiding.

Short version (CI): the wheel-slip scenario cut to its first 100 s (rear wheels spin on
ice at 40 s, lock on ice at 80 s), one seed, radar and odometer aiding on the same drive.
Full version (slow): the slip suite's scenarios over several seeds; the numbers each
assertion is held to were recorded by the campaign in ``docs/results/slip-suite.md``.

The bounds are the filter's own: radar inside 3 sigma on every axis; the odometer's
attitude error refuted by its own covariance (NEES above :data:`NEES_REFUTED`, the 97.5 %
point of chi-square with 3 degrees of freedom). Over the slip suite's 20 seeds
(``docs/results/slip-suite.md``) the odometer's error leaves its 3 sigma on the heading
alone in only some drives of slip-lock (on the locked wheels' drives its north error
carries it), so the claim is on the whole attitude.
"""

from __future__ import annotations

import pytest

from align.kalman import chi2_quantile
from vehiclesim.analysis.trials import seed_trials
from vehiclesim.scenario import load_scenario, with_overrides

NEES_REFUTED = chi2_quantile(0.975, 3)  # 9.35: an attitude error its sigma does not cover
_AXES = ("east", "north", "up")


def _rows(name: str, duration_s: float | None, seed: int) -> dict[str, dict]:
    sc = load_scenario(name)
    if duration_s is not None:
        sc = with_overrides(sc, duration_s=duration_s)
    results = seed_trials(sc.model_dump_json(), ("full", "odometer"), seed)
    return {r.row["variant"]: r.row for r in results}


def _check_claim(rows: dict[str, dict]) -> None:
    radar, odometer = rows["full"], rows["odometer"]
    assert not radar["failure"] and not odometer["failure"], (radar["failure"], odometer["failure"])
    for axis in _AXES:
        err, sigma = radar[f"error_{axis}_arcmin"], radar[f"sigma_{axis}_arcmin"]
        assert abs(err) <= 3.0 * sigma, f"radar {axis}: {err:.2f}' outside 3 x {sigma:.2f}'"
    nees = odometer["nees"]
    assert nees > NEES_REFUTED, f"odometer NEES {nees:.2f}: its own sigma covers its error"


def test_radar_survives_wheel_slip_and_the_odometer_does_not() -> None:
    _check_claim(_rows("wheel-slip", 100.0, 4))


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.parametrize("seed", [101, 102, 103])
@pytest.mark.parametrize("scenario", ["slip-spin", "slip-lock", "slip-mixed"])
def test_the_slip_suite_keeps_the_claim(scenario: str, seed: int) -> None:
    """600 s drives, excluded from the default run: ``pytest -m campaign
    tests/test_slip_claims.py`` (about an hour on two cores); the whole suite over 20 seeds
    is ``vehiclesim campaign`` (see docs/results/slip-suite.md)."""
    _check_claim(_rows(scenario, None, seed))
