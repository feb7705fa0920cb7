#!/usr/bin/env bash
# The whole test suite: set-up (with the scheduler tests' tools), formatting, lints, the API docs (`cargo doc`, warnings
# denied), then every test (release build: the statistical render tests need optimised code), the `external::` ones
# included, then the Python module installed with `pip install .` into the test venv and its pytest suite. Ends with
# one line counting all tests. `scripts/test-quick.sh` is the quick tier.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --tests
# The release build, with profile-guided optimisation (what users run, and what the tests test).
. scripts/pgo.sh
cargo fmt --all --check
cargo clippy --release --workspace --all-targets -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --release --no-deps --quiet -p nulltrack
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo test --release --all-targets 2>&1 | tee "$log"
py=${NULLTRACK_PY_VENV:-/tmp/nulltrack-py-venv}
"$py/bin/pip" install -q .
(cd python/tests && NULLTRACK_BIN="$PWD/../../target/release/nulltrack" "$py/bin/python" -m pytest -q -p no:cacheprovider .) 2>&1 |
    tee -a "$log"
# cargo's "test result: ok. N passed; M failed" and pytest's "M failed, N passed in S s".
awk '/^test result:|^[0-9]+ (passed|failed)/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
