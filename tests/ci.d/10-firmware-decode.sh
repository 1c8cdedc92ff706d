#!/usr/bin/env bash
# Builds the firmware decode harness (firmware/, thumbv7em-none-eabihf), runs it under
# qemu-system-arm -M netduinoplus2 with a timeout, checks its semihosting output against the
# host decoder's counts for the same bundled capture, and prints its flash/RAM footprint.
set -euo pipefail
cd "$(dirname "$0")/../../firmware"
# its own target directory whatever CARGO_TARGET_DIR says: the ELF path below is in it
cargo build --release --bin decode --target-dir target
elf=target/thumbv7em-none-eabihf/release/decode
out=$(timeout 120 qemu-system-arm -M netduinoplus2 -cpu cortex-m4 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf")
echo "$out"
# Expected: the host's `trajaird decode --format beast --summary-only fixtures/ulss7-head.beast`.
expect=(
    "frames=1941 mode_ac=544 mode_s_short=782 mode_s_long=615 escapes=138 resyncs=0 garbage_bytes=0"
    "mode_s_decoded=1397 crc_rejected=0 df0=79 df4=52 df5=50 df11=601 df16=12 df17=531 df20=50 df21=22"
    "positions=194 aircraft=11"
)
for line in "${expect[@]}"; do
    if ! grep -qxF "$line" <<<"$out"; then
        echo "firmware decode: missing expected line: $line" >&2
        exit 1
    fi
done
grep -q '^stack_high_water_bytes=' <<<"$out"
echo "== firmware decode footprint (arm-none-eabi-size)"
arm-none-eabi-size -A "$elf" | grep -E '^(\.vector_table|\.text|\.rodata|\.data|\.bss|\.uninit) '
arm-none-eabi-size "$elf"
