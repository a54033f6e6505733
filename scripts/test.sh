#!/usr/bin/env bash
# The one test command (README, CI): formatting, lints, every Rust test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
# The reproduction must run end to end and no row may diverge (exit code 1 if one does).
cargo run --release --locked -q -p autopilot -- repro > /dev/null
echo "all tests passed"
