#!/usr/bin/env bash
# Checks the systemd units with `systemd-analyze verify`, pointing ExecStart at this build's binaries
# (BIN, default build/bin) in a temporary copy. Exits 77 (skipped) where systemd-analyze is missing.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=$(cd "${1:-$here/../../build/bin}" && pwd)
command -v systemd-analyze >/dev/null || { echo "SKIP: no systemd-analyze"; exit 77; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for u in "$here"/*.service; do
  sed "s|/usr/local/bin/|$bin/|g" "$u" > "$tmp/$(basename "$u")"
done
out=$(systemd-analyze verify --man=no "$tmp"/*.service 2>&1) || { echo "$out"; exit 1; }
# verify also prints warnings without failing: any line about our units is a failure here.
if echo "$out" | grep -q "envgrid-"; then echo "$out"; exit 1; fi
echo "systemd units verified: $(ls "$here"/*.service | xargs -n1 basename | tr '\n' ' ')"
