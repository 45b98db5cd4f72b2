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
cargo build --release -p sitl -p mission -p gcs-bridge -p boat --bins

echo "== python environment for the end-to-end tests"
venv="$root/.venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
# MAVProxy's full dependency set is ~300 MB (opencv, wx); its console-less
# mode needs only pyserial and numpy, installed by requirements.txt.
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps MAVProxy==1.8.75

echo "== a headless browser for the survey report's page (tests/test_report.py)"
# Debian's chromium, driven by Playwright from PyPI (never `playwright install`).
if ! command -v chromium >/dev/null 2>&1; then
    if ! apt-get install -y --no-install-recommends chromium; then
        apt-get update && apt-get install -y --no-install-recommends chromium
    fi
fi

echo "== fuzz targets, a few seconds each (cargo-fuzz, nightly toolchain)"
# The committed seeds already ran in `cargo test` above (stable). Building
# the targets takes minutes on two cores; running all of them about a minute.
if cargo +nightly --version >/dev/null 2>&1; then
    command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
    cargo +nightly fuzz build -s none
    log=$(mktemp)
    for t in $(cargo +nightly fuzz list); do
        mkdir -p "fuzz/corpus/$t"
        if ! cargo +nightly fuzz run -s none "$t" "fuzz/corpus/$t" "fuzz/seeds/$t" -- \
            -max_total_time=6 -print_final_stats=1 >"$log" 2>&1; then
            tail -n 40 "$log"
            echo "fuzz target $t failed: the input is in fuzz/artifacts/$t/"
            exit 1
        fi
        echo "$t: $(grep -E '^#[0-9]+[[:space:]]+DONE' "$log" | tr -s '[:space:]' ' ')"
    done
    rm -f "$log"
else
    echo "no nightly toolchain (rustup toolchain install nightly): fuzz step skipped"
fi

echo "== end-to-end tests"
# Their boats write tlogs and reports under the temporary directory.
df -h . "${TMPDIR:-/tmp}" | sed 's/^/   /'
export SITL_BIN="$root/target/release/sitl"
export MISSION_BIN="$root/target/release/mission"
export BRIDGE_BIN="$root/target/release/gcs-bridge"
export AUTOPILOT_BIN="$root/target/release/autopilot"
set +e
# The report page test must find the browser installed above.
export FLEET_TESTS_REQUIRE_BROWSER=1
"$venv/bin/python" -m pytest -q tests
rc=$?
set -e
# pytest's exit code 5 means "no tests collected": that is a failure here.
exit $rc
