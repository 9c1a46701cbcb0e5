"""Every input a user hands the tool is checked at the boundary: one line naming the file
and the line or field, exit status 2, no traceback; a run without an honest result is
exit 1; output folders never mix two runs.

A short analytic drive's log (6 s, fake truth) is made once and then damaged one way per
case; each case runs the real command line (``vehiclesim.cli.main``) in-process.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from align.logs import LogFormatError
from vehiclesim import cli
from vehiclesim.output.folder import MARKER
from vehiclesim.pipeline import config_from_log, run_scenario
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth import analytic as ft

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def good_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = with_overrides(load_scenario("smoke"), duration_s=6.0)
    out = tmp_path_factory.mktemp("log") / "run"
    motion = ft.VehicleMotion(forward=ft.Profile(c1=1.0))
    run_scenario(
        sc,
        seed=1,
        out_dir=out,
        record=False,
        chassis_source=motion.states(sc.duration_s, sc.physics.rate_hz),
    )
    return out


def _align(log: Path, out: Path) -> int:
    """``vehiclesim align LOG --out OUT`` as a user runs it, quietly; its exit status."""
    args = ["align", str(log), "--out", str(out), "--no-progress", "--no-report", "--no-record"]
    return cli.main(args)


def _rewrite(name: str, edit: Callable[[str], str]) -> Callable[[Path], None]:
    def damage(log: Path) -> None:
        (log / name).write_text(edit((log / name).read_text()))

    return damage


def _json(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(log: Path) -> None:
        meta = json.loads((log / "log.json").read_text())
        edit(meta)
        (log / "log.json").write_text(json.dumps(meta))

    return damage


def _replace_by_folder(name: str) -> Callable[[Path], None]:
    def damage(log: Path) -> None:
        (log / name).unlink()
        (log / name).mkdir()

    return damage


def _cell(line: int, value: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        rows = text.splitlines(keepends=True)
        rows[line - 1] = (
            rows[line - 1].split(",")[0]
            + f",{value}"
            + rows[line - 1][rows[line - 1].index(",", rows[line - 1].index(",") + 1) :]
        )
        return "".join(rows)

    return edit


LOG_DEFECTS: dict[str, tuple[Callable[[Path], None], int, str]] = {
    # name: (damage, exit status, text the one-line message must contain)
    "imu missing": (lambda d: (d / "imu.csv").unlink(), 2, "imu.csv: missing"),
    "imu header only": (
        _rewrite("imu.csv", lambda t: t.splitlines()[0] + "\n"),
        2,
        "imu.csv: 0 usable rows",
    ),
    "imu column missing": (
        _rewrite("imu.csv", lambda t: t.replace("dv_z", "dv_q", 1)),
        2,
        "lacks column(s) dv_z",
    ),
    "non-numeric cell": (_rewrite("imu.csv", _cell(40, "abc")), 2, "line 40, column 2"),
    "binary imu": (lambda d: (d / "imu.csv").write_bytes(b"\x00\x01\xff" * 100), 2, "binary data"),
    "imu is a folder": (_replace_by_folder("imu.csv"), 2, "a folder, expected a CSV file"),
    "broken log.json": (_rewrite("log.json", lambda t: t[: len(t) // 2]), 2, "log.json: line"),
    "bare NaN in log.json": (
        _rewrite("log.json", lambda t: t.replace('"coarse_s": 30.0', '"coarse_s": NaN')),
        2,
        "NaN is not a JSON number",
    ),
    "NaN filter setting": (
        _rewrite("log.json", lambda t: t.replace('"speed_noise": 0.1', '"speed_noise": -1.0')),
        2,
        "aligner_config.speed_noise",
    ),
    "negative rate": (
        _json(lambda m: m["sensors"]["imu"].update(rate_hz=-5)),
        2,
        "sensors.imu.rate_hz = -5",
    ),
    "short lever arm": (
        _json(lambda m: m["sensors"]["radar"].update(lever_arm_m=[1, 2])),
        2,
        "sensors.radar.lever_arm_m",
    ),
    "bad attitude": (
        _json(lambda m: m["initial_nav"].update(C_b_n=[[2, 0, 0], [0, 1, 0], [0, 0, 1]])),
        2,
        "not a rotation matrix",
    ),
    "radar missing": (lambda d: (d / "radar.csv").unlink(), 1, "never arrived"),
    "radar header only": (
        _rewrite("radar.csv", lambda t: t.splitlines()[0] + "\n"),
        1,
        "never arrived",
    ),
    "moving during static coarse": (
        _json(lambda m: m.pop("initial_nav")),
        2,
        "needs the car at rest",
    ),
}


@pytest.mark.parametrize("case", sorted(LOG_DEFECTS))
def test_bad_log_gives_one_clear_line(
    case: str, good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    damage, status, text = LOG_DEFECTS[case]
    log = tmp_path / "log"
    shutil.copytree(good_log, log)
    damage(log)
    if case == "moving during static coarse":
        # without initial_nav the log asks for a static coarse alignment over its first
        # seconds, but the car accelerates from t = 0
        _json(lambda m: m.update(coarse_s=3.0))(log)
    code = _align(log, tmp_path / "out")
    err = capsys.readouterr().err
    assert code == status, err
    assert text in err, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out" / "summary.json").exists() or status == 1


def test_truth_without_simulator_columns_and_log_without_metadata_align(
    good_log: Path, tmp_path: Path
) -> None:
    # a navigation log: truth.csv with t, position, velocity, attitude only; no log.json
    log = tmp_path / "log"
    shutil.copytree(good_log, log)
    lines = (log / "truth.csv").read_text().splitlines()
    cols = lines[0].split(",")[:11]
    (log / "truth.csv").write_text(
        "\n".join(",".join(r.split(",")[:11]) for r in [",".join(cols)] + lines[1:]) + "\n"
    )
    code = _align(log, tmp_path / "with-meta")
    assert code == 0
    summary = json.loads((tmp_path / "with-meta" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["misalignment_error_arcmin"]["east"] is not None


def test_log_without_log_json_uses_defaults_and_says_so(
    good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "log"
    shutil.copytree(good_log, log)
    (log / "log.json").unlink()
    code = _align(log, tmp_path / "out")
    out, err = capsys.readouterr()
    # no initial_nav: the static coarse alignment over the default 30 s cannot be done on
    # a 6 s log that moves from the start; the message says what to give instead
    assert code == 2 and "initial_nav" in err and "Traceback" not in err


SCENARIO_DEFECTS = {
    "nan without range": (
        "[alignment]\ninitial_attitude_error_deg = [nan, 1.0, 1.0]\n",
        "alignment.initial_attitude_error_deg.0",
    ),
    "inf lever arm": (
        "[sensors.imu]\nlever_arm_m = [inf, 1.35, 0.3]\n",
        "sensors.imu.lever_arm_m.0",
    ),
    "out of range": ("duration_s = -4", "duration_s"),
}


@pytest.mark.parametrize("case", sorted(SCENARIO_DEFECTS))
def test_bad_scenario_names_the_field(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra, field = SCENARIO_DEFECTS[case]
    text = (ROOT / "assets" / "scenarios" / "smoke.toml").read_text()
    path = tmp_path / "bad.toml"
    if extra.startswith("["):
        text += "\n" + extra
    else:
        text = text.replace("duration_s = 30.0", extra)
    path.write_text(text)
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and field in err and "Traceback" not in err, err


def test_binary_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(b"\xff\xfe\x00garbage")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "not a text file" in err and "Traceback" not in err


OUT_DEFECTS = {
    "out is a file": (lambda p: p.write_text("x"), "a file, not a folder"),
    "out under a file": (lambda p: p.parent.joinpath("f").write_text("x"), "cannot write there"),
    "out holds a user's files": (
        lambda p: (p.mkdir(), (p / "notes.txt").write_text("mine")),
        "not empty and not a previous run",
    ),
}


@pytest.mark.parametrize("case", sorted(OUT_DEFECTS))
def test_bad_output_folder_is_refused(
    case: str, good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make, text = OUT_DEFECTS[case]
    out = tmp_path / "out"
    make(out)
    if case == "out under a file":
        out = tmp_path / "f" / "out"
    code = _align(good_log, out)
    err = capsys.readouterr().err
    assert code == 2 and text in err and "Traceback" not in err, err


def test_a_previous_run_is_replaced_whole(good_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert _align(good_log, out) == 0
    (out / "old_figure.png").write_bytes(b"from an older run")
    assert (out / MARKER).exists()
    assert _align(good_log, out) == 0
    assert not (out / "old_figure.png").exists()
    # a failed run leaves no valid-looking summary from before
    (good_bad := tmp_path / "bad").mkdir()
    shutil.copytree(good_log, good_bad, dirs_exist_ok=True)
    (good_bad / "radar.csv").unlink()
    assert _align(good_bad, out) == 1
    assert not (out / "summary.json").exists()


def test_output_piped_into_head_ends_quietly(tmp_path: Path) -> None:
    proc = subprocess.run(
        f"{sys.executable} -m vehiclesim.cli list --long | head -1",
        shell=True,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.count("\n") == 1


def test_absurd_imu_value_and_too_long_gap_in_a_log(
    good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "absurd"
    shutil.copytree(good_log, log)
    (log / "imu.csv").write_text(_cell(300, "1e300")((log / "imu.csv").read_text()))
    assert _align(log, tmp_path / "o1") == 0
    summary = json.loads((tmp_path / "o1" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["sensor_fault_kinds"]["imu_range"] == 1
    capsys.readouterr()
    gap = tmp_path / "gap"
    shutil.copytree(good_log, gap)
    rows = (gap / "imu.csv").read_text().splitlines(keepends=True)
    (gap / "imu.csv").write_text("".join(rows[:400] + rows[800:]))  # a 2 s gap
    code = _align(gap, tmp_path / "o2")
    err = capsys.readouterr().err
    assert code == 2 and "IMU gap of" in err and "Traceback" not in err, err


def test_a_log_setting_may_be_null_only_where_null_means_off() -> None:
    assert config_from_log({"aligner_config": {"nhc_lockout_s": None}}, {}).nhc_lockout_s is None
    assert config_from_log({"aligner_config": {"nhc_lockout_s": 8.0}}, {}).nhc_lockout_s == 8.0
    with pytest.raises(LogFormatError, match=r"aligner_config.nhc_lockout_s = -1"):
        config_from_log({"aligner_config": {"nhc_lockout_s": -1}}, {})
    with pytest.raises(LogFormatError, match=r"aligner_config.speed_noise = None"):
        config_from_log({"aligner_config": {"speed_noise": None}}, {})
