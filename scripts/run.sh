#!/usr/bin/env bash
# Set up the environment and run the default scenario (trajectory 1) end to end:
# writes out/trajectory1/{recording.rrd,summary.json,*.csv,*.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/vehiclesim run "${1:-trajectory1}" --out "out/${1:-trajectory1}" "${@:2}"
