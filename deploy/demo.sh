#!/usr/bin/env bash
# The main job on a fresh machine: install, build, write the demo scene (a room lit through a window
# by an analytic sun and sky), render it to demo.exr with a PNG preview.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh
build/bin/envgrid-worker make-demo demo
build/bin/envgrid-worker render demo/room.gltf --env demo/sky.exr -o demo.exr --preview demo.png \
  --width ${WIDTH:-640} --height ${HEIGHT:-480} --spp ${SPP:-64} --max-depth 8 "$@"
echo "demo: wrote $(pwd)/demo.exr and $(pwd)/demo.png"
