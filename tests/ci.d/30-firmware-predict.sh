#!/usr/bin/env bash
# Builds the firmware predict harness (firmware/, thumbv7em-none-eabihf, Cortex-M4 DSP
# kernels), runs it under qemu-system-arm -M netduinoplus2 -icount shift=0 with a timeout,
# and checks that its prediction lines (every coordinate's f64 bits) and its convolution
# checksum equal the host build's (core-nostd/examples/predict_host.rs, AVX2 or portable
# kernels) byte for byte. Prints the cost figures and the flash/RAM footprint.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
model="$root/models/m4-all.tjq8"
cd "$root/firmware"
cargo build --release --bin predict --target-dir target  # the ELF path below, whatever CARGO_TARGET_DIR says
elf=target/thumbv7em-none-eabihf/release/predict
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
echo "== firmware predict footprint (arm-none-eabi-size)"
arm-none-eabi-size -A "$root/firmware/$elf" | grep -E '^(\.vector_table|\.text|\.rodata|\.data|\.bss|\.uninit) '
