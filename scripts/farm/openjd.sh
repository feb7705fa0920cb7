#!/usr/bin/env bash
# Runs the Open Job Description job scripts/farm/openjd.yaml end to end on this machine with
# `openjd run` (pip's openjd-cli in $OPENJD_VENV: scripts/setup.sh --tests installs it): a pilot per frame,
# Parts partial renders per frame, a merge per frame, on tests/data/blob_sequence.toml
# (three frames); then checks each merged frame against one machine's render of the same
# passes with the same pilot (they must agree to float rounding).
#   scripts/farm/openjd.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${OPENJD_VENV:-/tmp/nulltrack-openjd-venv}
if [ ! -x "$venv/bin/openjd" ]; then
    echo "openjd.sh: no $venv/bin/openjd: run scripts/setup.sh --tests (it installs openjd-cli there)" >&2
    exit 1
fi
# shellcheck source=scripts/farm/common.sh
. scripts/farm/common.sh
out=$(realpath -m "${1:-/tmp/nulltrack-openjd}")
rm -rf "$out" && mkdir -p "$out"
start=$(date +%s%N)
"$venv/bin/openjd" run scripts/farm/openjd.yaml --step Merge --run-dependencies \
    -p "Nulltrack=$bin" -p "Scene=$scene" -p "OutDir=$out" -p Frames=1-3 -p Parts=3 \
    -p "RenderArgs=$args" > "$out/openjd.log" 2>&1 || { tail -40 "$out/openjd.log"; exit 1; }
echo "openjd run: 3 frames x (pilot, 3 partial renders, merge) in $(( ($(date +%s%N) - start) / 1000000 )) ms"
for f in 1 2 3; do
    n=$(printf %04d $f)
    check_frame "$f" "$out/frame_$n.exr" "$out/pilot_$n.ntmaj" "$out"
done
echo "OK: every merged frame equals one machine's render"
