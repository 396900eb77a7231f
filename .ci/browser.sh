#!/usr/bin/env bash
# The web page in a real browser: Debian's chromium, headless, driven by playwright-core
# (pinned in tests/browser/package-lock.json), against the real server BINARY on loopback.
# Installs chromium and the npm packages if missing. Screenshots go to target/browser-shots
# (PEDNAV_SHOTS to change). Usage: .ci/browser.sh BINARY [TEST_FILE…]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:?usage: .ci/browser.sh PEDNAV_BINARY [test files]}")
shift
if ! command -v chromium >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
cd tests/browser
[ -d node_modules/playwright-core ] || npm ci --no-audit --no-fund --silent
export PEDNAV_BIN=$bin CHROMIUM=${CHROMIUM:-$(command -v chromium)}
if [ $# -eq 0 ]; then set -- *.test.js; fi
node --test --test-concurrency=1 "$@"
