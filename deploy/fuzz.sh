#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (build-fuzz/) and runs each for SECONDS (default 60) on its seed
# corpus (tests/fuzz/corpus/<target>, copied so the repository's seeds stay as they are). Fails on a
# crash, a leak or a timeout. Usage: deploy/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/setup.sh
# clang and its libFuzzer runtime (libclang-rt-<major>-dev on Debian 12 and Ubuntu alike).
sudo_cmd=(); [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
if ! command -v clang++ >/dev/null; then
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq clang
fi
if [ ! -f "$(clang++ -print-file-name=libclang_rt.fuzzer-x86_64.a)" ] &&
   [ ! -f "$(clang++ -print-runtime-dir 2>/dev/null)/libclang_rt.fuzzer.a" ]; then
  major=$(clang++ -dumpversion | cut -d. -f1)
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq "libclang-rt-$major-dev"
fi
seconds=${1:-60}; shift || true
targets=${*:-grid_blob tile_result job_request gltf learn_part}
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ -DENVGRID_FUZZ=ON >/dev/null
ninja -C build-fuzz $(for t in $targets; do echo fuzz-$t; done)
for t in $targets; do
  work=$(mktemp -d)
  cp -r tests/fuzz/corpus/$t/. "$work/" 2>/dev/null || true
  echo "fuzz-$t: ${seconds}s"
  mkdir -p build-fuzz/artifacts && rm -f build-fuzz/artifacts/$t-*
  rc=0
  ASAN_OPTIONS=detect_leaks=1 build-fuzz/bin/fuzz-$t "$work" -max_total_time=$seconds -seed=1 -timeout=10 \
    -rss_limit_mb=4096 -artifact_prefix=build-fuzz/artifacts/$t- -max_len=65536 -print_final_stats=1 \
    >build-fuzz/fuzz-$t.log 2>&1 || rc=$?
  grep -E "stat::number_of_executed_units|ERROR|SUMMARY|Done" build-fuzz/fuzz-$t.log || true
  if [ "$rc" -ne 0 ]; then tail -n 60 build-fuzz/fuzz-$t.log; echo "fuzz-$t failed (exit $rc)"; exit 1; fi
  ls "$work" | wc -l | xargs echo "  corpus size:"
  if ls build-fuzz/artifacts/$t-* >/dev/null 2>&1; then echo "fuzz-$t found a problem: $(ls build-fuzz/artifacts/$t-*)"; exit 1; fi
  rm -rf "$work"
done
