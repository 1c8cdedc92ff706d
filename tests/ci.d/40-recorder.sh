#!/usr/bin/env bash
# trajaird recorder checks beyond `cargo test`: the systemd unit verifies cleanly (any
# warning fails: systemd-analyze itself exits 0 on unknown keys) and its hardening score.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! command -v systemd-analyze >/dev/null 2>&1; then
    echo "systemd-analyze not installed (.ci/install.d/40-daemon.sh installs it): the unit cannot be verified"
    exit 1
fi
cargo build -q -p trajaird --release
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# verify checks that ExecStart exists: point it at the binary just built.
sed "s|/usr/bin/trajaird|${CARGO_TARGET_DIR:-$PWD/target}/release/trajaird|" systemd/trajaird.service > "$tmp/trajaird.service"
out=$(systemd-analyze verify "$tmp/trajaird.service" 2>&1 || true)
if [ -n "$out" ]; then
    echo "systemd-analyze verify systemd/trajaird.service:"
    echo "$out"
    exit 1
fi
echo "systemd/trajaird.service verifies cleanly"
systemd-analyze security --offline=yes "$tmp/trajaird.service" 2>/dev/null | tail -1 || true
