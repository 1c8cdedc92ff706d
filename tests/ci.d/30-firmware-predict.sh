#!/usr/bin/env bash
# Builds the firmware predict harness (firmware/, thumbv7em-none-eabihf, Cortex-M4 DSP
# kernels), runs it under qemu-system-arm -M netduinoplus2 -icount shift=0 with a timeout,
# and checks that its prediction lines (every coordinate's f64 bits) and its convolution
# checksum equal the host build's (core-nostd/examples/predict_host.rs, AVX2 or portable
# kernels) byte for byte. Prints the cost figures and the flash/RAM footprint, and checks
# them against the M4 budget (issue 17): model and code within 1 MiB of flash, .bss plus the
# stack's high water within 160 KiB of RAM, 8 aircraft x 5 futures within one second at
# 168 MHz (168 M instructions). FIRMWARE_MODEL (default models/edge-w5e-q2.tjq8) measures another
# model with the same code (tests/ci.d/32-firmware-m4-all.sh), built in FIRMWARE_TARGET.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
model="${FIRMWARE_MODEL:-$root/models/edge-w5e-q2.tjq8}"
target_dir="${FIRMWARE_TARGET:-target}"
cd "$root/firmware"
# its own target directory whatever CARGO_TARGET_DIR says: the ELF path below is in it
TRAJAIR_FIRMWARE_MODEL="$model" cargo build --release --bin predict --target-dir "$target_dir"
elf=$target_dir/thumbv7em-none-eabihf/release/predict
fw=$(timeout 120 qemu-system-arm -M netduinoplus2 -cpu cortex-m4 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf")
echo "$fw"
cd "$root"
host=$(cargo run --quiet --release -p trajair-core --example predict_host -- "$model")
pick() { grep -E '^(sample=|prediction_checksum=|conv_checksum=|cost_checksum |error=)'; }
if ! diff <(pick <<<"$fw") <(pick <<<"$host"); then
    echo "firmware predict: output differs from the host build" >&2
    exit 1
fi
n=$(pick <<<"$fw" | grep -c '^sample=')
[ "$n" -ge 3 ] || { echo "firmware predict: only $n prediction lines" >&2; exit 1; }
grep -q '^conv_checksum=.* ok=true$' <<<"$fw"
for k in 1 3 5 8; do
    grep -q "^cost_checksum agents=$k " <<<"$fw" || { echo "firmware predict: no $k-aircraft scene" >&2; exit 1; }
    grep -q "^cost agents=$k instructions=" <<<"$fw" || { echo "firmware predict: no $k-aircraft cost" >&2; exit 1; }
done
echo "firmware predict: $n prediction lines, the conv checksum and the 1/3/5/8-aircraft scenes equal the host's bit for bit"
echo "== firmware predict footprint (arm-none-eabi-size), model $(basename "$model")"
sizes=$(arm-none-eabi-size -A "$root/firmware/$elf")
grep -E '^(\.vector_table|\.text|\.rodata|\.data|\.bss|\.uninit) ' <<<"$sizes"
section() { awk -v s="$1" '$1 == s { print $2 }' <<<"$sizes"; }
flash=$(( $(section .vector_table) + $(section .text) + $(section .rodata) + $(section .data) ))
stack=$(sed -n 's/^stack_high_water_bytes=//p' <<<"$fw")
ram=$(( $(section .bss) + $(section .data) + stack ))
eight=$(sed -n 's/^cost agents=8 instructions=\([0-9]*\).*/\1/p' <<<"$fw")
echo "M4 budget: flash $flash of 1048576 B, RAM $ram of 163840 B (.bss+.data $(( ram - stack )) + stack $stack), 8 aircraft x 5 futures $eight of 168000000 instructions"
[ "$flash" -le 1048576 ] || { echo "firmware predict: flash over 1 MiB" >&2; exit 1; }
[ "$ram" -le 163840 ] || { echo "firmware predict: RAM over 160 KiB" >&2; exit 1; }
[ "$eight" -le 168000000 ] || { echo "firmware predict: 8 aircraft take more than a second at 168 MHz" >&2; exit 1; }
