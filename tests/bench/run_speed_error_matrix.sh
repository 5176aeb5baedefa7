#!/usr/bin/env bash
# Runs envgrid-bench on the shared scenes (occluded interiors with a sun map and a soft map, open
# controls) and prints the SUMMARY lines per case (every gi x sampler configuration against
# brute+classic, and adaptive against classic within each gi mode). Usage:
#   tests/bench/run_speed_error_matrix.sh [SCENES_DIR] [OUT_DIR] [BENCH_BINARY]
# Environment: SIZE, REF_SPP, SPP_LIST, MAX_DEPTH, EXTRA (more bench options, e.g. "--gi lightcache").
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
scenes=${1:-$here/../../../shared/scenes}
out=${2:-bench-out}
bench=${3:-$here/../../build/bin/envgrid-bench}
[ -d "$scenes" ] || { echo "SKIP: no scenes at $scenes"; exit 0; }
size=${SIZE:-"--width 160 --height 90"}
common="$size --ref-spp ${REF_SPP:-2048} --spp-list ${SPP_LIST:-8,16,32,64,128} --max-depth ${MAX_DEPTH:-8} --out $out"
sun=$scenes/envmaps/noon_grass_1k.hdr
soft=$scenes/envmaps/adams_place_bridge_1k.hdr
godot_cam="--look-from 2.415,4.194,-1.871 --look-at 2.721,3.807,-1.001 --fov 60"
run() { "$bench" "$@" $common ${EXTRA:-} | grep -E "SUMMARY|^  (relMSE|exposed)|prepass |FLOOR|reference:"; }
run "$scenes/grey_white_room/grey_white_room.gltf" --env "$sun"
run "$scenes/modern_hall/staircase2.gltf" --env "$sun"
run "$scenes/godot_room/room.glb" --env "$sun" $godot_cam
run "$scenes/grey_white_room/grey_white_room.gltf" --env "$soft"
run "$scenes/modern_hall/staircase2.gltf" --env "$soft"
run "$scenes/godot_room/room.glb" --env "$soft" $godot_cam
run "$scenes/monobloc_chair/plastic_monobloc_chair_01_1k.gltf" --env "$sun"
run "$scenes/damaged_helmet/DamagedHelmet.gltf" --env "$sun" --look-from 0,0,3 --look-at 0,0,0 --fov 45
