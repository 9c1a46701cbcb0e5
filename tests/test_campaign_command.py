"""``vehiclesim campaign``: trials as pure functions, the same rows locally and on a Dask
cluster, a table that survives interruption and resumes, figures a person can open."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest

from vehiclesim.analysis import dask_preload
from vehiclesim.analysis.campaign_command import kept_drive, run_campaign_command
from vehiclesim.analysis.trials import VARIANTS, filter_only, time_within, variant_overrides
from vehiclesim.cli import main
from vehiclesim.scenario import load_scenario, with_overrides

DURATION_S = 3.0
_NOT_COMPARED = {"wall_time_s", "commit"}  # the tree may move on between the runs


def _scenario():
    return with_overrides(load_scenario("smoke"), duration_s=DURATION_S)


def _rows(folder: Path) -> list[dict]:
    rows = pq.read_table(folder / "trials.parquet").to_pylist()
    return [{k: v for k, v in r.items() if k not in _NOT_COMPARED} for r in rows]


def _same(a: list[dict], b: list[dict], rel: float = 0.0) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            if isinstance(x[k], float) and np.isnan(x[k]):
                assert np.isnan(y[k]), k
            elif isinstance(x[k], float) and rel:
                assert x[k] == pytest.approx(y[k], rel=rel, abs=1e-12), (k, x[k], y[k])
            else:
                assert x[k] == y[k], (k, x[k], y[k])


def test_filter_only_variants_and_convergence_time() -> None:
    assert filter_only({"alignment.use_nhc": False, "alignment.gating": False})
    assert filter_only({"alignment.aiding": "odometer"})  # both speeds are in every drive
    assert not filter_only({"sensors.radar.noise_mps": 0.1})  # another sensor: a drive
    t = np.arange(5.0)
    assert time_within(t, np.array([3.0, 2.0, 0.5, 0.2, 0.1]), 1.0) == 2.0
    assert time_within(t, np.array([[0.1, 3.0], [0.1, 0.2]] + [[0.1, 0.1]] * 3), 1.0) == 1.0
    assert np.isnan(time_within(t, np.array([0.0, 0.0, 0.0, 0.0, 2.0]), 1.0))


def test_variants_joined_with_plus_combine_their_settings() -> None:
    both = variant_overrides("nervous-driver+odometer")
    assert both == {**VARIANTS["nervous-driver"], **VARIANTS["odometer"]}
    assert not filter_only(both)  # the driver changes the drive
    assert filter_only(variant_overrides("odometer+linear-tyre"))
    # settings that agree are fine, settings that contradict are refused by key
    assert variant_overrides("odometer+odometer-no-gating") == VARIANTS["odometer-no-gating"]
    with pytest.raises(ValueError, match="sensors.radar.geometry"):
        variant_overrides("single-beam+janus")
    with pytest.raises(ValueError, match="'nope' in 'full\\+nope'"):
        variant_overrides("full+nope")


@pytest.mark.slow
def test_local_and_dask_cluster_give_identical_rows_and_a_run_resumes(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    sc = _scenario()
    variants = ("full", "no-nhc", "odometer")
    local = tmp_path / "local"
    stats = run_campaign_command([sc], [0, 1], variants, local, workers=1, progress=None)
    rows = _rows(local)
    assert [(r["variant"], r["seed"]) for r in rows] == sorted(
        (v, s) for v in variants for s in (0, 1)
    )
    # the seed is a different drive; the filter-only variant sees the same samples
    by = {(r["variant"], r["seed"]): r for r in rows}
    assert by[("full", 0)]["error_east_arcmin"] != by[("full", 1)]["error_east_arcmin"]
    assert by[("odometer", 0)]["odometer_scale_factor_status"] != ""
    assert stats["smoke"]["full"]["trials"] == 2
    csv_rows = pa_csv.read_csv(local / "trials.csv").to_pylist()
    assert len(csv_rows) == len(rows)
    for name in ("errors_smoke.png", "convergence_smoke.png"):
        assert (local / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((local / "statistics.json").read_text())["smoke"]["no-nhc"]["trials"] == 2

    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        preload=["vehiclesim.analysis.dask_preload"],
    ) as cluster:
        with distributed.Client(cluster) as client:  # the preload warmed the worker
            warmed = client.run(lambda: "vehiclesim.analysis.trials" in sys.modules)
            # ... and quietened its event loop: no profiler, a slow tick
            loops = client.run(
                lambda dask_worker: {
                    k: pc.callback_time for k, pc in dask_worker.periodic_callbacks.items()
                }
            )
        assert list(warmed.values()) == [True]
        (loop,) = loops.values()
        assert "profile" not in loop and "profile-cycle" not in loop
        assert loop["tick"] == dask_preload.QUIET_TICK_MS
        on_dask = tmp_path / "dask"
        run_campaign_command(
            [sc], [0, 1], variants, on_dask, scheduler=cluster.scheduler_address, progress=None
        )
    _same(_rows(on_dask), rows)

    # interrupted after seed 0: the table holds seed 0; the rerun adds only seed 1
    partial = tmp_path / "partial"
    run_campaign_command([sc], [0], variants, partial, workers=1, progress=None)
    before = {
        (r["variant"], r["seed"]): r["wall_time_s"]
        for r in pq.read_table(partial / "trials.parquet").to_pylist()
    }
    run_campaign_command([sc], [0, 1], variants, partial, workers=1, progress=None)
    after = pq.read_table(partial / "trials.parquet").to_pylist()
    assert {(r["variant"], r["seed"]): r["wall_time_s"] for r in after if r["seed"] == 0} == before
    _same(_rows(partial), rows)


def test_bad_campaign_arguments_exit_2_naming_the_argument(tmp_path: Path, capsys) -> None:
    assert main(["campaign", "smoke", "--seeds", "0", "--out", str(tmp_path / "c")]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["campaign", "smoke", "--variants", "nope", "--out", str(tmp_path / "c")]) == 2
    assert "nope" in capsys.readouterr().err
    args = ["campaign", "smoke", "--variants", "single-beam+janus", "--out", str(tmp_path / "c")]
    assert main(args) == 2
    assert "sensors.radar.geometry" in capsys.readouterr().err


def test_a_failing_trial_is_a_row_and_the_campaign_goes_on(tmp_path: Path) -> None:
    """An IMU gap too long to bridge fails the drive (ImuGapError): the trial is a row
    naming the error, the filter-only variant on its log fails too, the statistics count
    both and the table is written."""
    sc = with_overrides(_scenario(), **{"faults.imu_gaps": [{"t_s": 1.0, "duration_s": 1.5}]})
    run_campaign_command([sc], [0], ("full", "no-nhc"), tmp_path, progress=None)
    rows = pq.read_table(tmp_path / "trials.parquet").to_pylist()
    assert [r["variant"] for r in rows] == ["full", "no-nhc"]
    assert rows[0]["failure"].startswith("ImuGapError")
    assert rows[1]["failure"]
    stats = json.loads((tmp_path / "statistics.json").read_text())
    assert stats["smoke"]["full"] == {"failed": 1}


def test_kept_drives_replay_to_the_same_rows(tmp_path: Path) -> None:
    """``--drives``: a campaign that replays another's kept drives (same seeds) gives the
    same rows as the drives themselves (same sensor samples, same filter), without
    PyBullet; a kept drive of another length is refused, a seed it lacks is driven."""
    sc = _scenario()
    first = tmp_path / "first"
    run_campaign_command([sc], [0], ("full", "no-nhc"), first, keep_logs=True, progress=None)
    assert (first / "trials" / "smoke" / "full" / "seed_000" / "truth_physics.npz").exists()
    again = tmp_path / "again"
    run_campaign_command([sc], [0], ("full", "no-nhc"), again, drives=first, progress=None)
    # the saved truth rows round-trip through the npz: the same to 1e-13 relative
    _same(_rows(first), _rows(again), rel=1e-9)
    summary = json.loads(
        (first / "trials" / "smoke" / "full" / "seed_000" / "summary.json").read_text()
    )
    assert summary["source"] == "live"
    assert kept_drive(first, sc, "full", 1) is None  # not driven there: driven live
    longer = with_overrides(sc, duration_s=DURATION_S + 1.0)
    with pytest.raises(ValueError, match="--drives"):
        kept_drive(first, longer, "full", 0)


def test_a_diverged_variant_puts_the_error_plot_on_a_symmetric_log_axis() -> None:
    """Beside a filter without gating that diverged (errors of thousands of arcmin), the
    honest variants' errors would sit on a line at zero; the axis turns symmetric log,
    linear within the smallest 3-sigma bar, and stays linear when all are alike."""
    from vehiclesim.analysis.campaign_figures import symlog_threshold

    assert symlog_threshold([0.3, 0.4, 25.0], 7000.0) == 0.3
    assert symlog_threshold([0.3, 0.4], 0.8) is None
    assert symlog_threshold([float("nan"), 0.0], 7000.0) is None


def test_figures_drawn_in_two_processes_equal_those_drawn_in_one(tmp_path: Path) -> None:
    # two scenarios, two variants, three seeds of made-up histories: four PNG files
    from vehiclesim.analysis.campaign_figures import campaign_figures
    from vehiclesim.analysis.campaign_table import history_path

    rng = np.random.default_rng(5)
    rows = []
    for scenario in ("a", "b"):
        for variant in ("full", "odometer"):
            for seed in (1, 2, 3):
                t = np.arange(0.0, 30.0, 0.1)
                sigma = np.outer(10.0 / (1.0 + t), [1.0, 1.2, 5.0])
                err = sigma * rng.normal(size=sigma.shape)
                for root in ("one", "two"):
                    path = history_path(tmp_path / root, scenario, variant, seed)
                    path.parent.mkdir(parents=True, exist_ok=True)
                    np.savez(path, t=t, err=err, sigma=sigma)
                row = {"scenario": scenario, "variant": variant, "seed": seed, "failure": ""}
                for k, axis in enumerate(("east", "north", "up")):
                    row[f"error_{axis}_arcmin"] = float(err[-1, k])
                    row[f"sigma_{axis}_arcmin"] = float(sigma[-1, k])
                rows.append(row)
    one = campaign_figures(tmp_path / "one", rows, workers=1)
    two = campaign_figures(tmp_path / "two", rows, workers=2)
    names = ["errors_a.png", "convergence_a.png", "errors_b.png", "convergence_b.png"]
    assert [p.name for p in one] == names
    assert [p.name for p in two] == names
    for p, q in zip(one, two, strict=True):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.read_bytes() == q.read_bytes(), p.name
