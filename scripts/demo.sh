#!/usr/bin/env bash
# Installs everything (first run) and runs the main job: the registrar node with the bundled weights,
# fed live with bags/3dmatch_demo and bags/synthetic_pairs, printing per-pair tables against the ground truth.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
exec .venv/bin/regtr-demo "$@"
