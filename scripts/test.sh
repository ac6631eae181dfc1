#!/usr/bin/env bash
# Runs every test of the project, setting up what the tests need first (scripts/setup.sh).
# Usage: bash scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== format"
cargo fmt --all -- --check

echo "== lint"
cargo clippy --workspace --all-targets --locked -- -D warnings

echo "== set-up: .venv with the pinned Python packages and the glo_env bindings"
bash scripts/setup.sh

echo "== build: glo and the node binaries (the mission and interop tests start them as processes)"
cargo build --workspace --release --locked

echo "== Rust tests (release: the property tests run whole episodes; the ONNX tests use .venv's onnxruntime)"
cargo test --workspace --all-targets --release --locked

echo "== the GLo patches' own tests in the vendored RustDDS (third_party/rustdds/GLO_PATCH.md)"
# Not a workspace member (its own style and lock file), so its tests run by manifest; only the
# patches' modules: upstream's own suite needs multicast and fixed ports.
CARGO_TARGET_DIR=target/rustdds cargo test --manifest-path third_party/rustdds/Cargo.toml --lib --locked -- \
  bounded_unsent_tests acknack_tests route_tests bounded_map_tests history_first_tests \
  preemptive_acknack_tests type_match_tests key_hash_tests

echo "== Python tests"
.venv/bin/python -m pytest -q tests/python
