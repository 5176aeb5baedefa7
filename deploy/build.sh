#!/usr/bin/env bash
# Installs what is missing, then configures and builds envgrid into build/ (binaries in build/bin/).
# Usage: deploy/build.sh [extra cmake args...]   (BUILD_DIR overrides the folder, TARGETS limits what is built)
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/setup.sh
build_dir=${BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=${BUILD_TYPE:-Release} "$@" >/dev/null
ninja -C "$build_dir" ${TARGETS:-}
