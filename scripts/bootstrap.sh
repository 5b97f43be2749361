#!/usr/bin/env bash
# Sourced by scripts/test.sh and scripts/demo.sh: makes .venv with everything installed.
# Idempotent: a second run with unchanged requirements is a quick no-op.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

PYTHON="${PYTHON:-python3}"
if ! command -v "$PYTHON" >/dev/null; then
  echo "error: $PYTHON not found; install Python 3.11 or newer (Debian/Ubuntu: apt-get install python3 python3-venv)" >&2
  exit 1
fi
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "error: Python 3.11 or newer is required, $("$PYTHON" --version) found" >&2
  exit 1
fi

need_apt=()
"$PYTHON" -c 'import ensurepip, venv' 2>/dev/null || need_apt+=("python3-venv")
ldconfig -p 2>/dev/null | grep 'libusb-1.0.so.0' >/dev/null || need_apt+=("libusb-1.0-0")  # no -q: an early exit would fail the pipe
if ((${#need_apt[@]})); then
  if [[ "$(id -u)" == 0 ]]; then
    echo "[bootstrap] installing Debian packages: ${need_apt[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null
  else
    echo "error: missing system packages. Run:  sudo apt-get install -y ${need_apt[*]}" >&2
    exit 1
  fi
fi

if [[ ! -x .venv/bin/python ]]; then
  echo "[bootstrap] creating .venv"
  "$PYTHON" -m venv .venv
fi
# Exactly the versions CI tested: requirements.lock (every transitive package, pip / setuptools / wheel
# too; refreshed by scripts/lock.sh) constrains the loose requirements.txt / requirements-test.txt.
lock=requirements.lock
stamp=.venv/.regtr_ros_installed
want="$(cat setup.py setup.cfg requirements.txt requirements-test.txt "$lock" | sha256sum | cut -d' ' -f1)"
# The install takes ~7 GiB in .venv (torch with its CUDA libraries, open3d) and, while pip works, ~3 GiB of downloads
# and their unpacked copies in $TMPDIR (default /tmp): 10.3 GiB at the peak of a fresh clone's .ci/run, measured on
# one disk (df every 3 s); the check below asks for 12.
# --no-cache-dir keeps pip from storing one more copy in ~/.cache/pip.
free_gib() { df -Pk "$1" | awk 'NR == 2 {printf "%d", $4 / 1048576}'; }
check_space() {
  local tmp="${TMPDIR:-/tmp}" need_here=12 need_tmp=0
  if [[ "$(stat -c %d "$REPO")" != "$(stat -c %d "$tmp")" ]]; then need_here=8; need_tmp=4; fi
  if (( $(free_gib "$REPO") < need_here )); then
    echo "error: installing needs about $need_here GiB free on the disk of $REPO, $(free_gib "$REPO") GiB are free" >&2
    exit 1
  fi
  if (( need_tmp && $(free_gib "$tmp") < need_tmp )); then
    echo "error: installing needs about $need_tmp GiB free in $tmp for pip's downloads, $(free_gib "$tmp") GiB are" \
         "free; point TMPDIR at a larger disk" >&2
    exit 1
  fi
}
if [[ ! -f "$stamp" || "$(cat "$stamp")" != "$want" ]] || ! .venv/bin/python -c 'import regtr_core, msg_tools, regtr_ros' 2>/dev/null; then
  check_space
  echo "[bootstrap] installing regtr_ros (editable) and its dependencies at the versions of $lock into .venv (first run downloads ~3 GB)"
  .venv/bin/python -m pip install -q --no-cache-dir -c "$lock" pip setuptools wheel
  .venv/bin/python -m pip install -q --no-cache-dir -c "$lock" --build-constraint "$lock" -e ".[test]"
  echo "$want" > "$stamp"
fi
# tf2_msgs/msg/TFMessage has no wheel: build its type support from the ROS 2 Jazzy generator wheels
# (build/rosidl_tools, build/tf2_msgs; one .pth in .venv), so the node can publish /tf. Quick no-op when up to date.
bash scripts/build_tf2_msgs.sh .venv/bin/python

# ROS 2 over DDS stays on this machine, on a domain of our own.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"
export PATH="$REPO/.venv/bin:$PATH"
