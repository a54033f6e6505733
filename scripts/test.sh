#!/usr/bin/env bash
# The one test command (README, CI): formatting, lints, every Rust test, smoke runs.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The cores build without the MAVLink shells (no mavlink in the plant or controllers).
cargo build --locked -q -p sitl --no-default-features --lib
cargo build --locked -q -p autopilot --no-default-features --lib
# Unit, integration and two-process tests (they spawn the workspace's binaries).
# cargo-nextest (on the machine image) runs test binaries side by side: most
# ground-station tests fly at real time and wait, so three at once roughly
# halves the wall time on 2 cores; plain `cargo test` where it is missing.
if command -v cargo-nextest >/dev/null 2>&1; then
  cargo nextest run --workspace --locked --test-threads 3 --no-fail-fast --failure-output final
  cargo test --workspace --locked --doc
else
  cargo test --workspace --locked
fi
# The reproduction must run end to end and no row may diverge (exit code 1 if one does),
# and a release two-process flight must land (exit code 0).
cargo build --release --locked -q
target/release/autopilot repro > /dev/null
target/release/autopilot fly mission/missions/table6-setpoint.toml --log-root target/smoke-logs > /dev/null
# Ground-station tests in Python (pymavlink, tests/python) against the release vehicle.
# One command per line: under `set -e` a failure inside an `a && b` list does not stop
# the script, so a failed venv would have skipped the Python tests and still passed.
scripts/venv.sh
scripts/python_pkg.sh
.venv/bin/pytest -q -n 2 tests/python
echo "all tests passed"
