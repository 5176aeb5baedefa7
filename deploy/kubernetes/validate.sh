#!/usr/bin/env bash
# Validates the core manifests against the Kubernetes schemas, offline (kubernetes-validate, PyPI),
# strictly (unknown fields fail). Exits 77 (skipped) where kubernetes-validate is not installed.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
command -v kubernetes-validate >/dev/null || { echo "SKIP: kubernetes-validate not installed (pip install kubernetes-validate)"; exit 77; }
kubernetes-validate --strict --kubernetes-version "${K8S_VERSION:-1.30.0}" "$here/envgrid.yaml"
