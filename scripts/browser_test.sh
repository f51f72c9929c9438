#!/usr/bin/env bash
# The browser test of `metaii serve` (part of the README's test command, scripts/test.sh), or with `--bench`
# the page's latency per control (docs/serve.md). Headless Debian Chromium, driven by playwright-core from npm
# (no browser download): installs the `chromium` package if it is missing (root: apt-get; else sudo), and
# playwright-core into target/serve-browser (npm ci from the committed lock file). Needs target/release/metaii.
# Screenshots, latency.json and load.json go to target/serve-test ($METAII_SERVE_TEST_OUT).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null; then
  echo "== installing Debian's chromium (for the browser test)"
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get update -q >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q chromium >/dev/null
fi
command -v node >/dev/null && command -v npm >/dev/null || { echo "browser test: node and npm are needed (Node.js 18 or later)" >&2; exit 1; }
work=target/serve-browser
mkdir -p "$work"
cp crates/metaii-serve/browser/package.json crates/metaii-serve/browser/package-lock.json crates/metaii-serve/browser/serve.test.mjs "$work/"
(cd "$work" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
export METAII_BIN="${METAII_BIN:-$PWD/target/release/metaii}"
export METAII_SERVE_TEST_OUT="${METAII_SERVE_TEST_OUT:-$PWD/target/serve-test}"
node "$work/serve.test.mjs" "$@"
