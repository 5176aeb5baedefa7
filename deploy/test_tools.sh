#!/usr/bin/env bash
# Installs what some tests use, when missing: nginx, chromium and chromium-driver (Debian;
# Farm.behind_nginx_tls_and_cache, Farm.dashboard_in_a_browser), and into a virtual environment (default
# build/test-tools) schemathesis (Farm.api_conforms_to_openapi), kubernetes-validate
# (Deploy.kubernetes_manifests_validate) and selenium from PyPI. Without network those tests are
# skipped, not failed.
# Usage: deploy/test_tools.sh [VENV_DIR]   prints the venv's bin folder on success
set -uo pipefail
cd "$(dirname "$0")/.."
venv="${1:-build/test-tools}"
tools=(schemathesis==4.32.5 kubernetes-validate selenium)
# nginx (the test runs its own instance on a free port) is installed with services kept from starting
# (policy-rc.d), so installing it does not start nginx on port 80.
if ! command -v nginx >/dev/null && [ ! -x /usr/sbin/nginx ] || ! command -v openssl >/dev/null ||
  [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  own_policy=0
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' | "${sudo_cmd[@]}" tee /usr/sbin/policy-rc.d >/dev/null &&
      "${sudo_cmd[@]}" chmod +x /usr/sbin/policy-rc.d && own_policy=1
  fi
  { "${sudo_cmd[@]}" apt-get update -qq && DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq \
      --no-install-recommends nginx openssl chromium chromium-driver; } >&2 ||
    echo "[test-tools] could not install nginx or chromium: their tests are skipped" >&2
  [ "$own_policy" = 1 ] && "${sudo_cmd[@]}" rm -f /usr/sbin/policy-rc.d
fi
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import schemathesis, kubernetes_validate, selenium" 2>/dev/null; then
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
