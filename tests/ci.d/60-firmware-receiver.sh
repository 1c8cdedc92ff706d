#!/usr/bin/env bash
# HIL of the receiver firmware (firmware/src/bin/receiver.rs) under qemu-system-arm -M
# netduinoplus2 -icount shift=0: USART1 (first -serial) reads a committed Beast capture,
# USART2 (second -serial) is the link to the host; both are unix sockets served by QEMU that
# tests/hil/receiver_feed.py connects to (it writes the capture and records the link). The host side
# (core-nostd/examples/link_check.rs) decodes the link with the core's link decoder and checks
# every raw frame against the capture, every fix against the host tracker and every
# prediction against the host's int8 model on the same windows, bit for bit. Then the RAM is
# dumped through the QEMU monitor for the stack high-water mark, and the footprint printed.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
capture="${CAPTURE:-$root/tests/captures/7days1-test-139.beast}"
model="${FIRMWARE_MODEL:-$root/models/edge-w5e-q2.tjq8}"  # another model: the same check, its footprint
cd "$root/firmware"
TRAJAIR_FIRMWARE_MODEL="$model" cargo build --release --bin receiver --target-dir target  # the ELF path below, whatever CARGO_TARGET_DIR says
elf="$root/firmware/target/thumbv7em-none-eabihf/release/receiver"
cd "$root"
cargo build --quiet --release -p trajair-core --example link_check
check="${CARGO_TARGET_DIR:-$root/target}/release/examples/link_check"
work=$(mktemp -d)
qpid=
cleanup() { [ -n "$qpid" ] && kill "$qpid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT
qemu-system-arm -M netduinoplus2 -cpu cortex-m4 -nographic -icount shift=0 \
    -semihosting-config enable=on,target=native \
    -chardev socket,id=beast,path="$work/beast.sock",server=on,wait=off -serial chardev:beast \
    -chardev socket,id=link,path="$work/link.sock",server=on,wait=off -serial chardev:link \
    -monitor unix:"$work/mon",server,nowait -kernel "$elf" >"$work/qemu.log" 2>&1 &
qpid=$!
python3 "$root/tests/hil/receiver_feed.py" --beast-sock "$work/beast.sock" --link-sock "$work/link.sock" \
    --capture "$capture" --out "$work/link.bin" --timeout 300 -- "$check" "$work/link.bin" "$capture" "$model" \
    || { cat "$work/qemu.log"; echo "receiver HIL: failed" >&2; exit 1; }
# stack high water: the painted RAM between the statics and the stack top
python3 - "$work/mon" "$work/ram.bin" <<'PY'
import socket, sys
s = socket.socket(socket.AF_UNIX); s.connect(sys.argv[1]); s.settimeout(60)
buf = b""
while not buf.endswith(b"(qemu) "):
    buf += s.recv(4096)
s.sendall(f'pmemsave 0x20000000 131072 "{sys.argv[2]}"\n'.encode())
buf = b""
while b"(qemu) " not in buf:
    buf += s.recv(65536)
s.close()
PY
sheap=$(arm-none-eabi-nm "$elf" | awk '$3 == "__sheap" { print $1 }')
python3 - "$work/ram.bin" "$sheap" <<'PY'
import struct, sys
ram = open(sys.argv[1], 'rb').read(); sheap = int(sys.argv[2], 16) - 0x20000000
p = sheap
while p < len(ram) and struct.unpack_from('<I', ram, p)[0] == 0xA5A5A5A5:
    p += 4
print(f"stack_high_water_bytes={len(ram) - p} free_below_stack_bytes={p - sheap} statics_bytes={sheap}")
PY
echo "== firmware receiver footprint (arm-none-eabi-size)"
arm-none-eabi-size -A "$elf" | grep -E '^(\.vector_table|\.text|\.rodata|\.data|\.bss|\.uninit) '
