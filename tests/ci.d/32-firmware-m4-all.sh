#!/usr/bin/env bash
# The firmware with another model than the default: the previous default `m4-all` (the m4
# configuration, 326 KiB), given by path through TRAJAIR_FIRMWARE_MODEL (firmware/build.rs)
# and run by the firmware predict harness under QEMU: bit-equal to the host and within the
# M4 budget (1 MiB flash, 160 KiB RAM with the stack's high water, 8 aircraft x 5 futures
# within 168 M instructions), all checked by 30-firmware-predict.sh. The default model
# (models/edge-w5e-q2.tjq8, issue 17) is measured by 30-firmware-predict.sh itself.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
FIRMWARE_MODEL="$root/models/m4-all.tjq8" FIRMWARE_TARGET=target/m4-all bash "$root/tests/ci.d/30-firmware-predict.sh" | grep -v '^sample='
