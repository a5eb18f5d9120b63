#!/usr/bin/env bash
# Runs every fuzz target of bumpstop::fuzzing under libFuzzer (cargo fuzz, coverage-guided) for
# RUNS inputs each (default 10^6), its corpus seeded from the bench's own messages and files and
# from recordings of the simulator, and prints a table: inputs, crashes, timeouts (hangs), OOMs,
# peak RSS, seconds. A crash, timeout or OOM leaves its input in fuzz/artifacts/<target>/ and
# makes the exit status non-zero.
#
#   bash fuzz/run.sh [TARGET ...]      (after `bash .ci/setup`)
#   RUNS=10000 bash fuzz/run.sh mcap   (a shorter run)
#   MAX_TIME=300 bash fuzz/run.sh      (at most 300 s per target, however many inputs that is)
#
# Needs cargo-fuzz (installed from crates.io if missing) and a nightly toolchain where rustup has
# one; otherwise the stable toolchain with RUSTC_BOOTSTRAP=1 (libFuzzer's instrumentation flags).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
root=$(cd .. && pwd)
runs=${RUNS:-1000000}
max_time=${MAX_TIME:-0}
# Per input, a timeout (s) well above the slowest seen; memory far above the peak seen.
timeout_s=${TIMEOUT_S:-10}
rss_limit_mb=${RSS_LIMIT_MB:-2048}

if [ $# -gt 0 ]; then
    targets=("$@")
else
    targets=(cdr sample monitor mcap scenario suite csv baseline calibration serial)
fi

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    fuzz=(cargo +nightly fuzz)
else
    export RUSTC_BOOTSTRAP=1
    fuzz=(cargo fuzz)
fi
# The project's resolved versions, plus libFuzzer's crate.
[ -f Cargo.lock ] || cp "$root/Cargo.lock" Cargo.lock

# Seeds: the bench's own (examples/fuzz_seeds.rs), and real recordings and files.
(cd "$root" && cargo build --release --workspace --all-targets)
bumpstop="$root/target/release/bumpstop"
"$root/target/release/examples/fuzz_seeds" corpus
rm -f corpus/mcap/*.mcap
"$bumpstop" sim --scenario bump-20kmh --duration-s 0.1 --no-images --no-bus \
    --record corpus/mcap/imu-poses.mcap >/dev/null
"$bumpstop" sim --scenario road-b-20kmh --duration-s 0.2 --camera projected --no-bus \
    --record corpus/mcap/projected.mcap >/dev/null
cp "$root"/models/scenarios/*.toml corpus/scenario/
cp "$root"/bench/suites/*.toml corpus/suite/
"$bumpstop" simulate-linear --scenario road-b-20kmh -o corpus/csv/road-whole.csv >/dev/null
head -n 150 corpus/csv/road-whole.csv > corpus/csv/road.csv && rm corpus/csv/road-whole.csv
head -c 8000 "$root/bench/tests/data/identify-qr-failure.csv" > corpus/csv/qr-failure.csv

"${fuzz[@]}" build -O -s none

printf '%-9s %10s %7s %8s %5s %9s %8s\n' target inputs crashes timeouts ooms "peak RSS" seconds
status=0
for t in "${targets[@]}"; do
    log="artifacts/$t.log"
    mkdir -p "artifacts/$t"
    case $t in
        mcap|monitor) max_len=131072 ;;
        *) max_len=16384 ;;
    esac
    start=$(date +%s)
    set +e
    "${fuzz[@]}" run -O -s none "$t" "corpus/$t" -- -runs="$runs" -max_len="$max_len" \
        -timeout="$timeout_s" -rss_limit_mb="$rss_limit_mb" -max_total_time="$max_time" \
        -print_final_stats=1 \
        -artifact_prefix="artifacts/$t/" >"$log" 2>&1
    rc=$?
    set -e
    seconds=$(( $(date +%s) - start ))
    inputs=$(grep -ao 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
    rss=$(grep -ao 'stat::peak_rss_mb: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
    crashes=$(find "artifacts/$t" -name 'crash-*' | wc -l)
    timeouts=$(find "artifacts/$t" -name 'timeout-*' | wc -l)
    ooms=$(find "artifacts/$t" -name 'oom-*' | wc -l)
    printf '%-9s %10s %7s %8s %5s %6s MB %8s\n' "$t" "$inputs" "$crashes" "$timeouts" "$ooms" \
        "$rss" "$seconds"
    if [ "$rc" -ne 0 ] || [ $((crashes + timeouts + ooms)) -gt 0 ]; then
        echo "  $t: exit $rc; see $log and artifacts/$t/" >&2
        status=1
    fi
done
exit $status
