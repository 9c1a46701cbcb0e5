#!/usr/bin/env bash
# Lint and format check with the venv's ruff (rules and limits: pyproject.toml [tool.ruff]).
# Reports only, changes nothing; exit status non-zero if either check finds something.
# Needs .venv (bash scripts/setup.sh installs ruff with the dev extras).
set -uo pipefail
cd "$(dirname "$0")/.."
ruff=.venv/bin/ruff
if [[ ! -x "$ruff" ]]; then
    echo "lint.sh: $ruff not found; run: bash scripts/setup.sh" >&2
    exit 2
fi
status=0
"$ruff" check . || status=1
"$ruff" format --check . || status=1
exit "$status"
