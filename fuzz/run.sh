#!/usr/bin/env bash
# Builds the fuzz targets on the stable toolchain and runs each for a bounded time from the
# committed seeds (fuzz/corpus/<target>/seed-*) and dictionary (fuzz/<target>.dict, if any),
# all at once (one process a target), with a fixed libFuzzer seed. A crash fails the script; the input that caused it is left in
# fuzz/artifacts/<target>/ (reproduce: fuzz/target/plain/<host>/release/<target> FILE).
#
# No cargo-fuzz is needed: the build passes the instrumentation flags `cargo fuzz build
# --sanitizer none` passes (libFuzzer's coverage counters, compare tracing, debug assertions
# and overflow checks), minus its one codegen unit per crate, which costs build time on two
# cores. The fuzz crate itself is linted in the same build (clippy-driver as the workspace
# wrapper, warnings are errors), so it costs no second build.
#
# Usage: fuzz/run.sh [SECONDS_PER_TARGET [TARGET...]]   (default 20 s, every target)
set -euo pipefail
cd "$(dirname "$0")"

secs="${1:-20}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(gcs_inbound vehicle_inbound signing dataflash json_packet)
fi
host="$(rustc -vV | sed -n 's/^host: //p')"
dir=target/plain
flags=(
    -Cpasses=sancov-module
    -Cllvm-args=-sanitizer-coverage-level=4
    -Cllvm-args=-sanitizer-coverage-inline-8bit-counters
    -Cllvm-args=-sanitizer-coverage-pc-table
    -Cllvm-args=-sanitizer-coverage-trace-compares
    -Cllvm-args=-sanitizer-coverage-stack-depth
    -Cllvm-args=-simplifycfg-branch-fold-threshold=0
    --cfg fuzzing
    -Cdebug-assertions
    -Dwarnings
)
# --target keeps the flags off build scripts and proc macros, as cargo-fuzz does.
RUSTFLAGS="${flags[*]}" RUSTC_WORKSPACE_WRAPPER="$(command -v clippy-driver)" \
    cargo build --release --locked --target "$host" --target-dir "$dir" --bins

pids=()
for t in "${targets[@]}"; do
    corpus="$dir/corpus/$t"
    rm -rf "$corpus"
    mkdir -p "$corpus" "artifacts/$t"
    dict=()
    if [ -f "$t.dict" ]; then
        dict=(-dict="$t.dict")
    fi
    # New inputs go to the first directory (thrown away); the seeds are only read.
    "$dir/$host/release/$t" -max_total_time="$secs" -seed=1 -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 -artifact_prefix="artifacts/$t/" "${dict[@]}" "$corpus" "corpus/$t" \
        >"$dir/$t.log" 2>&1 &
    pids+=($!)
done
failed=0
for i in "${!targets[@]}"; do
    t="${targets[$i]}"
    if wait "${pids[$i]}"; then
        done_line="$(grep -E '^#[0-9]+[[:space:]]+DONE' "$dir/$t.log" | tail -1 || true)"
        execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$dir/$t.log")"
        rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$dir/$t.log")"
        echo "$t: $execs executions in $secs s ($rate/s), no crash; $(echo "$done_line" | grep -o 'cov: [0-9]* ft: [0-9]* corp: [0-9]*/[0-9a-zA-Z]*' || true)"
    else
        echo "$t: FAILED (the input is in fuzz/artifacts/$t/); the end of its log:"
        tail -40 "$dir/$t.log"
        failed=1
    fi
done
exit "$failed"
