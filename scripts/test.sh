#!/usr/bin/env bash
# Runs every test of the project, setting up what the tests need first.
# Usage: bash scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== format"
cargo fmt --all -- --check

echo "== lint"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== tests (release: the property tests run whole episodes)"
cargo test --workspace --all-targets --release --locked
