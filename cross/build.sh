#!/usr/bin/env bash
# Builds a release eecpp for the Raspberry Pi (with the rppal I²C backend),
# strips it, checks it with `file`, runs `--version` and a plan of the
# bundled example under qemu-user, and prints its size and its start time
# to READY (the daemon against an unused link, under qemu).
# Usage: cross/build.sh aarch64|armv7        → target/<triple>/release/eecpp
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
    aarch64) triple=aarch64-unknown-linux-gnu; gcc=aarch64-linux-gnu-gcc; strip=aarch64-linux-gnu-strip
             qemu=(qemu-aarch64 -L /usr/aarch64-linux-gnu); want="ARM aarch64" ;;
    armv7)   triple=armv7-unknown-linux-gnueabihf; gcc=arm-linux-gnueabihf-gcc; strip=arm-linux-gnueabihf-strip
             qemu=(qemu-arm -L /usr/arm-linux-gnueabihf); want="ARM, EABI5" ;;
    *) echo "usage: cross/build.sh aarch64|armv7" >&2; exit 2 ;;
esac
need() { command -v "$1" >/dev/null || { echo "cross/build.sh: $1 is missing — $2" >&2; exit 1; }; }
need "$gcc" "apt-get install gcc-aarch64-linux-gnu gcc-arm-linux-gnueabihf libc6-dev-arm64-cross libc6-dev-armhf-cross"
need "${qemu[0]}" "apt-get install qemu-user"
need file "apt-get install file"
if ! rustup target list --installed 2>/dev/null | grep -qx "$triple"; then
    rustup target add "$triple" || { echo "cross/build.sh: 'rustup target add $triple' failed (offline? no rustup?)" >&2; exit 1; }
fi
cargo --config cross/cargo-config.toml build --release --locked --features rpi --target "$triple"
bin=target/$triple/release/eecpp
out=target/$triple/release/eecpp.stripped
"$strip" -o "$out" "$bin"
kind=$(file -b "$out")
echo "file: $kind"
case "$kind" in *"$want"*) ;; *) echo "cross/build.sh: expected '$want'" >&2; exit 1 ;; esac
"${qemu[@]}" "$out" --version
plan=$("${qemu[@]}" "$out" plan --map config/examples/area4.txt)
echo "$plan" | sed -n '1,3p'
size=$(stat -c %s "$out")
echo "stripped size: $((size / 1024)) KiB ($size bytes; goal ≤ 15 MB)"
# Start to READY: the daemon on a throwaway store, its NOTIFY_SOCKET read here.
tmp=$(mktemp -d); trap 'rm -rf "$tmp"; [ -n "${pid:-}" ] && kill "$pid" 2>/dev/null || true' EXIT
sed -e "/^\[store\]/,/^\[/ s|^dir = .*|dir = \"$tmp/store\"|" \
    -e '/^\[link\]/,/^\[/ s|^address = .*|address = "tcpout:127.0.0.1:9"|' \
    -e '/^\[api\]/,/^\[/ s|^bind = .*|bind = "127.0.0.1:0"|' config/eecpp.toml >"$tmp/eecpp.toml"
python3 - "$tmp" "${qemu[@]}" "$out" <<'PY'
import os, socket, subprocess, sys, time
tmp, cmd = sys.argv[1], sys.argv[2:]
path = os.path.join(tmp, "notify.sock")
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM); s.bind(path); s.settimeout(20)
env = dict(os.environ, NOTIFY_SOCKET=path, EECPP_LOG="warn")
t0 = time.monotonic()
p = subprocess.Popen(cmd + ["daemon", "--config", os.path.join(tmp, "eecpp.toml")], env=env,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    while True:
        msg = s.recv(4096).decode()
        if "READY=1" in msg:
            print(f"start to READY under qemu: {time.monotonic() - t0:.2f} s (goal ≤ 1 s)")
            break
finally:
    p.terminate(); p.wait(10)
PY
echo "built $out"
