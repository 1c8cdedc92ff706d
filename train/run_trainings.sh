#!/usr/bin/env bash
# The trainings behind the committed models (models/README.md): two queues of one thread each,
# run in the background with `nice`. Usage: bash train/run_trainings.sh A|B
set -euo pipefail
cd "$(dirname "$0")"
D=${TRAJAIR_DATA:-../../shared/data/trajair}
fit() { nice .venv/bin/python -m trajair_train fit --config m4 --threads 1 --seed 0 "$@"; }
case "$1" in
A)
    fit --train "$D/7days1/train" --out runs/m4-7days1 --stride 2 --epochs 8 --time-budget 40 --val-stride 4 --resume
    fit --train "$D/7days4/train" --out runs/m4-7days4 --stride 2 --epochs 8 --time-budget 20 --val-stride 4 --resume
    ;;
B)
    fit --train "$D"/7days{1,2,3,4}/train --out runs/m4-all --stride 4 --epochs 6 --time-budget 38 --val-stride 4 --resume
    fit --train "$D/7days2/train" --out runs/m4-7days2 --stride 2 --epochs 8 --time-budget 14 --val-stride 4 --resume
    fit --train "$D/7days3/train" --out runs/m4-7days3 --stride 2 --epochs 8 --time-budget 14 --val-stride 4 --resume
    ;;
esac
# Queue C: the paper configuration (reference TrajAirNet, CVAE), as far as time allows.
if [ "$1" = C ]; then
    nice .venv/bin/python -m trajair_train fit --config paper --threads 1 --seed 0 --train "$D/7days1/train" \
        --out runs/paper-7days1 --stride 10 --epochs 4 --batch 16 --time-budget 55 --val-stride 2 --resume
fi
