#!/usr/bin/env bash
# Compares envgrid with Cycles on a scene of ../shared/scenes made Lambert (make_lambert_copy.py), region
# by region (compare.py). Not a ctest: the shared scenes are not committed (docs/shading.md has results).
# usage: tests/reference/compare_shared_interior.sh SCENE.gltf MAP.hdr OUT_DIR [SPP_CYCLES] [SPP_OURS]
#   PYTHON (a python with bpy 5.0, numpy<2, OpenEXR), TOOLS (shared/tools), ENVGRID (envgrid-worker),
#   W, H (120 x 68), DEPTH (4), GI (the GI modes of ours to compare: "brute lightcache") override the
#   defaults. Cycles' renders are kept in OUT_DIR and reused when present.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
scene="$1" map="$2" out="$3" spp_ref="${4:-2048}" spp="${5:-1024}"
PY="${PYTHON:-/work/bpyenv/bin/python}"
TOOLS="${TOOLS:-$HERE/../../../shared/tools}"
ENVGRID="${ENVGRID:-$HERE/../../build/bin/envgrid-worker}"
W="${W:-120}" H="${H:-68}" DEPTH="${DEPTH:-4}" GI="${GI:-brute lightcache}"
lambert=$(python3 "$HERE/make_lambert_copy.py" "$scene" "$out")
for seed in 1 2; do
  [ -f "$out/cycles_seed$seed.exr" ] ||
    "$PY" "$TOOLS/render_cycles.py" --scene "$lambert" --env "$map" --width "$W" --height "$H" --spp "$spp_ref" \
      --max-depth "$DEPTH" --seed "$seed" --threads 2 --material diffuse --out "$out/cycles_seed$seed.exr" --quiet |
    grep RENDER_SECONDS
  for gi in $GI; do
    "$ENVGRID" render "$lambert" --env "$map" -o "$out/envgrid_${gi}_seed$seed.exr" --width "$W" --height "$H" \
      --spp "$spp" --max-depth "$DEPTH" --sampler classic --gi "$gi" --seed "$seed" 2>&1 | grep "render time"
  done
done
status=0
for gi in $GI; do
  echo "== --gi $gi against Cycles"
  "$PY" "$HERE/compare.py" "$out/envgrid_${gi}_seed1.exr" "$out/cycles_seed1.exr" "$out/cycles_seed2.exr" \
    --ours2 "$out/envgrid_${gi}_seed2.exr" --rel-floor 0.001 || status=1
done
exit $status
