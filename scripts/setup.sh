#!/usr/bin/env bash
# Sets up everything on a fresh machine: the Python virtual environment `.venv` with the pinned
# dependencies (requirements.txt), the `glo_env` bindings built from the Rust model, and the
# `glo-train` package (policies/).
# Needs cargo and python3 (>= 3.10) with venv. Usage: bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "== creating .venv"
  "$PY" -m venv .venv
fi
# nftables makes the lossy links of tests/cli_multihost.rs and scripts/bench_links.py (the kernel
# here has no netem); installed from Debian when run as root, else that test says it skipped.
if [ "$(id -u)" = 0 ] && ! command -v nft >/dev/null && command -v apt-get >/dev/null; then
  echo "== installing nftables (apt)"
  { DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nftables >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 \
         && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nftables >/dev/null 2>&1; }; } \
    || echo "could not install nftables: the lossy-link test will skip"
fi
echo "== installing pinned Python dependencies"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
echo "== building glo_env (PyO3) into .venv"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" \
  maturin develop --release --quiet -m nodes/glo-py/Cargo.toml
echo "== installing glo-train (policies/) into .venv"
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e policies
.venv/bin/python -c "import glo_env, glo_train; print('glo_env and glo_train ready')"
