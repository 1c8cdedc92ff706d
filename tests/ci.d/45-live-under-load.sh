#!/usr/bin/env bash
# Issue 11: the live path is a function of the stored data alone. The HIL prediction tests
# run again with other work on the machine (two busy processes per core and a writer doing
# fsync'd writes, daemon/tests/hil_support Load) at 5x and at 20x: every live prediction and
# score must still equal `trajaird eval --db`'s, bit for bit.
set -euo pipefail
cd "$(dirname "$0")/../.."
for speed in 5 20; do
    echo "-- predict_offline + predict_hil under load at ${speed}x"
    TRAJAIRD_TEST_LOAD=1 TRAJAIRD_TEST_SPEED=$speed \
        cargo test --release -p trajaird --test predict_offline --test predict_hil
done
