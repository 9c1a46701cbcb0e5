"""The README works as written: every command in its bash blocks names a program that
exists, reads only folders an earlier command wrote, and runs (short durations).

Not executed here: ``bash scripts/setup.sh`` and ``bash scripts/test.sh`` (this suite
runs in the venv the first made, from the second), ``bash scripts/run.sh`` (it changes
into the clone and writes ``out/`` there: its own command, ``vehiclesim run trajectory1
--out out/trajectory1``, runs in a temporary folder instead), the viewer (no display:
``rerun --version`` runs and the recording it names reads back), and the heavy campaign
scripts (the ``--help`` of those with options runs).
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
RUN_SH_WRITES = (
    "out/trajectory1"  # scripts/run.sh: vehiclesim run trajectory1 --out out/trajectory1
)
SHORT_S = "5"  # simulated seconds for each README run here


def readme_commands() -> list[list[str]]:
    """The commands of the README's ```bash blocks as argument lists, in order
    (continuation lines joined, comments dropped)."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    commands = []
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            args = shlex.split(line, comments=True)
            if args:
                commands.append(args)
    return commands


def _program(args: list[str]) -> Path:
    """The file a command runs: the script for bash and python, else the executable."""
    if args[0] == "bash" or args[0].endswith("/python"):
        return ROOT / args[1]
    return ROOT / args[0]


def _reads_writes(args: list[str]) -> tuple[list[str], list[str]]:
    """(folders read, folders written) by a README command."""
    name = Path(args[0]).name
    if args[:2] == ["bash", "scripts/run.sh"]:
        return [], [RUN_SH_WRITES]
    out = [args[i + 1] for i, a in enumerate(args[:-1]) if a in ("--out", "--root")]
    positional = [a for i, a in enumerate(args[2:], 2) if args[i - 1] not in ("--out", "--seed")]
    if name == "vehiclesim" and args[1] in ("report", "align"):
        return [a for a in positional if not a.startswith("-")], out
    if name == "rerun":
        return [str(Path(args[1]).parent)], []
    return [], out


def test_every_readme_command_names_a_program_that_exists() -> None:
    commands = readme_commands()
    assert len(commands) >= 15  # the blocks were found
    for args in commands:
        assert args[0] in ("bash",) or args[0].startswith(".venv/bin/"), args
        assert _program(args).is_file(), f"README: {' '.join(args)}: no {_program(args)}"


def test_readme_reads_only_folders_an_earlier_command_wrote() -> None:
    written: set[str] = set()
    for args in readme_commands():
        reads, writes = _reads_writes(args)
        for folder in reads:
            assert folder in written, (
                f"README: {' '.join(args)} reads {folder}: no command wrote it"
            )
        written.update(writes)
    assert {"out/t2", RUN_SH_WRITES} <= written


def _as_run_here(args: list[str]) -> list[str]:
    """The README command with the venv's programs by absolute path and runs shortened."""
    if args[:2] == ["bash", "scripts/run.sh"]:
        args = [".venv/bin/vehiclesim", "run", "trajectory1", "--out", RUN_SH_WRITES]
    cmd = [str(ROOT / args[0]), *args[1:]]
    if Path(args[0]).name == "vehiclesim" and args[1] == "run":
        cmd += ["--duration", SHORT_S]
    if Path(args[0]).name == "vehiclesim" and args[1] == "campaign":
        cmd += ["--duration", "3", "--seeds", "1", "--workers", "1", "--no-progress"]
    return cmd


@pytest.mark.slow
def test_readme_commands_run_as_written(tmp_path: Path) -> None:
    import rerun.chunk as rrc

    ran = 0
    for args in readme_commands():
        name = Path(args[0]).name
        if args[0] == "bash" and args[1] != "scripts/run.sh":
            continue  # setup.sh, test.sh: see the module docstring
        if name == "python":  # campaign and check scripts: those with options answer --help
            if "argparse" not in (ROOT / args[1]).read_text(encoding="utf-8"):
                continue
            cmd = [sys.executable, str(ROOT / args[1]), "--help"]
        elif name == "rerun":
            cmd = [str(ROOT / args[0]), "--version"]
            rrc.RrdReader(tmp_path / args[1]).stream().collect()  # the file it opens reads
        else:
            cmd = _as_run_here(args)
        res = subprocess.run(
            cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False
        )
        assert res.returncode == 0, f"README: {' '.join(args)}: exit {res.returncode}\n{res.stderr}"
        assert "Traceback" not in res.stderr, res.stderr
        ran += 1
    assert ran >= 13
    assert (tmp_path / "out/compare/misalignment_error.png").exists()
    assert (tmp_path / "out/t2-replay/summary.json").exists()
