#!/usr/bin/env bash
# Compares envgrid with Cycles on a scene of ../shared/scenes made Lambert (make_lambert_copy.py), region
# by region (compare.py). Not a ctest: the shared scenes are not committed (docs/shading.md has results).
# usage: tests/reference/compare_shared_interior.sh SCENE.gltf MAP.hdr OUT_DIR [SPP_CYCLES] [SPP_OURS]
#   PYTHON (a python with bpy 5.0, numpy<2, OpenEXR), TOOLS (shared/tools), ENVGRID (envgrid-worker),
#   W, H (120 x 68), DEPTH (4) override the defaults.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
scene="$1" map="$2" out="$3" spp_ref="${4:-2048}" spp="${5:-1024}"
PY="${PYTHON:-/work/bpyenv/bin/python}"
TOOLS="${TOOLS:-$HERE/../../../shared/tools}"
ENVGRID="${ENVGRID:-$HERE/../../build/bin/envgrid-worker}"
W="${W:-120}" H="${H:-68}" DEPTH="${DEPTH:-4}"
lambert=$(python3 "$HERE/make_lambert_copy.py" "$scene" "$out")
for seed in 1 2; do
  "$PY" "$TOOLS/render_cycles.py" --scene "$lambert" --env "$map" --width "$W" --height "$H" --spp "$spp_ref" \
    --max-depth "$DEPTH" --seed "$seed" --threads 2 --material diffuse --out "$out/cycles_seed$seed.exr" --quiet |
    grep RENDER_SECONDS
  "$ENVGRID" render "$lambert" --env "$map" -o "$out/envgrid_seed$seed.exr" --width "$W" --height "$H" --spp "$spp" \
    --max-depth "$DEPTH" --sampler classic --gi brute --seed "$seed" 2>&1 | grep "render time"
done
"$PY" "$HERE/compare.py" "$out/envgrid_seed1.exr" "$out/cycles_seed1.exr" "$out/cycles_seed2.exr" \
  --ours2 "$out/envgrid_seed2.exr" --rel-floor 0.001
