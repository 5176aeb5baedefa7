#!/usr/bin/env bash
# Renders the Cycles reference images of tests/reference/cycles/ (see README.md).
# usage: tests/reference/render_references.sh [PYTHON] [TOOLS_DIR]
#   PYTHON    a python with bpy 5.0, numpy<2, OpenEXR (default /work/venv-cycles/bin/python)
#   TOOLS_DIR folder with render_cycles.py + common.py (default: shared/tools beside the repo)
# Single-threaded on purpose (--threads 1): timings in README.md are for one thread.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
PY="${1:-/work/venv-cycles/bin/python}"
TOOLS="${2:-$HERE/../../../shared/tools}"
SC="$HERE/scenes"
OUT="$HERE/cycles"
mkdir -p "$OUT"
"$PY" "$HERE/make_reference_scenes.py" "$SC"
LOG="$OUT/render_log.txt"
: > "$LOG"
# scene env depth spp
CASES="room sky 0 4096
room sky 3 4096
room sky 8 4096
open sky 0 4096
open sky 3 4096
room soft 3 2048
open soft 3 2048"
while read -r scene env depth spp; do
  for seed in 1 2; do
    name="${scene}_${env}_d${depth}_seed${seed}"
    res=$("$PY" "$TOOLS/render_cycles.py" --scene "$SC/$scene.gltf" --env "$SC/$env.exr" \
          --width 96 --height 72 --spp "$spp" --max-depth "$depth" --seed "$seed" --threads 1 \
          --material diffuse --out "$OUT/$name.exr" --quiet | grep -E "^(RENDER_SECONDS|WALL_SECONDS|SAMPLES) " | tr '\n' ' ')
    echo "$name spp=$spp $res" | tee -a "$LOG"
  done
done <<< "$CASES"
# Lamps: the room with KHR_lights_punctual lamps (make_lamp_scene.py), rendered with the lamps made punctual.
python3 "$HERE/make_lamp_scene.py" "$SC"
for seed in 1 2; do
  name="room_lamps_soft_d3_seed${seed}"
  res=$("$PY" "$HERE/render_cycles_punctual.py" "$TOOLS" --scene "$SC/room_lamps.gltf" --env "$SC/soft.exr" \
        --width 96 --height 72 --spp 2048 --max-depth 3 --seed "$seed" --threads 2 \
        --material diffuse --out "$OUT/$name.exr" --quiet | grep -E "^(RENDER_SECONDS|WALL_SECONDS|SAMPLES) " | tr '\n' ' ')
  echo "$name spp=2048 $res" | tee -a "$LOG"
done
# The shadow terminator (make_terminator_scene.py) and a smooth interior lit by a sun
# (make_smooth_interior_scene.py), lamps only (black.exr), the lamps made punctual.
python3 "$HERE/make_terminator_scene.py" "$SC"
python3 "$HERE/make_smooth_interior_scene.py" "$SC"
while read -r scene depth spp; do
  for seed in 1 2; do
    name="${scene}_black_d${depth}_seed${seed}"
    res=$("$PY" "$HERE/render_cycles_punctual.py" "$TOOLS" --scene "$SC/$scene.gltf" --env "$SC/black.exr" \
          --width 96 --height 72 --spp "$spp" --max-depth "$depth" --seed "$seed" --threads 2 \
          --material diffuse --out "$OUT/$name.exr" --quiet | grep -E "^(RENDER_SECONDS|WALL_SECONDS|SAMPLES) " | tr '\n' ' ')
    echo "$name spp=$spp $res" | tee -a "$LOG"
  done
done <<< "lowpoly 0 512
lowpoly 2 1024
smooth_room 2 4096"
