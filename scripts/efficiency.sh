#!/usr/bin/env bash
# Efficiency on the two shipped Blender assets: relMSE against a 1024-spp exact-majorant render
# (cached in OUT), whole-process wall time and lookups per path, for each `--set` variant given.
#   scripts/efficiency.sh [OUT] [KEY=VALUE ...]
# e.g. scripts/efficiency.sh eff 'render.transmittance="importance"'
# Settings as in docs/measurements.md (and scripts/peers.sh): 256x256, 64 spp, depth 16, smoke at density scale 15, cloud at 10.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-efficiency}
shift || true
. scripts/pgo.sh
cargo build --release --quiet
nt=target/release/nulltrack
mkdir -p "$out"
for asset in "smoke plume_vdb 15" "cloud cloud_vdb 10"; do
    read -r name scene scale <<<"$asset"
    common=(--res 256x256 --no-png --set render.max_depth=16 --set "medium.density_scale=$scale")
    ref="$out/ref_$name.exr"
    [ -f "$ref" ] || "$nt" render "scenes/$scene.toml" "${common[@]}" --spp 1024 \
        --set 'render.majorant.source="bake"' -o "$ref" 2>/dev/null
    for variant in default "$@"; do
        sets=()
        [ "$variant" = default ] || sets=(--set "$variant")
        img="$out/${name}_$(echo "$variant" | tr -c 'A-Za-z0-9' _).exr"
        start=$EPOCHREALTIME
        log=$("$nt" render "scenes/$scene.toml" "${common[@]}" "${sets[@]}" --spp 64 -o "$img" 2>&1)
        wall=$(awk "BEGIN { print $EPOCHREALTIME - $start }")
        lookups=$(echo "$log" | grep '^pass' | tail -1 | sed 's/.*per path: \([0-9.]*\) lookups.*/\1/')
        err=$("$nt" compare "$img" "$ref" | head -1 | sed 's/.*relMSE \([^ ]*\).*/\1/')
        printf '%-6s %-40s relMSE %s  wall %.2f s  lookups/path %s\n' \
            "$name" "$variant" "$err" "$wall" "$lookups"
    done
done
