#!/usr/bin/env bash
# Sets up everything on a fresh machine: the Python virtual environment `.venv` with the pinned
# dependencies (requirements.txt) and the `glo_env` bindings built from the Rust model.
# Needs cargo and python3 (>= 3.10) with venv. Usage: bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "== creating .venv"
  "$PY" -m venv .venv
fi
echo "== installing pinned Python dependencies"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
echo "== building glo_env (PyO3) into .venv"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" \
  maturin develop --release --quiet -m nodes/glo-py/Cargo.toml
.venv/bin/python -c "import glo_env; print('glo_env ready:', glo_env.__file__)"
