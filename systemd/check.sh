#!/usr/bin/env bash
# Checks the shipped unit the way CI does: `systemd-analyze verify` must
# print nothing (it warns with exit status 0), the offline security
# exposure must be ≤ 3.0, and the sysusers file must parse.
# Usage: systemd/check.sh [path/to/eecpp]   (default target/release/eecpp)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-target/release/eecpp}")
[ -x "$bin" ] || { echo "systemd/check.sh: no eecpp binary at $bin (build it first)" >&2; exit 1; }
for tool in systemd-analyze systemd-sysusers; do
    command -v "$tool" >/dev/null || { echo "systemd/check.sh: $tool is missing (apt-get install systemd)" >&2; exit 1; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# verify checks that ExecStart exists: point it at the built binary.
sed "s|/usr/bin/eecpp|$bin|g" systemd/eecpp.service >"$tmp/eecpp.service"
out=$(systemd-analyze verify "$tmp/eecpp.service" 2>&1) || { echo "$out"; exit 1; }
if [ -n "$out" ]; then
    echo "systemd-analyze verify reported:"; echo "$out"; exit 1
fi
sec=$(systemd-analyze security --offline=yes "$tmp/eecpp.service" 2>&1)
level=$(echo "$sec" | sed -n 's/.*Overall exposure level for [^:]*: *\([0-9.]*\).*/\1/p' | head -1)
if [ -z "$level" ]; then
    echo "could not read the exposure level from systemd-analyze security:"; echo "$sec"; exit 1
fi
if ! awk -v l="$level" 'BEGIN { exit !(l <= 3.0) }'; then
    echo "$sec"; echo "exposure $level > 3.0"; exit 1
fi
systemd-sysusers --dry-run "$PWD/systemd/eecpp.sysusers" >/dev/null 2>"$tmp/sysusers.err" || {
    cat "$tmp/sysusers.err"; exit 1
}
echo "systemd unit: verify clean, exposure $level (≤ 3.0), sysusers ok"
