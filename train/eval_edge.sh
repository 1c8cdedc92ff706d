#!/usr/bin/env bash
# Issue 17's measurement of a training run against the targets: exports the run's best.pt
# to int8 (calibrated on 2,000 windows of 7days1-4 train, as m4-all) and evaluates it with
# `trajaird eval` (the int8 model as the daemon runs it, K = 5, stride 1) on 7days1-3 test,
# beside m4-all (the default before issue 17) in the same run. Prints, per split and model, the
# paper's reading (ade_km/fde_km) and ASCENT's (agent_min_ade_km/agent_min_fde_km), and
# writes the JSON to models/results/candidates/<run>-<split>.json.
#     bash train/eval_edge.sh edge-r-s0     (after cargo build --release -p trajaird)
# EXPORT_FLAGS adds export flags and TAG names the result files <run><TAG>-<split>.json:
#     TAG=-q2 EXPORT_FLAGS="--tanh-range 3.5" bash train/eval_edge.sh edge-a-s2
set -euo pipefail
cd "$(dirname "$0")"
run=$1
D=${TRAJAIR_DATA:-../../shared/data/trajair}
BIN=${TRAJAIRD:-${CARGO_TARGET_DIR:-../target}/release/trajaird}
out=../models/results/candidates
mkdir -p "$out"
model="$out/$run${TAG:-}.tjq8"
PYTHONPATH=. nice .venv/bin/python -m trajair_train export --model "checkpoints/$run/best.pt" --out "$model" \
    --calib "$D"/7days{1,2,3,4}/train ${EXPORT_FLAGS:-} 2>&1 | tail -2
for s in 7days1 7days2 7days3; do
    for m in "$model" ../models/m4-all.tjq8; do
        name=$([ "$m" = ../models/m4-all.tjq8 ] && echo m4-all || echo "$run${TAG:-}")
        nice "$BIN" eval --model "$m" --data "$D/$s/test" --threads "${THREADS:-1}" 2>/dev/null > "$out/$name-$s.json"
        python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(f'{sys.argv[2]:8} {sys.argv[3]:12} paper {r[\"ade_km\"]:.3f}/{r[\"fde_km\"]:.3f}  ascent {r[\"agent_min_ade_km\"]:.3f}/{r[\"agent_min_fde_km\"]:.3f}')" "$out/$name-$s.json" "$s" "$name"
    done
done
