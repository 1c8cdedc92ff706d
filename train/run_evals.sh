#!/usr/bin/env bash
# Copies the selected checkpoints (runs/*/best.pt) to models/, exports each to .tjq8 (int8,
# calibrated on its own train part), and evaluates float + int8 on 7days1-3 test (stride 1,
# every window, best of 5). Writes models/results/models-<split>.json.
# Usage: bash train/run_evals.sh export|eval <split>
set -euo pipefail
cd "$(dirname "$0")"
D=${TRAJAIR_DATA:-../../shared/data/trajair}
M=../models
py() { nice .venv/bin/python -m trajair_train "$@"; }
case "$1" in
export)
    for s in 7days1 7days2 7days3 7days4; do
        cp "runs/m4-$s/best.pt" "$M/m4-$s.pt"
        py export --model "$M/m4-$s.pt" --out "$M/m4-$s.tjq8" --calib "$D/$s/train"
    done
    cp runs/m4-all/best.pt "$M/m4-all.pt"
    py export --model "$M/m4-all.pt" --out "$M/m4-all.tjq8" --calib "$D"/7days{1,2,3,4}/train \
        --golden "$M/m4-all.golden.json"
    if [ -f runs/paper-7days1/best.pt ]; then
        cp runs/paper-7days1/best.pt "$M/paper-7days1.pt"
        py export --model "$M/paper-7days1.pt" --out "$M/paper-7days1.tjq8" --calib "$D/7days1/train" \
            --golden "$M/paper-7days1.golden.json"
    fi
    ;;
eval)
    s=$2
    models=("$M/m4-$s.pt" "$M/m4-all.pt")
    int8=("$M/m4-$s.tjq8" "$M/m4-all.tjq8")
    py eval --test "$D/$s/test" --model "${models[@]}" --int8 "${int8[@]}" --json "$M/results/models-$s.json" > /dev/null
    ;;
paper)
    py eval --test "$D/7days1/test" --model "$M/paper-7days1.pt" --json "$M/results/paper-7days1-float.json" > /dev/null
    ;;
esac
