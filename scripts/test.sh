#!/usr/bin/env bash
# Set up the environment and run the test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# two workers, one test file each at a time (module fixtures are built once): the suite
# took 13 min on one core of a 2-core machine
exec .venv/bin/python -m pytest -q -n 2 --dist loadfile "$@"
