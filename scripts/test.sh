#!/usr/bin/env bash
# Installs everything (first run) and runs the test suite. Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
for var in NPY_DISABLE_CPU_FEATURES OPENBLAS_CORETYPE ATEN_CPU_CAPABILITY; do  # CPU-dispatch overrides (.ci/run's second run)
  if [[ -n "${!var:-}" ]]; then echo "[test] $var=${!var}"; fi
done
exec .venv/bin/python -m pytest "$@"
