# Sourced by openjd.sh and slurm.sh (from the repository root): the binary (NULLTRACK_BIN, the
# test suite's, or this checkout's built now), the job's scene and render flags, and the check
# that a merged frame equals one machine's render of the same passes.
bin=${NULLTRACK_BIN:-}
if [ -z "$bin" ]; then
    . scripts/pgo.sh
    cargo build --release -q
    bin=$PWD/target/release/nulltrack
fi
scene=$PWD/tests/data/blob_sequence.toml
args="--res 96x64 --spp 16 --pass-spp 2"

# check_frame FRAME MERGED PILOT OUT: renders the frame's 8 passes on one machine from PILOT
# and fails unless MERGED equals that image.
check_frame() {
    local f=$1 merged=$2 pilot=$3 out=$4 n
    n=$(printf %04d "$f")
    # shellcheck disable=SC2086
    "$bin" render "$scene" $args --frames "$f-$f" --majorant "$pilot" --passes 1..8 --no-png \
        -o "$out/single_####.exr" > /dev/null 2>&1
    local line rel
    line=$("$bin" compare "$merged" "$out/single_$n.exr")
    echo "frame $f: merged against one machine: $line"
    rel=$(echo "$line" | sed -E 's/.*relMSE ([^ ]+).*/\1/')
    python3 -c "import sys; sys.exit(0 if float('$rel') < 1e-10 else 1)" \
        || { echo "frame $f: the merge differs from one machine's render"; exit 1; }
}
