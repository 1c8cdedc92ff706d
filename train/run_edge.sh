#!/usr/bin/env bash
# Issue 17's long training, second configuration ("edge-r"): the `edge` model on all four
# train parts at stride 1, regularised (AdamW weight decay 0.02, 15 m of Gaussian noise on
# the observed positions) and annealed over 5 epochs instead of 16, because the first run
# (checkpoints/edge-s0, plain Adam, 16 epochs) was best at epoch 2 and overfit after it.
# One thread under nice, resumable across sessions. Start (or resume) it at the beginning of
# every session:
#     nohup bash train/run_edge.sh SEED >> train/checkpoints/edge-r-sSEED/progress.out 2>&1 &
# It checkpoints every 10 minutes and on SIGTERM; `--resume` continues exactly (same data
# order, noise draws, dropout masks, learning rate and optimizer state; tests/test_fit.py).
# The run lives in train/checkpoints/ (tracked: a session's checkout starts from what was
# committed, so the checkpoint, its log and the progress lines are committed as they are
# reached; the checkpoint is written by tmp + rename, so a commit never catches half of
# one). The validation split is fixed (--val-seed 0) so seeds and runs are compared on the
# same scenes.
set -euo pipefail
cd "$(dirname "$0")"
D=${TRAJAIR_DATA:-../../shared/data/trajair}
seed=${1:-0}
mkdir -p "checkpoints/edge-r-s$seed"
export PYTHONPATH=.
exec nice -n 15 .venv/bin/python -m trajair_train fit --config edge --threads 1 --seed "$seed" --val-seed 0 \
    --train "$D"/7days{1,2,3,4}/train --out "checkpoints/edge-r-s$seed" --stride 1 --epochs 5 --batch 64 \
    --weight-decay 0.02 --obs-noise-m 15 \
    --val-stride 4 --select ascent --checkpoint-minutes 10 --resume
