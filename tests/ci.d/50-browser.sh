#!/usr/bin/env bash
# The live page in headless Chromium (Debian's package, .ci/install.d/50-chromium.sh):
# loads the page the daemon serves with known aircraft, checks in the DOM that aircraft and
# predicted tracks are drawn, and keeps screenshots in target/ci-artifacts/.
set -euo pipefail
cd "$(dirname "$0")/../.."
command -v chromium >/dev/null || { echo "chromium missing: run .ci/install.d/50-chromium.sh" >&2; exit 1; }
mkdir -p target/ci-artifacts
out=$(cargo test --release -p trajaird --lib browser_ -- --ignored --test-threads=1 2>&1) || { echo "$out"; exit 1; }
echo "$out" | grep -E "^test |test result"
# A filter that matches nothing passes: make sure the browser test really ran.
echo "$out" | grep -q "browser_draws_known_aircraft_and_their_predicted_tracks ... ok" || { echo "the browser test did not run"; exit 1; }
ls -l target/ci-artifacts/*.png
