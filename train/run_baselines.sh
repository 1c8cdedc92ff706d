#!/usr/bin/env bash
# Constant-velocity and nearest-neighbour baselines on 7days1-3 test (stride 1, every window),
# NN searched over the split's whole train part (stride 1). Writes models/results/baselines-*.json.
set -euo pipefail
cd "$(dirname "$0")"
D=${TRAJAIR_DATA:-../../shared/data/trajair}
for s in 7days1 7days2 7days3; do
    nice .venv/bin/python -m trajair_train eval --test "$D/$s/test" --nn-train "$D/$s/train" \
        --json "../models/results/baselines-$s.json" > /dev/null
done
