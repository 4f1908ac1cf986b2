#!/usr/bin/env bash
# The project's one test command (README, .ci/run): formatting, lints, then every test in
# release mode (the tests run simulations, and a release build is built once and reused), then
# the pymavlink and MAVProxy tests of tests/pymavlink against that release binary, in a Python
# virtual environment .venv with the pinned versions of tests/pymavlink/requirements.txt
# (created on first use, reinstalled only when the requirements change).
set -euo pipefail
cd "$(dirname "$0")"

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, warnings are errors)"
cargo clippy --release --all-targets -- -D warnings
echo "== cargo test --release"
cargo test --release
echo "== the criterion benches, each run once as a test (cargo test --release --benches)"
cargo test --release --benches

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
