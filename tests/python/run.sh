#!/usr/bin/env bash
# Test the Python package in python/ against the shearbox binary.
#
# Usage: tests/python/run.sh [BINARY]   (from anywhere; BINARY defaults to target/release/shearbox)
#
# Makes a virtual environment under target/python-venv, installs ./python and pytest into it,
# writes a small log (states and collisions), its CSV export, and a 2-point DSMC sweep with the
# binary under target/python-test, and runs pytest on python/tests/ with their paths in
# SHEARBOX_LOG, SHEARBOX_STATES_CSV, SHEARBOX_RUN_DIR and SHEARBOX_SWEEP_DIR.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
bin="${1:-target/release/shearbox}"
case "$bin" in /*) ;; *) bin="$root/$bin" ;; esac
if [ ! -x "$bin" ]; then
    echo "tests/python/run.sh: no shearbox binary at $bin (build it with cargo build --release)" >&2
    exit 2
fi
python="${PYTHON:-python3}"
venv="$root/target/python-venv"
work="$root/target/python-test"

rm -rf "$venv" "$work"
"$python" -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check ./python pytest
mkdir -p "$work"

"$bin" run scenarios/quickstart.ron --out "$work/run" --set particles=200 --set measure=5.0 \
    --mcap "$work/run.mcap" --state-every 100 --collisions --quiet
"$bin" replay "$work/run.mcap" --export "$work/states.csv"
cat > "$work/sweep.ron" <<'RON'
Sweep(
    base: (method: DSMC, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1,
           warmup: 1.0, measure: 2.0),
    points: [{ "drag_time": 5.0 }, { "drag_time": 10.0 }],
)
RON
"$bin" sweep "$work/sweep.ron" --out "$work/sweep" --figures "$work/sweep-figures" --quiet

export SHEARBOX_LOG="$work/run.mcap"
export SHEARBOX_STATES_CSV="$work/states.csv"
export SHEARBOX_RUN_DIR="$work/run"
export SHEARBOX_SWEEP_DIR="$work/sweep"
# Run from outside the source tree so that the installed package is the one tested.
cd "$work"
"$venv/bin/python" -m pytest -q -p no:cacheprovider "$root/python/tests"
