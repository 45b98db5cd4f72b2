#!/usr/bin/env bash
# Every test of the project, from a fresh clone: Rust unit and integration
# tests, then the end-to-end tests that drive the real `sitl` and
# `gcs-bridge` binaries with the real pymavlink, MAVSDK and MAVProxy over
# loopback.
#
# Usage: bash tests/run-all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

echo "== cargo test (release: the simulation tests sail for minutes of sim time)"
cargo test --workspace --release

echo "== build the binaries the end-to-end tests drive"
cargo build --release -p sitl -p mission -p gcs-bridge --bins

echo "== python environment for the end-to-end tests"
venv="$root/.venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
# MAVProxy's full dependency set is ~300 MB (opencv, wx); its console-less
# mode needs only pyserial and numpy, installed by requirements.txt.
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps MAVProxy==1.8.75

echo "== end-to-end tests"
export SITL_BIN="$root/target/release/sitl"
export MISSION_BIN="$root/target/release/mission"
export BRIDGE_BIN="$root/target/release/gcs-bridge"
set +e
"$venv/bin/python" -m pytest -q tests
rc=$?
set -e
# pytest's exit code 5 means "no tests collected": that is a failure here.
exit $rc
