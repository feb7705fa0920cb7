#!/usr/bin/env bash
# The quick tier, for the edit-build-test loop: formatting, the unit tests beside their sources
# and every integration test that needs no tool beside nulltrack and takes less than half a
# minute (it skips the `external::` tests, which run Blender, Slurm, OpenJD or pip's packages,
# and the three `slow::` ones), on a plain release build (no profile: the same pixels, a little
# slower). About four minutes on a 2-core machine once the build is warm; `scripts/test.sh` is
# the full suite, what CI runs.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo fmt --all --check
cargo test --release --all-targets -- --skip external:: --skip slow::
