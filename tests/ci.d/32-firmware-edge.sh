#!/usr/bin/env bash
# Issue 17's M4 check for the model in training: the `edge` configuration (m4 with a
# 256-wide decoder), exported to int8 from its latest committed best checkpoint
# (train/checkpoints/edge-s0/best.pt; the figures depend on the architecture, not on how far
# the training is), run by the firmware predict harness under QEMU: bit-equal to the host,
# and within the M4 budget (1 MiB flash, 160 KiB RAM with the stack's high water, 8 aircraft
# x 5 futures within 168 M instructions), all checked by 30-firmware-predict.sh.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
checkpoint="$root/train/checkpoints/edge-s0/best.pt"
[ -s "$checkpoint" ] || { echo "no edge checkpoint at $checkpoint" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$root"
PYTHONPATH=train train/.venv/bin/python -m trajair_train export --model "$checkpoint" --out "$work/edge.tjq8" \
    --calib train/tests/data/7days1-scene-sample.txt --calib-windows 300 2>&1 | tail -3
FIRMWARE_MODEL="$work/edge.tjq8" FIRMWARE_TARGET=target/edge bash "$root/tests/ci.d/30-firmware-predict.sh" | grep -v '^sample='
