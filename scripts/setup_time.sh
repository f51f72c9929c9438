#!/usr/bin/env bash
# The newcomer's set-up time: a fresh clone of COMMIT (default HEAD) into a temporary folder, with an empty
# target folder, then the README's two commands in order, each timed. Prints the CPU model and both times.
#   bash scripts/setup_time.sh [COMMIT] [TEST_COMMAND]
# TEST_COMMAND defaults to the README's (`bash scripts/test.sh`); pass `cargo test --workspace --release` or `cargo test --workspace` for
# earlier commits. Needs the network for crates cargo has not cached and for the Python packages.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
commit="${1:-HEAD}"
test_cmd="${2:-bash scripts/test.sh}"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
git clone -q "$repo" "$dir/metaii"
cd "$dir/metaii"
git checkout -q "$commit"
unset CARGO_TARGET_DIR
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores"
echo "commit: $(git rev-parse --short HEAD)"
t0=$(date +%s)
cargo run --release -q -p metaii -- demo --out "$dir/demo" > "$dir/demo.log" 2>&1 || { tail -5 "$dir/demo.log"; exit 1; }
t1=$(date +%s)
$test_cmd > "$dir/test.log" 2>&1 || { grep -E "FAILED|panicked" "$dir/test.log" | head; tail -5 "$dir/test.log"; exit 1; }
t2=$(date +%s)
echo "demo (cargo run --release -p metaii -- demo): $((t1 - t0)) s"
echo "tests ($test_cmd): $((t2 - t1)) s"
echo "both: $((t2 - t0)) s"
grep -E "^test result" "$dir/test.log" | awk '{p+=$4; f+=$6} END {print "tests passed: " p ", failed: " f}'
