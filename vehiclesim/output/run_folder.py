"""A finished run folder as the report reads it: ``alignment.csv``'s columns (see
:mod:`vehiclesim.output.report` for their names and units), ``summary.json``, the labels
that tell overlaid runs apart, and the verdict on each estimated state.

Which estimates to trust (:func:`state_status`): from the ``states`` section of
``summary.json`` (or, without it, from the sigma: a state whose sigma ended within 5 % of
its prior is unobserved), whether the state was not estimated, unobserved, inside or
outside its 3 sigma.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vehiclesim.output.summary import RunSummary
from vehiclesim.output.table import FILE_NAME as TABLE_FILE
from vehiclesim.output.table import read_alignment_table

SUMMARY_JSON = "summary.json"

XYZ = ("x", "y", "z")


@dataclass
class Run:
    """One run folder: its columns (name -> (N,) float array, NaN where empty), summary."""

    folder: Path
    columns: dict[str, np.ndarray]
    summary: RunSummary
    label: str = ""

    def col(self, name: str) -> np.ndarray:
        """Column ``name``; all NaN if the run has no such column."""
        c = self.columns.get(name)
        return c if c is not None else np.full(len(self.columns["t"]), np.nan)

    def has(self, name: str) -> bool:
        c = self.columns.get(name)
        return c is not None and bool(np.isfinite(c).any())


def load_run(folder: Path) -> Run:
    folder = Path(folder)
    csv_path = folder / TABLE_FILE
    if not csv_path.exists():
        raise FileNotFoundError(f"{folder}: no {TABLE_FILE} (is this a run folder?)")
    summary_path = folder / SUMMARY_JSON
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return Run(folder, read_alignment_table(csv_path), summary)


def _describe(key: str, value: Any) -> str:
    names = {
        "nhc": "constraint",
        "attitude_difference": "attitude difference",
        "velocity_difference": "velocity difference",
        "baro": "baro",
        "ideal_sensors": "ideal sensors",
    }
    if key.startswith("flags."):
        flag = key.removeprefix("flags.").removeprefix("use_")
        name = names.get(flag, flag.replace("_", " "))
        return f"{'with' if value else 'without'} {name}"
    if key == "aiding":
        return f"{value} aiding"
    if key == "seed":
        return f"seed {value}"
    return str(value)


def run_labels(runs: list[Run]) -> list[str]:
    """Labels that tell overlaid runs apart, from the summary fields that differ."""
    if len(runs) == 1:
        s = runs[0].summary
        return [str(s.get("scenario") or runs[0].folder.name)]
    keyed: list[dict[str, Any]] = []
    for r in runs:
        k: dict[str, Any] = {
            "scenario": r.summary.get("scenario"),
            "aiding": r.summary.get("aiding"),
            "seed": r.summary.get("seed"),
        }
        for f, v in (r.summary.get("flags") or {}).items():
            k[f"flags.{f}"] = v
        keyed.append(k)
    keys = sorted({k for d in keyed for k in d})
    differing = [k for k in keys if len({repr(d.get(k)) for d in keyed}) > 1]
    labels = [", ".join(_describe(k, d.get(k)) for k in differing) for d in keyed]
    if not all(labels) or len(set(labels)) < len(labels):
        labels = [
            f"{lab} ({r.folder.name})" if lab else r.folder.name
            for lab, r in zip(labels, runs, strict=False)
        ]
    return labels


def scenario_title(runs: list[Run]) -> str:
    names = sorted({str(r.summary.get("scenario") or r.folder.name) for r in runs})
    return ", ".join(names)


def state_key(col: str, aiding: str | None) -> str:
    """The key in ``summary.json``'s ``states`` of the ``alignment.csv`` column ``col``."""
    if col == "dk":
        return f"{aiding or 'radar'}_scale_factor"
    base, axis = col.rsplit("_", 1)
    return {"alpha": "installation", "eps": "gyro_drift", "nabla": "accel_bias"}[base] + f"_{axis}"


def state_status(run: Run, col: str) -> dict[str, Any]:
    """The verdict on the state in column ``col`` (alpha_x, dk, ...): ``status``
    (estimated / unobserved / not estimated), ``outside`` (bool: more than 3 sigma from
    the truth at the end or for over 30 s), ``text`` (a few words for a title). From the
    summary's ``states``; without it, from the sigma's fall below 95 % of its first value."""
    st = (run.summary.get("states") or {}).get(state_key(col, run.summary.get("aiding")))
    if st is None:
        sig = run.col(sigma_truth_names(col)[0])
        sig = sig[np.isfinite(sig)]
        observed = sig.size > 1 and sig[-1] < 0.95 * sig[0]
        st = {"status": "estimated" if observed else "unobserved"}
    status = st.get("status", "estimated")
    ratio = st.get("error_over_sigma")
    # installation x and z are scored against the configured angle plus the body's median
    # ride angle (what the constraint sees); the figures draw the configured one
    configured, sigma = st.get("error_vs_configured"), st.get("sigma")
    against = (
        f" with the ride angle, {configured / sigma:+.1f} as drawn"
        if configured is not None and sigma
        else ""
    )
    outside = status == "estimated" and bool(
        st.get("warning") or (ratio is not None and abs(ratio) > 3.0)
    )
    if status == "not estimated":
        text = "NOT ESTIMATED (the filter never updates it)"
    elif status == "unobserved":
        text = "UNOBSERVED (sigma still near its prior: the estimate says nothing)"
    elif outside:
        text = (
            f"OUTSIDE 3σ (error / σ = {ratio:+.1f} at the end{against})"
            if ratio is not None
            else ("OUTSIDE 3σ")
        )
        if st.get("warning"):
            text += f", out for {st.get('longest_outside_3sigma_s', 0):.0f} s"
    elif ratio is not None:
        frac = st.get("inside_3sigma_fraction")
        text = f"inside 3σ (error / σ = {ratio:+.1f}{against}"
        text += f", {100 * frac:.0f} % of updates inside)" if frac is not None else ")"
    else:
        text = "estimated (no truth to score it)"
    return {"status": status, "outside": outside, "text": text}


def truth_label(run: Run, col: str) -> str:
    """The legend's name of the truth drawn: the configured angle where the verdict
    scores the configured angle plus the ride angle."""
    st = (run.summary.get("states") or {}).get(state_key(col, run.summary.get("aiding")))
    return "truth as configured (no ride angle)" if st and "error_vs_configured" in st else "truth"


def sigma_truth_names(col: str) -> tuple[str, str]:
    if col == "dk":
        return "dk_sigma", "dk_true"
    base, axis = col.rsplit("_", 1)
    return f"{base}_sigma_{axis}", f"{base}_true_{axis}"


def sensor_name(runs: list[Run]) -> str:
    names = {r.summary.get("aiding") for r in runs}
    return str(names.pop()) if len(names) == 1 and None not in names else "aiding sensor"


def state_rows(runs: list[Run]) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    sensor = sensor_name(runs)
    inst = [(f"alpha_{a}", f"installation {a} [arcmin]") for a in XYZ]
    sens = [("dk", f"{sensor} scale factor [ppm]")]
    sens += [(f"eps_{a}", f"gyro drift {a} [deg/h]") for a in XYZ]
    sens += [(f"nabla_{a}", f"accel bias {a} [µg]") for a in XYZ]
    return inst, sens
