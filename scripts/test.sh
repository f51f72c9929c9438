#!/usr/bin/env bash
# The README's test command: every Rust test, then the Python package's suite, then the browser test of
# `metaii serve` (scripts/browser_test.sh: headless Chromium, installed if missing, and a bounded load test). The package is built from
# source by `pip install ./crates/metaii-py` (maturin, as a user installs it) into a virtual environment of its
# own (target/py-venv, or $METAII_VENV), with numpy, pytest and the test-only packages: Pillow (PNG reader),
# xarray, matplotlib (the example), pandas and pyarrow (the sweep's Parquet), Ray (the sweep's executor), gdstk and
# KLayout (the GDSII readers of `metaii gds`'s tests).
# Writes nothing outside target/ and temporary directories.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo test --workspace --release"
cargo test --workspace --release
# The CLI the Python results are compared with (the test run above built it; this is a no-op then).
cargo build --release -p metaii
venv="${METAII_VENV:-target/py-venv}"
command -v python3 >/dev/null || { echo "test: python3 not found (CPython 3.9 or later is needed for the Python package)" >&2; exit 1; }
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
echo "== pip install ./crates/metaii-py (into $venv)"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "maturin>=1.9.4,<2" "numpy>=1.21" pytest pillow xarray matplotlib pandas pyarrow ray gdstk klayout
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps ./crates/metaii-py
echo "== pytest crates/metaii-py/tests"
METAII_BIN="$PWD/target/release/metaii" "$venv/bin/python" -m pytest -q crates/metaii-py/tests
echo "== an independent numpy RCWA against metaii's (scripts/numpy_rcwa.py --check)"
"$venv/bin/python" scripts/numpy_rcwa.py --check
echo "== browser test of metaii serve (scripts/browser_test.sh)"
bash scripts/browser_test.sh
