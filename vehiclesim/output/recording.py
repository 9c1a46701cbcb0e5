"""Writing a Rerun recording: with :mod:`vehiclesim.output.blueprint` (its layout) the
only modules of the project that import rerun. What of a run is recorded, and when, is
:mod:`vehiclesim.output.recording_sink`.

A :class:`Recorder` streams to an ``.rrd`` file from the first step (a file sink; nothing
is held until the end). One timeline, ``sim_time``, in simulated seconds.

Cost model (rerun-sdk 0.41, measured with scripts/bench_recording.py): one ``log`` call costs
30-95 us, so per-step data (scalars, poses) is buffered in Python lists and sent as
columns (``send_columns``) about once a second of wall time, followed by ``flush()``:
a killed run loses at most about that second. Rare data (events, terrain, paths) is
logged directly.

Inputs are plain arrays in the project's conventions (``align`` docstring): positions in
the PyBullet world w (x East, y North, z Up, metres), quaternions scalar first
``[w, x, y, z]``. Rerun wants ``[x, y, z, w]``; the conversion happens here only.

What the viewer opens on (the Result tab of a finished run, the 3D view following the car,
the whole-route view) is :mod:`vehiclesim.output.blueprint`'s; ``scripts/screenshot.py``
shows it in the real viewer.

Entity paths live in :mod:`vehiclesim.output.paths` (no rerun import) so the pipeline, the
tests and the blueprint agree.
Every scalar series is its own entity holding one value per row; its label, colour and
unit are set once by static ``SeriesLines`` (see
:data:`~vehiclesim.output.blueprint.SERIES`). A value that is not
finite (e.g. a truth that does not exist) is dropped from the column, leaving a gap.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from vehiclesim.output.blueprint import (
    PATH_RGB,
    PATH_WIDTH,
    POINT_SERIES,
    SERIES,
    default_blueprint,
)
from vehiclesim.output.paths import (
    CAR,
    CAR_BODY,
    EVENTS,
    PATHS,
    TERRAIN,
)


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Scalar-first quaternions (..., 4) -> Rerun's scalar-last order."""
    return np.asarray(q_wxyz, dtype=np.float64)[..., [1, 2, 3, 0]]


class _Path:
    """A growing path sent as line-strip segments, so the file grows linearly.

    Each closed segment is a new entity logged at the time of its last point; with
    latest-at semantics all earlier segments stay visible, so scrubbing the timeline
    shows the path as it was (to within one segment)."""

    __slots__ = ("last_t", "n_segments", "points", "start_t")

    def __init__(self) -> None:
        self.points: list[tuple[float, float, float]] = []
        self.last_t = -math.inf
        self.start_t = math.nan
        self.n_segments = 0


class Recorder:
    """Streams a run to an ``.rrd`` file. Use as a context manager (closes on exceptions).

    ``send_interval_s``: wall seconds between column sends + flushes (the most a killed
    run loses). ``path_min_dt_s``: simulated seconds between kept path points.
    ``path_segment_s``: simulated seconds per path segment. ``optimize``: merge the
    finished file's chunks on close (:func:`optimize_rrd`)."""

    def __init__(
        self,
        path: str | Path,
        application_id: str = "vehiclesim",
        blueprint: rrb.Blueprint | None = None,
        *,
        recording_name: str | None = None,
        send_interval_s: float = 1.0,
        path_min_dt_s: float = 0.1,
        path_segment_s: float = 10.0,
        optimize: bool = True,
    ) -> None:
        self.path = Path(path)
        self._optimize = optimize
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(application_id)
        self._rec.save(self.path, default_blueprint=blueprint or default_blueprint())
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._send_interval_s = send_interval_s
        self._path_min_dt_s = path_min_dt_s
        self._path_segment_s = path_segment_s
        self._last_send = time.monotonic()
        self._scalars: dict[str, tuple[list[float], list[float]]] = {}
        self._pose_t: list[float] = []
        self._pose_p: list[np.ndarray] = []
        self._pose_q: list[np.ndarray] = []
        self._paths: dict[str, _Path] = {}
        self._styled: set[str] = set()
        self._closed = False
        self.rows_sent = 0  # scalar and pose rows handed to rerun so far
        for entity, (label, rgb, width) in SERIES.items():
            self._style(entity, label, rgb, width)
        for entity, (label, rgb, size) in POINT_SERIES.items():
            self._rec.log(
                entity,
                rr.SeriesPoints(
                    colors=[rgb], names=[label], marker_sizes=[size], markers=["cross"]
                ),
                static=True,
            )
            self._styled.add(entity)

    # --- static content -----------------------------------------------------------
    def _style(self, entity: str, label: str, rgb: tuple[int, int, int], width: float) -> None:
        self._rec.log(
            entity, rr.SeriesLines(colors=[rgb], names=[label], widths=[width]), static=True
        )
        self._styled.add(entity)

    def style_series(
        self, entity: str, label: str, rgb: tuple[int, int, int], width: float = 1.5
    ) -> None:
        """Label and colour a scalar entity not in :data:`SERIES` (call once, before use)."""
        self._style(entity, label, rgb, width)

    def log_static_terrain(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        colors: np.ndarray | None = None,
        tile: int = 0,
    ) -> None:
        """Terrain mesh tile in w. ``vertices`` (N, 3) m, ``faces`` (M, 3) int vertex
        indices, ``colors`` (N, 3|4) uint8 per vertex (friction patches coloured)."""
        v = np.asarray(vertices, dtype=np.float32)
        f = np.asarray(faces, dtype=np.uint32)
        mesh = rr.Mesh3D(
            vertex_positions=v,
            triangle_indices=f,
            vertex_normals=vertex_normals(v, f),
            vertex_colors=None if colors is None else np.asarray(colors, dtype=np.uint8),
        )
        self._rec.log(f"{TERRAIN}/tile_{tile:03d}", mesh, static=True)

    def log_car_box(
        self,
        half_sizes: np.ndarray,
        center_m: np.ndarray = (0.0, 0.0, 0.0),
        color: tuple[int, int, int] = (230, 180, 30),
    ) -> None:
        """The car body as a box in the m frame (RFU, origin at the rear axle centre):
        ``half_sizes`` (3,) m along x right, y forward, z up; ``center_m`` (3,) m."""
        self._rec.log(
            CAR_BODY,
            rr.Boxes3D(
                half_sizes=[half_sizes], centers=[center_m], colors=[color], fill_mode="solid"
            ),
            static=True,
        )
        self._rec.log(CAR, rr.TransformAxes3D(float(max(half_sizes)) * 0.8), static=True)

    def log_document(self, entity: str, markdown: str) -> None:
        """A static markdown document (replaces an earlier one at ``entity``)."""
        self._rec.log(
            entity, rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True
        )

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Replace the layout the viewer opens the file with (active and default)."""
        self._rec.send_blueprint(blueprint, make_active=True, make_default=True)

    # --- per-step content (buffered) ----------------------------------------------
    def log_scalars(self, t: float, values: Mapping[str, float]) -> None:
        """Buffer one value per entity at simulated time ``t`` (s)."""
        self.log_scalar_row(t, values.keys(), values.values())  # type: ignore[arg-type]

    def log_scalar(self, t: float, entity: str, value: float) -> None:
        """Buffer one value of one entity at simulated time ``t`` (s)."""
        self.log_scalar_row(t, (entity,), (value,))

    def log_scalar_row(self, t: float, entities: Sequence[str], values: Sequence[float]) -> None:
        """Buffer ``values[i]`` of ``entities[i]`` at simulated time ``t`` (s): one row of
        several series without building a mapping."""
        buf = self._scalars
        for entity, value in zip(entities, values, strict=True):
            b = buf.get(entity)
            if b is None:
                b = buf[entity] = ([], [])
            b[0].append(t)
            b[1].append(value)
        self._maybe_send()

    def log_pose(self, t: float, p_w: np.ndarray, q_m_w: np.ndarray) -> None:
        """Buffer the car pose: m-frame origin ``p_w`` (3,) m in w and ``q_m_w`` (4,)
        scalar first (rotates m vectors into w)."""
        self._pose_t.append(t)
        self._pose_p.append(p_w)
        self._pose_q.append(q_m_w)
        self._maybe_send()

    def log_path_point(self, t: float, name: str, p_w: Sequence[float] | np.ndarray) -> None:
        """Append a point (3,) m in w to the path ``name`` (one of PATH_NAMES or any)."""
        path = self._paths.get(name)
        if path is None:
            path = self._paths[name] = _Path()
        if t - path.last_t < self._path_min_dt_s:
            return
        if not path.points:
            path.start_t = t
        path.points.append((float(p_w[0]), float(p_w[1]), float(p_w[2])))
        path.last_t = t
        if t - path.start_t >= self._path_segment_s:
            self._send_path(name, path)

    def log_event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text event (slip, jump, rejected update, sensor fault) at time ``t`` (s);
        ``level`` one of TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL."""
        self._rec.set_time("sim_time", duration=t)
        self._rec.log(EVENTS, rr.TextLog(text, level=level))

    # --- sending --------------------------------------------------------------------
    def _maybe_send(self) -> None:
        now = time.monotonic()
        if now - self._last_send >= self._send_interval_s:
            self.flush()

    def _send_path(self, name: str, path: _Path) -> None:
        if len(path.points) < 2:
            return
        rgb = PATH_RGB.get(name, (200, 200, 200))
        self._rec.set_time("sim_time", duration=path.last_t)
        self._rec.log(
            f"{PATHS}/{name}/seg_{path.n_segments:05d}",
            rr.LineStrips3D(
                [path.points],
                colors=[rgb],
                radii=rr.Radius.ui_points(PATH_WIDTH.get(name, 1.5)),
            ),
        )
        path.n_segments += 1
        # The next segment starts where this one ended, so the drawn path is unbroken.
        path.points = [path.points[-1]]
        path.start_t = path.last_t

    def _send_buffers(self) -> None:
        for entity, (ts, vs) in self._scalars.items():
            if not ts:
                continue
            t = np.asarray(ts, dtype=np.float64)
            v = np.asarray(vs, dtype=np.float64)
            ok = np.isfinite(v)
            if not ok.all():
                t, v = t[ok], v[ok]
            if t.size:
                self._rec.send_columns(
                    entity,
                    indexes=[rr.TimeColumn("sim_time", duration=t)],
                    columns=rr.Scalars.columns(scalars=v),
                )
                self.rows_sent += t.size
            ts.clear()
            vs.clear()
        if self._pose_t:
            q = _xyzw(np.asarray(self._pose_q))
            self._rec.send_columns(
                CAR,
                indexes=[rr.TimeColumn("sim_time", duration=np.asarray(self._pose_t))],
                columns=rr.Transform3D.columns(
                    translation=np.asarray(self._pose_p, dtype=np.float64), quaternion=q
                ),
            )
            self.rows_sent += len(self._pose_t)
            self._pose_t.clear()
            self._pose_p.clear()
            self._pose_q.clear()

    def flush(self) -> None:
        """Send everything buffered and flush the file sink (blocks until written)."""
        if self._closed:
            return
        self._send_buffers()
        self._rec.flush()
        self._last_send = time.monotonic()

    def close(self) -> None:
        """Send what is left (paths too), flush and finish the file, then merge its
        chunks (:func:`optimize_rrd`) when ``optimize`` was asked for. Idempotent."""
        if self._closed:
            return
        try:
            for name, path in self._paths.items():
                self._send_path(name, path)
            self._send_buffers()
            self._rec.flush()
        finally:
            self._closed = True
            self._rec.disconnect()
        if self._optimize:
            optimize_rrd(self.path)  # False: the streamed file stays, readable as it is

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def optimize_rrd(path: Path, timeout_s: float = 600.0) -> bool:
    """Rewrite a finished recording with its chunks merged (``rerun rrd optimize``, the
    CLI rerun-sdk ships): a streamed file holds one small chunk per series per send,
    each with its own schema, and merging them takes a 600 s run's file from about 31 to
    20 MB. The merged file is written beside the original and replaces it only when
    complete, so a failure or a kill leaves the streamed file as it was. Returns False
    (file unchanged) when the CLI fails."""
    tmp = path.with_name(path.name + ".optimizing")
    cmd = [sys.executable, "-m", "rerun_cli", "rrd", "optimize", str(path), "-o", str(tmp)]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
        if done.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.SubprocessError):
        return False
    finally:
        tmp.unlink(missing_ok=True)


# --- the run's sink ---------------------------------------------------------------------


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (N, 3) of a mesh's vertices (N, 3), the area-weighted mean of their
    faces' (M, 3) normals, turned upward (+z): the viewer shades the relief with them."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.zeros_like(v)
    if len(f):
        face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        face_n *= np.where(face_n[:, 2:3] < 0.0, -1.0, 1.0)  # either winding: upward
        for k in range(3):
            np.add.at(n, f[:, k], face_n)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(norm > 0.0, n / np.where(norm > 0.0, norm, 1.0), (0.0, 0.0, 1.0))
    return n.astype(np.float32)
