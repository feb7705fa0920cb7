#!/usr/bin/env bash
# Runs the Open Job Description job scripts/farm/openjd.yaml end to end on this machine with
# `openjd run` (pip's openjd-cli, installed into a venv here when missing): a pilot per frame,
# Parts partial renders per frame, a merge per frame, on tests/data/blob_sequence.toml
# (three frames); then checks each merged frame against one machine's render of the same
# passes with the same pilot (they must agree to float rounding).
#   scripts/farm/openjd.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${OPENJD_VENV:-/tmp/nulltrack-openjd-venv}
if [ ! -x "$venv/bin/openjd" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q openjd-cli
fi
# NULLTRACK_BIN: a built binary (the test suite's); else this checkout's, built now.
bin=${NULLTRACK_BIN:-}
if [ -z "$bin" ]; then
    cargo build --release -q
    bin=$PWD/target/release/nulltrack
fi
scene=$PWD/tests/data/blob_sequence.toml
out=$(realpath -m "${1:-/tmp/nulltrack-openjd}")
rm -rf "$out" && mkdir -p "$out"
args="--res 96x64 --spp 16 --pass-spp 2"
start=$(date +%s%N)
"$venv/bin/openjd" run scripts/farm/openjd.yaml --step Merge --run-dependencies \
    -p "Nulltrack=$bin" -p "Scene=$scene" -p "OutDir=$out" -p Frames=1-3 -p Parts=3 \
    -p "RenderArgs=$args" > "$out/openjd.log" 2>&1 || { tail -40 "$out/openjd.log"; exit 1; }
echo "openjd run: 3 frames x (pilot, 3 partial renders, merge) in $(( ($(date +%s%N) - start) / 1000000 )) ms"
for f in 1 2 3; do
    n=$(printf %04d $f)
    # shellcheck disable=SC2086
    "$bin" render "$scene" $args --frames "$f-$f" --majorant "$out/pilot_$n.ntmaj" \
        --passes 1..8 --no-png -o "$out/single_####.exr" > /dev/null 2>&1
    line=$("$bin" compare "$out/frame_$n.exr" "$out/single_$n.exr")
    echo "frame $f: merged against one machine: $line"
    rel=$(echo "$line" | sed -E 's/.*relMSE ([^ ]+).*/\1/')
    python3 -c "import sys; sys.exit(0 if float('$rel') < 1e-10 else 1)" \
        || { echo "frame $f: the merge differs from one machine's render"; exit 1; }
done
echo "OK: every merged frame equals one machine's render"
