#!/usr/bin/env bash
# Headless Chromium for the web page test (tests/ci.d/50-browser.sh): Debian's own package,
# no browser download of its own.
set -euo pipefail
if command -v chromium >/dev/null 2>&1; then exit 0; fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq || true
apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null
chromium --version
