#!/usr/bin/env bash
# The Cortex-M4F target for trajair-core and clippy for the lint gate.
set -euo pipefail
rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf
rustup component list --installed | grep -q '^clippy' || rustup component add clippy
