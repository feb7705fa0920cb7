#!/usr/bin/env bash
# The whole test suite: set-up, formatting, lints, then every test (release build: the
# statistical render tests need optimised code).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo fmt --check
cargo clippy --release --all-targets -- -D warnings
cargo test --release
