#!/usr/bin/env bash
# The FFT comparison of docs/benchmarks.md: `metaii bench fft` and scipy.fft / numpy.fft, interleaved in one
# run so both see the same machine load. Needs python3 with numpy and scipy (pip install numpy scipy); not
# part of CI. Usage: scripts/compare_fft.sh [rounds]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
cargo build --release -q -p metaii
for r in $(seq "$rounds"); do
  for n in 2048 4096; do
    for p in f64 f32; do
      ./target/release/metaii bench fft --size "$n" --precision "$p" --json | python3 -c "import json,sys; d=json.load(sys.stdin); print(f\"round $r metaii {d['size']} {d['precision']} median_s={d['median_s']:.4f} runs={d['runs']}\")"
      python3 scripts/scipy_fft.py "$n" "$p" "$r"
    done
  done
done
