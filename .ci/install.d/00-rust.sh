#!/usr/bin/env bash
# The Cortex-M4F target for trajair-core, clippy for the lint gate and cargo-nextest.
set -euo pipefail
rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf
rustup component list --installed | grep -q '^clippy' || rustup component add clippy
# cargo-nextest runs the test binaries side by side (tests/run-all); this machine kind ships
# it, a bare machine gets the prebuilt binary's crate built once (a few minutes).
command -v cargo-nextest >/dev/null || cargo install --locked cargo-nextest
