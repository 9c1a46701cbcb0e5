"""Run folders: a run writes into a folder that is empty, new, or holds a previous run of
this tool, which it replaces whole, so no file of an older run survives beside a newer
summary.

A run folder is marked by :data:`MARKER`, written first. Any other non-empty folder is
refused (it may hold a user's own files), as are a path that is a file, a folder that
cannot be written, and a folder that contains one of the run's inputs.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

MARKER = ".radar-align-run"


class OutputFolderError(ValueError):
    """An output folder the run must not write into; the message says why."""


def prepare_run_folder(out: str | Path, inputs: Sequence[str | Path] = ()) -> Path:
    """Make ``out`` an empty, marked run folder; see the module docstring."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{out}: a file, not a folder")
    resolved = out.resolve()
    for i in inputs:
        p = Path(i).resolve()
        if p == resolved or resolved in p.parents:
            raise OutputFolderError(f"{out}: holds the input {i}; write the results elsewhere")
    if out.is_dir() and any(out.iterdir()):
        if not _holds_a_run(out):
            raise OutputFolderError(
                f"{out}: not empty and not a previous run of this tool (no {MARKER}); "
                "give a new or empty folder"
            )
        shutil.rmtree(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / MARKER).write_text("a run folder of radar-align: replaced whole by the next run\n")
    except OSError as err:
        raise OutputFolderError(f"{out}: cannot write there ({err.strerror})") from None
    if not os.access(out, os.W_OK):
        raise OutputFolderError(f"{out}: cannot write there (permission denied)")
    return out


def _holds_a_run(folder: Path) -> bool:
    """The marker, or the alignment table every run of this tool writes (runs made before
    the marker existed)."""
    return (folder / MARKER).exists() or (folder / "alignment.csv").is_file()
