#!/usr/bin/env bash
# Runs the unit and integration tests for a Pi target under qemu-user.
# Usage: cross/test.sh aarch64|armv7 [cargo test args…]
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
    aarch64) triple=aarch64-unknown-linux-gnu; export EECPP_TEST_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu" ;;
    armv7) triple=armv7-unknown-linux-gnueabihf; export EECPP_TEST_RUNNER="qemu-arm -L /usr/arm-linux-gnueabihf" ;;
    *) echo "usage: cross/test.sh aarch64|armv7 [cargo test args…]" >&2; exit 2 ;;
esac
shift
if ! rustup target list --installed 2>/dev/null | grep -qx "$triple"; then
    rustup target add "$triple" || { echo "cross/test.sh: 'rustup target add $triple' failed" >&2; exit 1; }
fi
# The tests start the eecpp binary too: EECPP_TEST_RUNNER runs it under qemu.
cargo --config cross/cargo-config.toml test --release --locked --target "$triple" --no-fail-fast "$@"
