#!/usr/bin/env bash
# Sets up and runs every test: install, build, ctest in parallel.
# deploy/test.sh --sanitize   builds build-asan/ with ASan + UBSan and runs the unit tests there.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
if [ "${1:-}" = "--sanitize" ]; then
  BUILD_DIR=build-asan BUILD_TYPE=RelWithDebInfo TARGETS=envgrid-unit-tests deploy/build.sh -DENVGRID_SANITIZE=ON
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  # The unit tests (the farm integration tests run real processes, the deployment checks need the
  # binaries this build does not make, the shared-interior Cycles test takes 33 s at -O2 and the
  # sampler's region tests 8 s each, their references rendered: all stay in the main run).
  ctest --test-dir build-asan --output-on-failure -j "$jobs" -E "^Farm\\.|^HardMapsLarge\\.|^Deploy\\.|^CyclesReferenceShared\\.|^SamplerRegions\\."
else
  deploy/build.sh
  # The API contract test's schemathesis and the manifests' kubernetes-validate, in build/test-tools.
  if tools_bin=$(deploy/test_tools.sh); then
    export PATH="$PWD/$tools_bin:$PATH" ENVGRID_CONTRACT_PYTHON="$PWD/$tools_bin/python"
  fi
  ctest --test-dir build --output-on-failure -j "$jobs"
fi
