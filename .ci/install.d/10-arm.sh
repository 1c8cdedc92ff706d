#!/usr/bin/env bash
# QEMU (netduinoplus2 = STM32F405) and GNU binutils for the firmware harnesses in firmware/:
# tests/ci.d/10-firmware-decode.sh runs them and reports arm-none-eabi-size.
set -euo pipefail
need=()
command -v qemu-system-arm >/dev/null || need+=(qemu-system-arm)
command -v arm-none-eabi-size >/dev/null || need+=(binutils-arm-none-eabi)
if [ ${#need[@]} -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # Without recommends: qemu-system-arm would otherwise pull in ~170 GUI/audio packages.
    apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf
