#!/usr/bin/env bash
# Renders the default scene (after installing what the build needs).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo run --release --quiet -- info scenes/assets/smoke_plume_res64_f60_full.vdb
