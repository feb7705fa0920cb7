#!/usr/bin/env bash
# The quick tier, for the edit-build-test loop: formatting, the unit tests beside their sources
# and every integration test that needs no tool beside nulltrack (it skips the `external::`
# tests: Blender, Slurm, OpenJD and pip's packages), on a plain release build (no profile:
# the same pixels, a little slower). A few minutes on a 2-core machine once the build is warm;
# `scripts/test.sh` is the full suite, what CI runs.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo fmt --all --check
cargo test --release --all-targets -- --skip external::
