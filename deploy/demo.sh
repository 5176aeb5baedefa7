#!/usr/bin/env bash
# The main job on a fresh machine: install what is missing, build, write the demo scene (a room lit
# through a window by an analytic sun and sky), start the job server with two local worker processes,
# submit the frame over HTTP, wait (progress bar), download demo.exr and write demo.png, stop the server.
# The frame renders to a noise level (NOISE, the most samples SPP) with GI auto (it keeps the light cache
# in this closed room; GI overrides); the submit prints the estimated relMSE, and demo-samples.png shows
# where the samples went.
# KEEP_SERVING=1 keeps the server and its dashboard up afterwards, until Ctrl-C; PORT fixes its port.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh
bin=build/bin
$bin/envgrid-worker make-demo demo >/dev/null
state=${STATE_DIR:-demo-state}
port=${PORT:-$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
$bin/envgrid-server serve --listen 127.0.0.1:$port --state-dir "$state" --local-workers ${WORKERS:-2} \
  > "$state.log" 2>&1 &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null || true' EXIT
for _ in $(seq 100); do $bin/envgrid-server healthcheck --url http://127.0.0.1:$port/healthz --timeout 1 \
  >/dev/null 2>&1 && break; sleep 0.1; done
echo "demo: dashboard at http://127.0.0.1:$port/ (log in with the token in $(pwd)/$state/admin.token)"
$bin/envgrid-server submit --server http://127.0.0.1:$port --token-file "$state/admin.token" \
  demo/room.gltf --env demo/sky.exr -o demo.exr --preview demo.png --samples-preview demo-samples.png \
  --width ${WIDTH:-640} --height ${HEIGHT:-480} --gi ${GI:-auto} --spp ${SPP:-256} \
  --noise-threshold ${NOISE:-0.08} --min-spp 16 --max-depth 8 "$@"
echo "demo: wrote $(pwd)/demo.exr, $(pwd)/demo.png and the samples per pixel, $(pwd)/demo-samples.png" \
  "(server log: $state.log)"
if [ "${KEEP_SERVING:-0}" = 1 ]; then
  echo "demo: the server keeps serving the dashboard at http://127.0.0.1:$port/ (Ctrl-C stops it)"
  wait $server
fi
