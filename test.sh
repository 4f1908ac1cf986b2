#!/usr/bin/env bash
# The project's one test command (README, .ci/run): formatting, lints, then every test of
# the workspace's two crates in release mode (the tests run simulations, and a release build
# is built once and reused), the cargo fuzz targets of fuzz/ for a bounded time, then the pymavlink and MAVProxy tests of
# tests/pymavlink against that release binary, in a Python virtual environment .venv with the
# pinned versions of tests/pymavlink/requirements.txt (created on first use, reinstalled only
# when the requirements change).
set -euo pipefail
cd "$(dirname "$0")"

echo "== cargo fmt --check (the crate and the fuzz crate)"
cargo fmt --all -- --check
cargo fmt --all --manifest-path fuzz/Cargo.toml -- --check
echo "== cargo clippy (both crates, all targets, warnings are errors)"
cargo clippy --release --workspace --all-targets -- -D warnings
echo "== cargo test --release (both crates: sailmpc-core and sailmpc)"
cargo test --release --workspace
echo "== the criterion benches, each run once as a test (cargo test --release --benches)"
cargo test --release --benches
# The fuzz crate is a workspace of its own (fuzz/Cargo.toml): built here, on stable, with
# libFuzzer's instrumentation and clippy, then each target run at once for a fixed time.
FUZZ_SECONDS=20
echo "== cargo fuzz targets (fuzz/run.sh: build, then each target $FUZZ_SECONDS s, seed 1)"
fuzz/run.sh "$FUZZ_SECONDS"

echo "== pymavlink and MAVProxy tests (tests/pymavlink)"
VENV=.venv
REQ=tests/pymavlink/requirements.txt
STAMP="$VENV/.requirements.sha256"
PYTHON="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
    echo "creating $VENV with $("$PYTHON" --version)"
    "$PYTHON" -m venv "$VENV"
fi
want="$(sha256sum "$REQ" | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$want" ]; then
    echo "installing $REQ into $VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQ"
    echo "$want" >"$STAMP"
fi
# cargo test --release built the binary the tests start (tests/pymavlink/conftest.py).
export SAILMPC_BIN="$PWD/target/release/sailmpc"
test -x "$SAILMPC_BIN" || { echo "$SAILMPC_BIN missing"; exit 1; }
# Every network wait in the tests is bounded; this bounds the whole run as well.
timeout 600 "$VENV/bin/python" -m pytest tests/pymavlink -q -x
