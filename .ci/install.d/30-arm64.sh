#!/usr/bin/env bash
# arm64 (a field's Raspberry Pi) built and run in CI (tests/ci.d/05-arm64.sh): the rustup
# target, Debian's cross C compiler and arm64 libc (rusqlite's bundled SQLite is C, and
# the linker) and qemu-user to run the arm64 binaries (qemu-aarch64 -L /usr/aarch64-linux-gnu).
set -euo pipefail
need=()
command -v qemu-aarch64 >/dev/null || need+=(qemu-user)
command -v aarch64-linux-gnu-gcc >/dev/null || need+=(gcc-aarch64-linux-gnu)
[ -e /usr/aarch64-linux-gnu/lib/crt1.o ] || need+=(libc6-dev-arm64-cross)
if [ ${#need[@]} -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
rustup target list --installed | grep -qx aarch64-unknown-linux-gnu || rustup target add aarch64-unknown-linux-gnu
