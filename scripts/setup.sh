#!/usr/bin/env bash
# Create .venv and install the project with its test extras. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[dev]'
# the project's own bytecode, as pip compiles an installed package's: an editable install
# leaves it to the first import, and where PYTHONDONTWRITEBYTECODE is set (containers
# often set it) every process compiled them again (import vehiclesim.pipeline: 0.97 s of
# CPU without, 0.82 s with, medians of 5). A module edited later is recompiled on import.
.venv/bin/python -m compileall -q align compiled vehiclesim
