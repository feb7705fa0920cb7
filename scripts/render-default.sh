#!/usr/bin/env bash
# Renders the default scene (after installing what the build needs): Blender's smoke plume,
# two of its grids combined with fbm detail, unbaked. Writes scenes/plume_detail.exr and .png.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
. scripts/pgo.sh
cargo run --release --quiet -- render scenes/plume_detail.toml "$@"
