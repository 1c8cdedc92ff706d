#!/usr/bin/env bash
# trajaird recorder: systemd-analyze for `tests/ci.d/40-recorder.sh` (unit verification),
# promtool (Debian's prometheus package) for the /metrics check of daemon/tests/predict_hil.rs.
# openssl for the TLS test.
# The HIL tests need nothing installed: they make their own pseudo-terminals (openpty).
set -euo pipefail
if ! command -v systemd-analyze >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        apt-get install -y --no-install-recommends systemd >/dev/null
    fi
fi
if ! command -v promtool >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -qq --no-install-recommends prometheus >/dev/null
    fi
fi
# openssl (the command) for the METAR client's TLS test (daemon/src/metar.rs): it makes a CA
# and a localhost certificate and serves them with `openssl s_server`.
if ! command -v openssl >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -qq --no-install-recommends openssl >/dev/null
    fi
fi
