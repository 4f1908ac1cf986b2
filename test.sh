#!/usr/bin/env bash
# The project's one test command (README, .ci/run): formatting, lints, then every test in
# release mode (the tests run simulations, and a release build is built once and reused).
set -euo pipefail
cd "$(dirname "$0")"

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, warnings are errors)"
cargo clippy --release --all-targets -- -D warnings
echo "== cargo test --release"
cargo test --release
