#!/usr/bin/env bash
# The efficiency table against Mitsuba 3 and Cycles (scripts/peers.py): makes a Python 3.13
# virtual environment with `bpy` (Blender 5 as a module, ~400 MB) and `mitsuba` on first use,
# and installs Debian's blender (3.4.1, the Cycles of many studio pipelines) if it is missing.
#   scripts/peers.sh [--runs 3] [--out DIR] [--png DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${PEERS_VENV:-$HOME/.cache/nulltrack-peers}
if [ ! -x "$venv/bin/python" ]; then
    python=$(command -v python3.13 || ls "$HOME"/.pyenv/versions/3.13*/bin/python3.13 | head -1)
    "$python" -m venv "$venv"
    "$venv/bin/pip" install --quiet bpy mitsuba numpy
fi
if ! command -v blender >/dev/null; then
    [ "$(id -u)" = 0 ] || { echo "installing Debian's blender needs root (or: sudo apt-get install blender)" >&2; exit 1; }
    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q blender
fi
# nulltrack as it ships: the release build with profile-guided optimisation.
. scripts/pgo.sh
cargo build --release --quiet
exec "$venv/bin/python" scripts/peers.py "$@"
