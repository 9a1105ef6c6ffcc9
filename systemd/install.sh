#!/usr/bin/env bash
# Installs eecpp on this machine (as root, on the Pi): the binary, the
# systemd unit, the service user (sysusers) and /etc/eecpp/eecpp.toml — an
# existing config is never overwritten. Starts and enables nothing unless
# asked with --enable.
# Usage: systemd/install.sh [--bin PATH] [--enable]
#        DESTDIR=/tmp/stage systemd/install.sh   (stage only: no sysusers, no systemctl)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/eecpp
enable=no
while [ $# -gt 0 ]; do
    case "$1" in
        --bin) bin=$2; shift 2 ;;
        --enable) enable=yes; shift ;;
        -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument '$1' (valid: --bin PATH, --enable)" >&2; exit 2 ;;
    esac
done
[ -x "$bin" ] || { echo "install.sh: no executable at '$bin'; build it or pass --bin" >&2; exit 1; }
dest=${DESTDIR:-}
install -D -m 0755 "$bin" "$dest/usr/bin/eecpp"
install -D -m 0644 systemd/eecpp.service "$dest/usr/lib/systemd/system/eecpp.service"
install -D -m 0644 systemd/eecpp.sysusers "$dest/usr/lib/sysusers.d/eecpp.conf"
install -D -m 0644 README.md "$dest/usr/share/doc/eecpp/README.md"
if [ -e "$dest/etc/eecpp/eecpp.toml" ]; then
    echo "keeping the existing $dest/etc/eecpp/eecpp.toml (the shipped one is config/eecpp.toml)"
else
    install -D -m 0644 config/eecpp.toml "$dest/etc/eecpp/eecpp.toml"
fi
if [ -n "$dest" ]; then
    echo "staged under $dest"
    exit 0
fi
systemd-sysusers /usr/lib/sysusers.d/eecpp.conf
systemctl daemon-reload
eecpp daemon --config /etc/eecpp/eecpp.toml --check
if [ "$enable" = yes ]; then
    systemctl enable --now eecpp
    systemctl --no-pager status eecpp || true
else
    echo "installed; start it with: systemctl enable --now eecpp"
fi
