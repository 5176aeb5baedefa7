#!/usr/bin/env bash
# Installs the Debian/Ubuntu packages envgrid needs, only when some are missing.
# Usage: deploy/setup.sh            (runs apt-get through sudo when not root)
set -euo pipefail

packages=(
  g++ cmake ninja-build pkg-config python3 python3-yaml git curl
  libembree-dev libopenexr-dev libopenimageio-dev libtinygltf-dev
  nlohmann-json3-dev libcurl4-openssl-dev libcpp-httplib-dev libsqlite3-dev
  libgtest-dev libbenchmark-dev libtbb-dev libcli11-dev libstb-dev libssl-dev
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "[setup] all ${#packages[@]} packages present"
  exit 0
fi

echo "[setup] installing: ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "[setup] error: not root and no sudo; install as root: apt-get install ${missing[*]}" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "[setup] done"
