# Sourced (from the repository root) before a release build: profile-guided optimisation.
# Makes target/pgo/nulltrack.profdata if the sources or the compiler changed since it was made
# (an instrumented build in target/pgo/gen, then small renders of the shipped scenes: about
# two and a half minutes on a 2-core machine), and exports the cargo variable that adds
# `-C profile-use` to .cargo/config.toml's flags, so every `cargo build/test/clippy --release`
# after it builds with the profile. The same pixels as a build without it, at 0.81x-0.88x the
# wall time (docs/building.md).
# Without rustup's llvm-tools (and no way to add them) it says so and changes nothing: a plain
# `cargo build --release` is the same renderer, slower.
#   . scripts/pgo.sh
pgo_host=$(rustc -vV | sed -n 's/^host: //p')
pgo_tools=$(rustc --print sysroot)/lib/rustlib/$pgo_host/bin
if [ ! -x "$pgo_tools/llvm-profdata" ] && command -v rustup >/dev/null; then
    echo "pgo: adding rustup's llvm-tools (llvm-profdata)" >&2
    rustup component add llvm-tools >/dev/null 2>&1 || true
fi
if [ -x "$pgo_tools/llvm-profdata" ]; then
    pgo_dir=$PWD/target/pgo
    # What the profile was made from: the sources cargo compiles, and the compiler.
    pgo_key=$({ rustc -vV; find src cpp build.rs Cargo.toml Cargo.lock .cargo scripts/pgo.sh \
        -type f | LC_ALL=C sort | xargs sha1sum; } | sha1sum | cut -c1-40)
    if [ ! -f "$pgo_dir/nulltrack.profdata" ] || [ "$(cat "$pgo_dir/key" 2>/dev/null)" != "$pgo_key" ]; then
        echo "pgo: making the profile (an instrumented build, then the shipped scenes, small)" >&2
        rm -rf "$pgo_dir/raw"
        pgo_var=CARGO_TARGET_$(echo "$pgo_host" | tr a-z- A-Z_)_RUSTFLAGS
        env "$pgo_var=-Cprofile-generate=$pgo_dir/raw" \
            cargo build --release --quiet --target-dir "$pgo_dir/gen" --bin nulltrack
        for pgo_scene in plume_vdb plume_detail cloud_vdb coloured_smoke fire fire_motion; do
            "$pgo_dir/gen/release/nulltrack" render "scenes/$pgo_scene.toml" --res 128x128 \
                --spp 16 --no-png -o "$pgo_dir/train.exr" >/dev/null 2>&1 ||
                echo "pgo: the training render of $pgo_scene failed" >&2
        done
        "$pgo_dir/gen/release/nulltrack" render scenes/procedural_cloud.toml --res 64x64 \
            --spp 4 --no-png -o "$pgo_dir/train.exr" >/dev/null 2>&1 ||
            echo "pgo: the training render of procedural_cloud failed" >&2
        "$pgo_tools/llvm-profdata" merge -o "$pgo_dir/nulltrack.profdata" "$pgo_dir"/raw/*.profraw
        rm -rf "$pgo_dir/raw" "$pgo_dir"/train*.exr
        echo "$pgo_key" >"$pgo_dir/key"
    fi
    # Test builds (cfg(test)) compile some functions otherwise than the profiled binary did:
    # they build without their counts, and need not say so once per function.
    export "CARGO_TARGET_$(echo "$pgo_host" | tr a-z- A-Z_)_RUSTFLAGS=-Cprofile-use=$pgo_dir/nulltrack.profdata -Cllvm-args=-no-pgo-warn-mismatch"
else
    echo "pgo: no llvm-profdata (rustup's llvm-tools): building without profile-guided optimisation" >&2
fi
