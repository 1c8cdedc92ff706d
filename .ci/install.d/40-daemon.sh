#!/usr/bin/env bash
# trajaird recorder: systemd-analyze for `tests/ci.d/40-recorder.sh` (unit verification).
# The HIL tests need nothing installed: they make their own pseudo-terminals (openpty).
set -euo pipefail
if ! command -v systemd-analyze >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        apt-get install -y --no-install-recommends systemd >/dev/null
    fi
fi
