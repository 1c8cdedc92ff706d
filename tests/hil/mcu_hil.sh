# Shared by the firmware-as-input HIL scripts (tests/ci.d/65-firmware-daemon.sh and
# 70-firmware-faults.sh); sourced after `set -euo pipefail`. Builds the receiver firmware and
# trajaird, makes the work directory (kept with KEEP_WORK=1), kills what the script started
# on exit, and starts `trajaird run --format mcu` on a 5x clock with `start_mcu_daemon`.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
(cd "$root/firmware" && cargo build --release --bin receiver --target-dir target)
elf="$root/firmware/target/thumbv7em-none-eabihf/release/receiver"
(cd "$root" && cargo build --quiet --release -p trajaird)
bin="${CARGO_TARGET_DIR:-$root/target}/release/trajaird"
work=$(mktemp -d)
qpid= dpid= rpid=
cleanup() {
    for p in $dpid $rpid $qpid; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null
    if [ -n "${KEEP_WORK:-}" ]; then echo "kept $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

# start_mcu_daemon DEVICE [TOML]: the daemon reading the firmware's link on DEVICE, with
# [input] format = "mcu" plus TOML's lines; its database is $db, its status
# $work/status.json (waited for), its log $work/daemon.log, its pid $dpid.
start_mcu_daemon() {
    printf '[input]\nformat = "mcu"\n%s\n' "${2:-}" >"$work/trajaird.toml"
    db="$work/trajaird.sqlite"
    local port
    port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    "$bin" run --config "$work/trajaird.toml" --device "$1" --db "$db" --status-file "$work/status.json" \
        --no-clock-sync-wait --no-metar --no-window --batch-ms 200 --http "127.0.0.1:$port" --beast-out "" \
        --debug-clock "$(date -u +%Y-%m-%dT%H:%M:%SZ)@5" >"$work/daemon.log" 2>&1 &
    dpid=$!
    for _ in $(seq 200); do [ -s "$work/status.json" ] && break; sleep 0.1; done
}
