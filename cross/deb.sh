#!/usr/bin/env bash
# Packages a cross-built eecpp as a Debian package (dpkg-deb, no cargo-deb
# needed): the binary, the systemd unit, the sysusers file (user eecpp in
# groups i2c and dialout), /etc/eecpp/eecpp.toml as a conffile. Installing
# creates the user and reloads systemd; it enables and starts nothing
# (`systemctl enable --now eecpp` is the user's decision).
# Usage: cross/deb.sh aarch64|armv7   (after cross/build.sh) → target/debian/eecpp_<v>_<arch>.deb
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
    aarch64) triple=aarch64-unknown-linux-gnu; arch=arm64 ;;
    armv7) triple=armv7-unknown-linux-gnueabihf; arch=armhf ;;
    *) echo "usage: cross/deb.sh aarch64|armv7" >&2; exit 2 ;;
esac
bin=target/$triple/release/eecpp.stripped
[ -x "$bin" ] || { echo "cross/deb.sh: no $bin — run cross/build.sh $1 first" >&2; exit 1; }
# Set DEBFULLNAME and DEBEMAIL to sign the package with your own name.
maintainer="${DEBFULLNAME:-eecpp developers} <${DEBEMAIL:-eecpp@example.org}>"
version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
stage=$(mktemp -d)
trap 'rm -rf "$stage"' EXIT
root=$stage/eecpp
install -D -m 0755 "$bin" "$root/usr/bin/eecpp"
install -D -m 0644 systemd/eecpp.service "$root/usr/lib/systemd/system/eecpp.service"
install -D -m 0644 systemd/eecpp.sysusers "$root/usr/lib/sysusers.d/eecpp.conf"
install -D -m 0644 config/eecpp.toml "$root/etc/eecpp/eecpp.toml"
doc=$root/usr/share/doc/eecpp
install -D -m 0644 README.md "$doc/README.md"
cat >"$doc/copyright" <<COPY
Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/
Upstream-Name: eecpp
Source: https://crates.io/crates/eecpp

Files: *
Copyright: 2026 the eecpp developers
License: MIT or Apache-2.0
 On Debian systems the Apache License 2.0 is in
 /usr/share/common-licenses/Apache-2.0; the MIT licence text is:
 Permission is hereby granted, free of charge, to any person obtaining a copy
 of this software and associated documentation files, to deal in the Software
 without restriction, subject to including the copyright notice and this
 permission notice in all copies. THE SOFTWARE IS PROVIDED "AS IS", WITHOUT
 WARRANTY OF ANY KIND.
COPY
printf 'eecpp (%s) unstable; urgency=medium\n\n  * Release %s.\n\n -- %s  %s\n' \
    "$version" "$version" "$maintainer" "$(date -R -d @"${SOURCE_DATE_EPOCH:-$(git log -1 --format=%ct 2>/dev/null || date +%s)}")" \
    | gzip -9n >"$doc/changelog.gz"
chmod 0644 "$doc/changelog.gz"
mkdir -p "$root/DEBIAN"
size=$(du -sk --exclude=DEBIAN "$root" | cut -f1)
cat >"$root/DEBIAN/control" <<CTRL
Package: eecpp
Version: $version
Architecture: $arch
Maintainer: $maintainer
Installed-Size: $size
Depends: libc6 (>= 2.34)
Recommends: systemd
Section: misc
Priority: optional
Homepage: https://crates.io/crates/eecpp
Description: energy-efficient coverage planning and onboard energy daemon for drones
 eecpp plans coverage tours that minimise energy (λ kJ per metre, γ kJ per
 degree of turn) for one drone or a fleet, and runs on the drone's companion
 computer as a systemd service: it reads four ACS712 motor-current sensors
 through an ADS1115 over I2C, logs energy, refits λ and γ, replans the
 remaining cells in flight and talks MAVLink to the autopilot.
CTRL
echo /etc/eecpp/eecpp.toml >"$root/DEBIAN/conffiles"
cat >"$root/DEBIAN/postinst" <<'POST'
#!/bin/sh
set -e
if [ "$1" = configure ]; then
    if command -v systemd-sysusers >/dev/null 2>&1; then
        systemd-sysusers /usr/lib/sysusers.d/eecpp.conf
    fi
    if [ -d /run/systemd/system ]; then
        systemctl daemon-reload >/dev/null 2>&1 || true
    fi
    echo "eecpp installed; edit /etc/eecpp/eecpp.toml, then: systemctl enable --now eecpp"
fi
exit 0
POST
cat >"$root/DEBIAN/prerm" <<'PRE'
#!/bin/sh
set -e
if [ "$1" = remove ] && [ -d /run/systemd/system ]; then
    systemctl stop eecpp.service >/dev/null 2>&1 || true
fi
exit 0
PRE
cat >"$root/DEBIAN/postrm" <<'POSTRM'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then
    systemctl daemon-reload >/dev/null 2>&1 || true
fi
exit 0
POSTRM
chmod 0755 "$root/DEBIAN/postinst" "$root/DEBIAN/prerm" "$root/DEBIAN/postrm"
mkdir -p target/debian
deb=target/debian/eecpp_${version}_${arch}.deb
dpkg-deb --root-owner-group -Zxz --build "$root" "$deb" >/dev/null
dpkg-deb --info "$deb"
dpkg-deb --contents "$deb"
if command -v lintian >/dev/null; then
    # Explained in cross/README.md: no manual page yet; systemctl only for daemon-reload/stop.
    lintian --suppress-tags no-manual-page,no-changelog,maintainer-script-calls-systemctl "$deb" || true
fi
echo "built $deb"
