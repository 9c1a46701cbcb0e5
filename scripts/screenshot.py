"""Screenshots of the real Rerun viewer showing a run's recording, one per tab.

    .venv/bin/python scripts/screenshot.py out/t2 --out docs/screenshots --name t2-end
    .venv/bin/python scripts/screenshot.py out/t2 --rrd live.rrd --start --tabs Misalignment

For each tab it writes a blueprint (``vehiclesim.output.blueprint.default_blueprint``, as
the run wrote it at its end: the route framed, the verdicts in the plot names; with
``--start`` the layout of a run still going) with that tab open, opens the recording with
it in ``.venv/bin/rerun --screenshot-to`` and saves a PNG scaled to ``--width`` pixels.

Needs a display: it starts ``Xvfb`` on ``--display`` when none is running (Debian: apt-get
install xvfb mesa-vulkan-drivers libvulkan1 libegl1 libgl1-mesa-dri libxkbcommon-x11-0
libxcursor1 libxi6 libxrandr2; xdotool moves the pointer out of the views so no tooltip
shows). Each viewer gets a fresh HOME: a layout remembered from an earlier session would
replace the recording's. About a minute per screenshot with the software renderer.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun.chunk as rrc
from PIL import Image

from vehiclesim.output.blueprint import SETTLED_PLOTS, TABS, RunView, default_blueprint
from vehiclesim.output.paths import CAR, EVENTS, PATHS
from vehiclesim.output.plot_ranges import SettledRanges

ROOT = Path(__file__).resolve().parent.parent
RERUN = ROOT / ".venv" / "bin" / "rerun"


def run_view(rrd: Path, summary: dict) -> RunView:
    """The end-of-run view of a recording: the car's last position, the box around the
    paths and the number of events (read back from the file), the states and aiding from
    ``summary.json``."""
    store = rrc.RrdReader(rrd).stream().collect()
    car = store.reader(index="sim_time", contents=f"/{CAR}").to_arrow_table()
    tr = car[f"/{CAR}:Transform3D:translation"].drop_null()
    car_w = tuple(tr[len(tr) - 1].as_py()[0]) if len(tr) else None
    paths = store.reader(index="sim_time", contents=f"/{PATHS}/**").to_arrow_table()
    points = [
        p
        for name in paths.column_names
        if name.endswith(":LineStrips3D:strips")
        for cell in paths[name].drop_null().to_pylist()
        for strip in cell
        for p in strip
    ]
    events = store.reader(index="sim_time", contents=f"/{EVENTS}").to_arrow_table()
    n_events = (
        int(pa.compute.sum(pa.compute.is_valid(events[f"/{EVENTS}:TextLog:text"])).as_py() or 0)
        if events.num_rows
        else 0
    )
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return RunView(
        plot_ranges=settled_ranges(store),
        car_w=car_w,
        route_min_w=tuple(p.min(axis=0)) if len(p) else None,
        route_max_w=tuple(p.max(axis=0)) if len(p) else None,
        n_events=n_events,
        states=summary.get("states"),
        aiding=summary.get("aiding"),
    )


def settled_ranges(store: rrc.ChunkStore) -> dict[str, tuple[float, float]]:
    """The y ranges the run's own end layout gives the estimate plots, from the file's
    series (:class:`vehiclesim.output.plot_ranges.SettledRanges`)."""
    ranges = SettledRanges(SETTLED_PLOTS)
    rows: dict[float, dict[str, float]] = {}
    for prefix in SETTLED_PLOTS:
        table = store.reader(index="sim_time", contents=f"/{prefix}/**").to_arrow_table()
        t = table["sim_time"].cast(pa.int64()).to_numpy() / 1e9
        for name in table.column_names:
            if not name.endswith(":Scalars:scalars"):
                continue
            path = name[1 : -len(":Scalars:scalars")]
            for ti, cell in zip(t, table[name].to_pylist(), strict=True):
                if cell:
                    rows.setdefault(float(ti), {})[path] = float(cell[0])
    for ti in sorted(rows):
        ranges.add(ti, rows[ti])
    return ranges.ranges()


@contextlib.contextmanager
def display(number: int):
    """``DISPLAY`` of a running X server, or of an Xvfb started (and stopped) here."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    name = f":{number}"
    proc = subprocess.Popen(
        ["Xvfb", name, "-screen", "0", "1600x900x24", "-dpi", "96"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        yield name
    finally:
        proc.terminate()
        proc.wait(10)


def save_small(img: Image.Image, png: Path) -> None:
    """A 256-colour PNG: the viewer's flat UI loses nothing visible, the file a third."""
    img.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(
        png, optimize=True
    )


def screenshot(rrd: Path, blueprint: Path, png: Path, disp: str, width: int) -> float:
    """One screenshot of ``rrd`` opened with ``blueprint``; returns the wall seconds."""
    home = Path(tempfile.mkdtemp(prefix="rerun-home-"))
    runtime = home / "run"
    runtime.mkdir(mode=0o700)
    env = dict(os.environ, HOME=str(home), DISPLAY=disp, XDG_RUNTIME_DIR=str(runtime))
    raw = home / "shot.png"
    log = home / "rerun.log"
    t0 = time.monotonic()
    with open(log, "w") as log_file:
        proc = subprocess.Popen(
            [str(RERUN), str(rrd), str(blueprint), "--screenshot-to", str(raw)]
            + ["--window-size", "1600x900", "--renderer", "vulkan"],
            env=env,
            stdout=log_file,
            stderr=subprocess.STDOUT,
        )
    try:
        while proc.poll() is None:  # keep the pointer in a corner: no hover tooltip
            if shutil.which("xdotool"):
                subprocess.run(["xdotool", "mousemove", "1", "1"], env=env, check=False)
            time.sleep(0.5)
            if time.monotonic() - t0 > 300:
                proc.kill()
                raise RuntimeError(f"rerun took over 300 s on {rrd}")
        if proc.returncode != 0 or not raw.exists():
            tail = "\n".join(log.read_text(errors="replace").splitlines()[-5:])
            raise RuntimeError(f"rerun exited {proc.returncode} without a screenshot:\n{tail}")
        img = Image.open(raw).convert("RGB")
        img = img.resize((width, round(img.height * width / img.width)), Image.LANCZOS)
        png.parent.mkdir(parents=True, exist_ok=True)
        save_small(img, png)
    finally:
        shutil.rmtree(home, ignore_errors=True)
    return time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="run folder (summary.json, recording.rrd)")
    ap.add_argument("--rrd", type=Path, help="recording to show (default: RUN/recording.rrd)")
    ap.add_argument("--out", type=Path, default=Path("docs/screenshots"))
    ap.add_argument("--name", help="file name prefix (default: the run folder's name)")
    ap.add_argument("--tabs", nargs="+", default=list(TABS), choices=TABS)
    ap.add_argument("--start", action="store_true", help="the layout of a run still going")
    ap.add_argument("--width", type=int, default=1600, help="PNG width in pixels")
    ap.add_argument("--display", type=int, default=77, help="Xvfb display number")
    args = ap.parse_args(argv)
    rrd = args.rrd or args.run / "recording.rrd"
    summary_path = args.run / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    view = RunView() if args.start else run_view(rrd, summary)
    name = args.name or args.run.name
    with tempfile.TemporaryDirectory() as tmp, display(args.display) as disp:
        for tab in args.tabs:
            bp = Path(tmp) / f"{tab}.rbl"
            default_blueprint(view, active_tab=TABS.index(tab)).save("vehiclesim", bp)
            png = args.out / f"{name}-{tab.lower()}.png"
            try:
                wall = screenshot(rrd, bp, png, disp, args.width)
            except RuntimeError as err:  # the software renderer fails now and then: again
                print(f"{png}: {err}; once more", file=sys.stderr, flush=True)
                wall = screenshot(rrd, bp, png, disp, args.width)
            print(f"{png}  {png.stat().st_size / 1e3:.0f} kB  {wall:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
