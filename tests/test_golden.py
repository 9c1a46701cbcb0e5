"""The same scenario and seed give the same summary as the code that stored them.

``tests/data/golden_summaries.json`` is written by ``scripts/golden_summaries.py``; a
refactor must reproduce every number in it to 1e-9 relative. It is rewritten only by a
commit that changes behaviour on purpose and says so (the first version, stored before
the run pipeline was redesigned, held through that redesign; the second comes with the
messages of one instant handled as one instant; later ones with the velocity difference
linearised at the SINS speed, the installation scored against the physical angle, the
barometer bias as a state, and the along-track row's H with the turn of its direction).
The absolute floor, 1e-9 in the key's own unit (arcmin, ppm, deg/h, micro-g), is far
below any quantity the summary reports and only covers values that are zero to rounding
(an unobserved state's estimate).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = json.loads((ROOT / "tests" / "data" / "golden_summaries.json").read_text())
REL, ABS = 1e-9, 1e-9


def _script() -> Any:
    spec = importlib.util.spec_from_file_location(
        "golden", ROOT / "scripts" / "golden_summaries.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _differences(expected: Any, actual: Any, where: str) -> list[str]:
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            return [f"{where}: expected a mapping, got {actual!r}"]
        out = [f"{where}.{k}: missing" for k in expected if k not in actual]
        for k in expected:
            if k in actual:
                out += _differences(expected[k], actual[k], f"{where}.{k}")
        return out
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            return [f"{where}: expected {expected!r}, got {actual!r}"]
        return [
            d
            for i, (e, a) in enumerate(zip(expected, actual, strict=True))
            for d in _differences(e, a, f"{where}[{i}]")
        ]
    if isinstance(expected, float) and isinstance(actual, int | float):
        if abs(actual - expected) > REL * max(abs(expected), abs(actual)) + ABS:
            return [f"{where}: {actual!r} != stored {expected!r}"]
        return []
    return [] if expected == actual else [f"{where}: {actual!r} != stored {expected!r}"]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    return _script().run_all(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("case", sorted(GOLDEN))
def test_summary_unchanged(case: str, results: dict[str, dict[str, Any]]) -> None:
    diffs = _differences(GOLDEN[case], results[case], case)
    assert not diffs, "\n".join(diffs[:20])


def test_the_comparison_catches_a_change() -> None:
    case = GOLDEN["analytic_live"]
    changed = json.loads(json.dumps(case))
    changed["misalignment_error_arcmin"]["east"] *= 1.0 + 1e-7
    assert _differences(case, changed, "x")
    assert not _differences(case, json.loads(json.dumps(case)), "x")
