#!/usr/bin/env bash
# The live page in headless Chromium (Debian's package, .ci/install.d/50-chromium.sh):
# loads the page the daemon serves with known aircraft, checks in the DOM that aircraft and
# predicted tracks are drawn; then a second field (two runways, mixed pattern sides) at
# desktop and phone sizes: field named, every runway end labelled, no label overlapping
# another, map text >= 11 CSS px on the phone; and an alerted pair (its line and label drawn).
# Screenshots kept in target/ci-artifacts/.
set -euo pipefail
cd "$(dirname "$0")/../.."
command -v chromium >/dev/null || { echo "chromium missing: run .ci/install.d/50-chromium.sh" >&2; exit 1; }
mkdir -p target/ci-artifacts
out=$(cargo test --release -p trajaird --lib browser_ -- --ignored --test-threads=1 2>&1) || { echo "$out"; exit 1; }
echo "$out" | grep -E "^test |test result"
# A filter that matches nothing passes: make sure the browser test really ran.
for t in browser_draws_known_aircraft_and_their_predicted_tracks browser_draws_a_second_field_with_labels_apart_on_desktop_and_phone browser_draws_an_alerted_pair_with_its_level_probability_and_time_to_loss; do
  echo "$out" | grep -q "$t ... ok" || { echo "the browser test $t did not run"; exit 1; }
done
for png in page-known-aircraft page-degraded page-site-desktop page-site-phone page-site-phone-3x page-alert; do
  test -s "target/ci-artifacts/$png.png" || { echo "screenshot $png.png missing"; exit 1; }
done
ls -l target/ci-artifacts/*.png
