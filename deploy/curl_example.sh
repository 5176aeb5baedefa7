#!/usr/bin/env bash
# The demo job done with plain curl against the HTTP API (proto/openapi.yaml), for a server started by
#   build/bin/envgrid-server serve --listen 127.0.0.1:8420 --state-dir demo-state --local-workers 2
# Usage: deploy/curl_example.sh [URL] [STATE_DIR]     (needs demo/ from `envgrid-worker make-demo demo`)
set -euo pipefail
url=${1:-http://127.0.0.1:8420}
token=$(cat "${2:-demo-state}/admin.token")
auth=(-H "Authorization: Bearer $token")
sha() { sha256sum "$1" | cut -d' ' -f1; }
# 1. Upload the scene bundle and the map, content-addressed (HEAD first: upload only what is missing).
for f in demo/room.gltf demo/room.bin demo/sky.exr; do
  d=$(sha "$f")
  curl -fsI "${auth[@]}" "$url/v1/assets/$d" >/dev/null || curl -fs "${auth[@]}" -X PUT --data-binary "@$f" "$url/v1/assets/$d" >/dev/null
done
# 2. Submit the job.
body=$(printf '{"scene":{"main":"room.gltf","files":{"room.gltf":"%s","room.bin":"%s"}},"env":"%s","env_name":"sky.exr","width":320,"height":240,"spp":16}' \
  "$(sha demo/room.gltf)" "$(sha demo/room.bin)" "$(sha demo/sky.exr)")
job=$(curl -fs "${auth[@]}" -H 'Content-Type: application/json' -d "$body" "$url/v1/jobs" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
echo "job $job"
# 3. Poll its state, then 4. download the assembled EXR.
while :; do
  state=$(curl -fs "${auth[@]}" "$url/v1/jobs/$job" | python3 -c 'import json,sys; j=json.load(sys.stdin); print(j["state"], j["tiles_done"], j["tiles_total"])')
  echo "$state"
  case "$state" in completed*) break ;; failed*|canceled*) exit 1 ;; esac
  sleep 1
done
curl -fs "${auth[@]}" -o curl-demo.exr "$url/v1/jobs/$job/image.exr"
echo "wrote curl-demo.exr"
