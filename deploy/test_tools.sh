#!/usr/bin/env bash
# Installs the Python tools some tests use into a virtual environment (default build/test-tools), when
# missing: schemathesis (Farm.api_conforms_to_openapi) and kubernetes-validate
# (Deploy.kubernetes_manifests_validate), from PyPI. Without network those tests are skipped, not failed.
# Usage: deploy/test_tools.sh [VENV_DIR]   prints the venv's bin folder on success
set -uo pipefail
cd "$(dirname "$0")/.."
venv="${1:-build/test-tools}"
tools=(schemathesis==4.32.5 kubernetes-validate)
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import schemathesis, kubernetes_validate" 2>/dev/null; then
  echo "$venv/bin"
  exit 0
fi
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c "import ensurepip" 2>/dev/null; then
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq python3-venv >&2 || true
fi
if python3 -m venv "$venv" >&2 && "$venv/bin/pip" install --quiet "${tools[@]}" >&2; then
  echo "$venv/bin"
else
  echo "[test-tools] could not install ${tools[*]}: the tests that need them will be skipped" >&2
  exit 1
fi
