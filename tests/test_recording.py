"""The Rerun recording: written with the Recorder API, read back with the Rerun SDK."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun.blueprint as rrb
import rerun.chunk as rrc

from vehiclesim.output import blueprint as B
from vehiclesim.output import paths as P
from vehiclesim.output import recording as R
from vehiclesim.output import recording_sink as S

ROOT = Path(__file__).resolve().parent.parent


def _store(path: Path) -> rrc.ChunkStore:
    return rrc.RrdReader(path).stream().collect()


def _times_s(store: rrc.ChunkStore, entity: str) -> np.ndarray:
    """sim_time values (s) of the rows where ``entity`` has a scalar."""
    col = f"/{entity}:Scalars:scalars"
    table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
    keep = pa.compute.is_valid(table[col])
    t = table.filter(keep)["sim_time"].cast(pa.int64()).to_numpy()
    return t * 1e-9


def _entities(store: rrc.ChunkStore) -> set[str]:
    return {line.split()[0] for line in store.summary().splitlines() if line.strip()}


def _write_synthetic(path: Path, n: int, dt: float, optimize: bool = True) -> dict[str, int]:
    """A small run: terrain, car, n steps of scalars/poses/paths, a few events."""
    rng = np.random.default_rng(7)
    expected: dict[str, int] = {}
    with R.Recorder(
        path, "test_recording", send_interval_s=0.05, path_segment_s=5.0, optimize=optimize
    ) as rec:
        g = np.stack(np.meshgrid(np.arange(8.0), np.arange(8.0)), -1).reshape(-1, 2) * 10
        vertices = np.c_[g, rng.normal(0, 0.1, len(g))]
        faces = np.array(
            [(i * 8 + j, i * 8 + j + 1, i * 8 + j + 8) for i in range(7) for j in range(7)]
        )
        colors = np.full((len(vertices), 3), 100, np.uint8)
        rec.log_static_terrain(vertices, faces, colors)
        rec.log_car_box(np.array([0.9, 2.3, 0.7]), center_m=np.array([0.0, 1.4, 0.7]))
        err = P.misalignment_error("east")
        bound = P.misalignment_bound("east", "plus")
        alpha_true = P.truth(P.INSTALLATION, "x")
        for k in range(n):
            t = k * dt
            rec.log_scalars(
                t,
                {
                    err: float(rng.normal()),
                    bound: 3.0,
                    # No truth for the first 10 rows: those must not appear as values.
                    alpha_true: np.nan if k < 10 else 3.0,
                },
            )
            rec.log_pose(t, np.array([0.0, 10.0 * t, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
            for name in P.PATH_NAMES:
                rec.log_path_point(t, name, np.array([0.0, 10.0 * t, 0.0]))
            if k % 100 == 0:
                rec.log_event(t, f"event at step {k}", "WARN")
        expected = {err: n, bound: n, alpha_true: n - 10}
    return expected


def test_recording_reads_back_with_entities_and_row_counts(tmp_path: Path) -> None:
    path = tmp_path / "recording.rrd"
    n, dt = 400, 0.1
    expected = _write_synthetic(path, n, dt)
    store = _store(path)
    ents = _entities(store)
    assert f"/{P.TERRAIN}/tile_000" in ents
    assert f"/{P.CAR}" in ents and f"/{P.CAR_BODY}" in ents
    assert f"/{P.EVENTS}" in ents
    for entity, rows in expected.items():
        t = _times_s(store, entity)
        assert len(t) == rows, entity
        # sim_time is stored in ns: 1 ns tolerance per value.
        assert np.allclose(t, np.arange(n - rows, n) * dt, atol=1e-9)
    # Path segments: a new one every 5 s of simulated time, 40 s in all -> 8.
    segs = [e for e in ents if e.startswith(f"/{P.PATHS}/truth/")]
    assert len(segs) == 8
    # Poses: one row per step on the car transform.
    table = store.reader(index="sim_time", contents=f"/{P.CAR}").to_arrow_table()
    tr = table[f"/{P.CAR}:Transform3D:translation"]
    assert pa.compute.sum(pa.compute.is_valid(tr)).as_py() == n
    # Quaternions go to Rerun as x, y, z, w: the identity [1, 0, 0, 0] becomes [0, 0, 0, 1].
    q = table[f"/{P.CAR}:Transform3D:quaternion"].drop_null()[0].as_py()[0]
    assert q == [0.0, 0.0, 0.0, 1.0]
    assert len(rrc.RrdReader(path).blueprints()) == 1


def _values(store: rrc.ChunkStore, entity: str) -> list:
    col = f"/{entity}:Scalars:scalars"
    table = store.reader(index="sim_time", contents=f"/{entity}").to_arrow_table()
    return table[col].drop_null().to_pylist()


def test_a_closed_recording_is_merged_into_fewer_chunks_with_the_same_content(
    tmp_path: Path,
) -> None:
    streamed = tmp_path / "streamed.rrd"
    n = 2000  # a send every 0.05 s of wall time: many small chunks per series
    expected = _write_synthetic(streamed, n, 0.1, optimize=False)
    merged = tmp_path / "merged.rrd"
    shutil.copyfile(streamed, merged)
    assert R.optimize_rrd(merged)
    assert not list(tmp_path.glob("*.optimizing"))
    chunks = [sum(1 for _ in rrc.RrdReader(p).stream()) for p in (streamed, merged)]
    assert chunks[1] < chunks[0]
    assert merged.stat().st_size < streamed.stat().st_size
    a, b = _store(streamed), _store(merged)
    assert _entities(a) == _entities(b)
    for entity in expected:
        np.testing.assert_array_equal(_times_s(a, entity), _times_s(b, entity))
        assert _values(a, entity) == _values(b, entity)
    assert len(rrc.RrdReader(merged).blueprints()) == len(rrc.RrdReader(streamed).blueprints())


def test_a_recording_that_cannot_be_merged_is_left_as_it_was(tmp_path: Path) -> None:
    path = tmp_path / "recording.rrd"
    path.write_bytes(b"not a recording")
    assert not R.optimize_rrd(path)
    assert path.read_bytes() == b"not a recording"
    assert not list(tmp_path.glob("*.optimizing"))


def test_close_is_idempotent_and_runs_on_exceptions(tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    rec = R.Recorder(path, "test_recording", send_interval_s=100.0)
    with pytest.raises(RuntimeError), rec:
        rec.log_scalars(0.5, {P.misalignment_error("up"): 1.0})
        raise RuntimeError("boom")
    assert rec.closed
    rec.close()
    # The buffered value (never sent by the timer: interval 100 s) was sent by close().
    assert len(_times_s(_store(path), P.misalignment_error("up"))) == 1


def test_every_series_in_the_blueprint_is_styled() -> None:
    # Each styled series belongs to a plot group the blueprint shows.
    groups = (
        P.MISALIGNMENT,
        P.INSTALLATION,
        P.SCALE_FACTOR,
        P.GYRO_DRIFT,
        P.ACCEL_BIAS,
        P.SPEED,
        P.HEIGHT,
        P.WHEEL_SLIP,
        P.SIDE_SLIP,
        P.REJECTED,
        P.IMU_RATE,
        P.IMU_FORCE,
        P.TEST_RATIO,
        P.VIBRATION,
    )
    for entity in (*B.SERIES, *B.POINT_SERIES):
        assert entity.startswith(groups), entity
    assert B.default_blueprint() is not None


_WRITER = textwrap.dedent(
    """
    import sys, time
    from vehiclesim.output import paths as P, recording as R
    rec = R.Recorder(sys.argv[1], "killed", send_interval_s=0.2)
    t, sent = 0.0, 0
    while True:  # 100 Hz of simulated time; killed from outside
        rec.log_scalars(t, {P.misalignment_error("north"): t})
        if rec.rows_sent != sent:  # the timer just sent and flushed everything up to t
            sent = rec.rows_sent
            print(f"{t:.2f}", flush=True)
        t += 0.01
        time.sleep(0.001)
    """
)


@pytest.mark.slow
def test_killed_run_leaves_a_readable_recording(tmp_path: Path) -> None:
    path = tmp_path / "killed.rrd"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    flushes: list[float] = []
    try:
        deadline = time.monotonic() + 30.0
        while len(flushes) < 8 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            flushes.append(float(line))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(flushes) == 8, "writer did not get going"
    with pytest.warns(Warning, match="no footer"):  # killed: no footer, still readable
        store = _store(path)
    t = _times_s(store, P.misalignment_error("north"))
    # Everything flushed before the kill is in the file (at most what was logged after
    # the last flush, one send interval of wall time, is lost).
    assert t.max() >= flushes[-1] - 1e-6
    # Rows are contiguous at 100 Hz from 0: nothing in the middle was lost.
    assert t[0] == 0.0
    assert np.allclose(np.diff(t), 0.01, atol=1e-6)


def test_terrain_normals_point_up_and_follow_the_slope() -> None:
    # A plane z = 0.5 x (slope 26.6 deg) in either winding: the normal is (-0.5, 0, 1)/|.|.
    g = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(-1, 2)
    vertices = np.c_[g, 0.5 * g[:, 0]]
    cells = [(i * 4 + j) for i in range(3) for j in range(3)]
    faces = np.array([(a, a + 1, a + 5) for a in cells] + [(a, a + 5, a + 4) for a in cells])
    expected = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    for f in (faces, faces[:, ::-1]):
        n = R.vertex_normals(vertices, f)
        assert n.shape == vertices.shape
        assert np.allclose(n, expected, atol=1e-6)  # float32 normals
    # A vertex in no face gets the vertical.
    n = R.vertex_normals(np.vstack([vertices, [9.0, 9.0, 9.0]]), faces)
    assert np.allclose(n[-1], [0.0, 0.0, 1.0])


def _state(status: str, ratio: float | None, warning: bool = False) -> dict:
    return {
        "status": status,
        "unit": "arcmin",
        "error": None if ratio is None else 2.0 * ratio,
        "sigma": 2.0,
        "error_over_sigma": ratio,
        "inside_3sigma_fraction": 0.5,
        "longest_outside_3sigma_s": 40.0 if warning else 0.0,
        "warning": warning,
    }


def test_state_verdicts_say_which_estimates_to_trust() -> None:
    assert B.state_verdict(_state("not estimated", 0.1)) == "not estimated"
    assert B.state_verdict(_state("unobserved", 0.1)) == "unobserved"
    assert B.state_verdict(_state("estimated", 0.9)) == "inside 3 sigma"
    assert B.state_verdict(_state("estimated", -3.5)) == "OUTSIDE 3 sigma"
    # Back inside at the end but out for over 30 s on the way: still a warning.
    assert B.state_verdict(_state("estimated", 0.5, warning=True)) == "OUTSIDE 3 sigma"
    assert B.state_verdict(_state("estimated", None)) == "estimated (no truth)"
    assert B.state_verdict(None) == ""


def test_result_document_and_end_layout_are_in_the_file(tmp_path: Path) -> None:
    from types import SimpleNamespace

    arcmin = np.pi / 180 / 60
    final = SimpleNamespace(phi_sigma=np.array([1.0, 1.0, 10.0]) * arcmin, rejected={"nhc": 2})
    result = SimpleNamespace(t_end=60.0, final=final, error=np.array([0.5, -4.0, 3.0]) * arcmin)
    states = {
        "installation_x": _state("estimated", 0.5),
        "installation_y": _state("not estimated", 0.0),
        "gyro_drift_z": _state("estimated", 4.0),
    }
    text = S.result_markdown("trajectory2", result, states)
    lines = text.splitlines()
    assert "| east | 0.5 | 1 | inside 3 sigma |" in lines
    assert "| north | -4 | 1 | **OUTSIDE 3 sigma** |" in lines
    assert any(ln.startswith("| installation y ") and "**not estimated**" in ln for ln in lines)
    assert any(ln.startswith("| gyro drift z ") and "**OUTSIDE 3 sigma**" in ln for ln in lines)
    assert "Rejected updates: nhc 2" in lines
    assert "no result" in S.result_markdown("x", None, None)

    path = tmp_path / "end.rrd"
    view = B.RunView((1.0, 2.0, 0.0), (0.0, 0.0, 0.0), (100.0, 300.0, 5.0), 0, states, "odometer")
    with R.Recorder(path, "test_recording") as rec:
        rec.log_document(P.RESULT, "# going")
        rec.log_scalars(0.0, {P.misalignment_error("up"): 1.0})
        rec.log_document(P.RESULT, text)
        rec.send_blueprint(B.default_blueprint(view))
    docs = [
        ch.to_record_batch()
        for ch in rrc.RrdReader(path).stream()
        if str(ch.entity_path) == f"/{P.RESULT}"
    ]
    texts = [t for b in docs for t in b.column("TextDocument:text").to_pylist()]
    assert texts[-1] == [text]  # static: the viewer shows the last one logged
    # The start layout (save) and the end layout (send_blueprint).
    assert len(rrc.RrdReader(path).blueprints()) == 2
    assert len(B.TABS) == 9


def test_finished_layout_frames_the_settled_estimates_not_the_start_up() -> None:
    """Installation x starts at its prior (3 sigma 45') and settles at 3.0' +- 0.3': the
    finished layout's y range holds the last half of the run (3 +- its band there plus a
    10 % margin), not the +-45' of the start, which would flatten the answer to a line."""
    from vehiclesim.output.plot_ranges import SettledRanges

    origin = f"{P.INSTALLATION}/x"
    ranges = SettledRanges((P.INSTALLATION,))
    for k in range(601):
        t = float(k)
        sigma = 15.0 * np.exp(-t / 20.0) + 0.1
        ranges.add(
            t,
            {
                P.estimate(P.INSTALLATION, "x"): 3.0,
                P.estimate_bound(P.INSTALLATION, "x", "plus"): 3.0 + 3 * sigma,
                P.estimate_bound(P.INSTALLATION, "x", "minus"): 3.0 - 3 * sigma,
                P.misalignment_error("east"): 100.0,  # not a kept plot
            },
        )
    found = ranges.ranges()
    assert set(found) == {origin}
    lo, hi = found[origin]
    half = 3 * (15.0 * np.exp(-300.0 / 20.0) + 0.1)  # the widest band in the last half
    assert lo == pytest.approx(3.0 - 1.2 * half) and hi == pytest.approx(3.0 + 1.2 * half)

    def views(x: object) -> list:
        if isinstance(x, rrb.View):
            return [x]
        return [
            v
            for y in getattr(x, "contents", None) or []
            if not isinstance(y, str)
            for v in views(y)
        ]

    bp = B.default_blueprint(B.RunView(plot_ranges=found))
    by_origin = {str(v.origin): v for v in views(bp.root_container)}
    assert "ScalarAxis" in by_origin[origin].properties
    assert "ScalarAxis" not in by_origin[f"{P.INSTALLATION}/z"].properties  # no range: fit


def test_installation_truth_line_is_what_the_verdict_scores(tmp_path: Path) -> None:
    """On a PyBullet drive the body rides pitched on its suspension, so installation x is
    scored against the physical angle, not the configured one; the plotted truth must be
    that same angle, or an estimate called "inside 3 sigma" is drawn outside its band."""
    from vehiclesim.pipeline import run_scenario
    from vehiclesim.scenario import load_scenario

    sc = load_scenario("smoke")
    summary = run_scenario(sc, seed=2, out_dir=tmp_path / "run", record=True)
    store = rrc.RrdReader(tmp_path / "run" / "recording.rrd").stream().collect()
    for i, ax in enumerate("xz"):
        path = P.truth(P.INSTALLATION, ax)
        table = store.reader(index="sim_time", contents=f"/{path}").to_arrow_table()
        last = [c[0] for c in table[f"/{path}:Scalars:scalars"].to_pylist() if c][-1]
        state = summary["states"][f"installation_{ax}"]
        configured = sc.sensors.imu.installation_arcmin[2 * i]
        physical = configured + state["error_vs_configured"] - state["error"]
        assert last == pytest.approx(physical, abs=1e-9)
        if ax == "x":  # the ride pitch moves it: 0.035' on this drive
            assert abs(physical - configured) > 0.01


def test_radar_samples_without_a_return_are_marked_not_drawn_as_speed(tmp_path: Path) -> None:
    """The radar's validity flag reaches the file: valid samples on the radar's line,
    samples without a return as markers of their own (not a measurement), each styled."""
    from types import SimpleNamespace

    from align.messages import SpeedSample

    path = tmp_path / "valid.rrd"
    sink = S.RecordingSink(path, "valid", (34.0, 108.0, 400.0), 200.0, None, None)
    samples = [SpeedSample(0.02 * k, 10.0, "radar", valid=not 10 <= k < 15) for k in range(30)]
    for s in samples:
        sink.on_frame(SimpleNamespace(messages=[s], truth=None))
    sink.close(None)
    store = _store(path)
    valid = _times_s(store, f"{P.SPEED}/radar")
    invalid = _times_s(store, f"{P.SPEED}/radar_no_return")
    np.testing.assert_allclose(valid, [s.t for s in samples if s.valid], atol=1e-9)
    np.testing.assert_allclose(invalid, [s.t for s in samples if not s.valid], atol=1e-9)
    style = store.reader(index=None, contents=f"/{P.SPEED}/radar_no_return").to_arrow_table()
    assert any("SeriesPoints" in name for name in style.column_names)


@pytest.mark.parametrize(
    "lo, hi",
    [
        ((0.7, -6.9, -0.4), (3034.8, 5991.7, 28.3)),  # trajectory 2's paths, seed 2
        ((0.0, 0.0, 380.0), (6000.0, 1200.0, 430.0)),  # east-west
        ((0.0, 0.0, 0.0), (2000.0, 2000.0, 40.0)),  # as wide as long
    ],
)
def test_whole_route_view_frames_every_corner_of_the_route(
    lo: tuple[float, float, float], hi: tuple[float, float, float]
) -> None:
    """Every corner of the paths' box within 40 degrees of the line of sight across and 20
    up or down: the view's pane is about 2.3 times wider than high. The eye at 0.6 route
    lengths (before) put trajectory 2's corners at 52 and 23 degrees, and the screenshot
    of the real viewer cut the route at the right and the bottom."""
    eye, target = B.route_eye(lo, hi)
    sight = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(sight, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, sight)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    c = corners - eye
    across = np.degrees(np.arctan(np.abs(c @ right) / (c @ sight)))
    upward = np.degrees(np.arctan(np.abs(c @ up) / (c @ sight)))
    assert across.max() < 40.0 and upward.max() < 20.0
    assert eye[2] > hi[2]  # from above the route, so the relief shows


def test_estimate_plot_values_are_the_estimates_in_their_legend_units() -> None:
    """Each state's line is its estimate in the legend's unit with the 3-sigma band around
    it, the truth beside it; the misalignment's band is centred on zero around its error."""
    from types import SimpleNamespace

    from align.units import ARCMIN, MPS2_TO_UG, RADPS_TO_DEGPH

    f = SimpleNamespace(
        phi_sigma=np.array([1.0, 2.0, 3.0]) * ARCMIN,
        alpha=np.array([3.0, 0.0, -2.0]) * ARCMIN,
        alpha_sigma=np.array([0.5, 0.1, 0.25]) * ARCMIN,
        eps=np.array([0.1, 0.2, 0.3]) / RADPS_TO_DEGPH,
        eps_sigma=np.array([0.01, 0.02, 0.03]) / RADPS_TO_DEGPH,
        nabla=np.array([50.0, -20.0, 10.0]) / MPS2_TO_UG,
        nabla_sigma=np.array([5.0, 6.0, 7.0]) / MPS2_TO_UG,
        dK=1.5e-3,
        dK_sigma=2e-4,
        rejected={"velocity": 2, "nhc": 3},
    )
    true = SimpleNamespace(
        alpha=np.array([2.5, 0.0, -1.0]) * ARCMIN,
        eps=np.array([0.15, 0.25, 0.35]) / RADPS_TO_DEGPH,
        nabla=np.array([40.0, -25.0, 5.0]) / MPS2_TO_UG,
    )
    estimate = SimpleNamespace(
        filter=f, error=np.array([0.5, -0.25, 4.0]) * ARCMIN, dk_true=1.2e-3, health=None
    )
    out = S.alignment_scalars(estimate, true, installation_true=np.array([2.0, 0.0, -1.5]) * ARCMIN)
    assert out[P.misalignment_error("up")] == pytest.approx(4.0)
    assert out[P.misalignment_bound("north", "plus")] == pytest.approx(6.0)
    assert out[P.misalignment_bound("north", "minus")] == pytest.approx(-6.0)
    for group, axis, value, sigma, truth in (
        (P.INSTALLATION, "z", -2.0, 0.25, -1.5),  # scored against the physical angle
        (P.GYRO_DRIFT, "y", 0.2, 0.02, 0.25),
        (P.ACCEL_BIAS, "x", 50.0, 5.0, 40.0),
    ):
        assert out[P.estimate(group, axis)] == pytest.approx(value)
        assert out[P.estimate_bound(group, axis, "plus")] == pytest.approx(value + 3 * sigma)
        assert out[P.estimate_bound(group, axis, "minus")] == pytest.approx(value - 3 * sigma)
        assert out[P.truth(group, axis)] == pytest.approx(truth)
    assert out[P.estimate(P.SCALE_FACTOR)] == pytest.approx(1500.0)
    assert out[P.estimate_bound(P.SCALE_FACTOR, None, "minus")] == pytest.approx(900.0)
    assert out[P.truth(P.SCALE_FACTOR)] == pytest.approx(1200.0)
    assert out[f"{P.REJECTED}/total"] == 5.0
    without_truth = S.alignment_scalars(
        SimpleNamespace(**{**vars(estimate), "error": None, "dk_true": None}), None
    )
    assert not any(k.endswith("/truth") or k.endswith("/error") for k in without_truth)


def test_settled_ranges_take_every_set_of_series_and_skip_gaps() -> None:
    """Estimates that name different series (a run whose health starts late, a file read
    back row by row) and values that are gaps (NaN): each plot's range comes from the
    finite values of the settled half, whichever estimates carried them."""
    from vehiclesim.output.plot_ranges import SettledRanges

    a, b = P.estimate(P.INSTALLATION, "x"), P.estimate_bound(P.INSTALLATION, "x", "plus")
    ranges = SettledRanges((P.INSTALLATION,))
    ranges.add(0.0, {a: -50.0})  # the start-up: outside the settled half
    ranges.add(6.0, {a: 1.0, b: float("nan")})
    ranges.add(8.0, {a: 2.0})
    ranges.add(10.0, {b: 4.0, a: 1.5})  # the same series in another order
    lo, hi = ranges.ranges()[f"{P.INSTALLATION}/x"]
    assert lo == pytest.approx(1.0 - 0.3) and hi == pytest.approx(4.0 + 0.3)
    assert SettledRanges((P.INSTALLATION,)).ranges() == {}
