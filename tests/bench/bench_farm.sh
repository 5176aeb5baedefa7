#!/usr/bin/env bash
# Farm benchmark (not a test): the demo frame rendered by one process, then through the server with
# N = 1 and 2 local workers (threads split evenly), and the time to fetch the light-grid blob.
# Usage: tests/bench/bench_farm.sh [WIDTH HEIGHT SPP]
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=build/bin
w=${1:-320} h=${2:-240} spp=${3:-64}
tmp=$(mktemp -d)
elapsed() { python3 -c "print(round($2 - $1, 2))"; }
trap 'rm -rf "$tmp"' EXIT
$bin/envgrid-worker make-demo "$tmp/demo" >/dev/null
opts=(--width "$w" --height "$h" --spp "$spp" --max-depth 8 --bucket 32)
t0=$(date +%s.%N)
$bin/envgrid-worker render "$tmp/demo/room.gltf" --env "$tmp/demo/sky.exr" -o "$tmp/local.exr" -q "${opts[@]}" > "$tmp/local.txt" 2>&1
t1=$(date +%s.%N)
echo "one process: $(elapsed $t0 $t1) s wall ($(grep -o 'render time [0-9.]* s' "$tmp/local.txt"), learning included in wall)"
for n in 1 2; do
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  state="$tmp/state$n"
  $bin/envgrid-server serve --listen 127.0.0.1:$port --state-dir "$state" --local-workers $n > "$tmp/server$n.log" 2>&1 &
  server=$!
  for _ in $(seq 100); do curl -fs http://127.0.0.1:$port/healthz >/dev/null 2>&1 && break; sleep 0.1; done
  t0=$(date +%s.%N)
  out=$($bin/envgrid-server submit --server http://127.0.0.1:$port --token-file "$state/admin.token" \
        "$tmp/demo/room.gltf" --env "$tmp/demo/sky.exr" -o "$tmp/farm$n.exr" -q "${opts[@]}" 2>/dev/null)
  t1=$(date +%s.%N)
  grid=$(echo "$out" | grep -o 'grid [0-9a-f]\{12\}' | cut -d' ' -f2)
  digest=$(ls "$state/assets/${grid:0:2}/" | grep "^$grid" | head -1)
  token=$(cat "$state/admin.token")
  ship=$(curl -fs -o /dev/null -w '%{time_total} %{size_download}' -H "Authorization: Bearer $token" \
         http://127.0.0.1:$port/v1/assets/$digest)
  same=$($bin/envgrid-worker image-diff "$tmp/local.exr" "$tmp/farm$n.exr" | cut -d: -f1)
  echo "farm, $n local worker(s): $(elapsed $t0 $t1) s wall; $(echo "$out" | grep -o 'learning [0-9.]* s'); blob fetch: ${ship% *} s for ${ship#* } bytes; pixels vs one process: $same"
  kill -TERM $server; wait $server 2>/dev/null || true
done
