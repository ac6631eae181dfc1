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
# Debian packages some tests need, installed when run as root (as in CI); elsewhere those tests
# say they skipped and name the packages.
# - nftables: the lossy links of tests/cli_multihost.rs and scripts/bench_links.py (the kernel here
#   has no netem).
# - Fast DDS 2.9 (ROS 2's default middleware), fastddsgen (Java), cmake and g++: the Fast DDS peer
#   of tests/fastdds/, which tests/python/test_fastdds_interop.py builds and flies beside the suite.
apt_install() { # PACKAGE... ; returns non-zero when apt could not install them
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 \
         && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null 2>&1; }
}
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  if ! command -v nft >/dev/null; then
    echo "== installing nftables (apt)"
    apt_install nftables || echo "could not install nftables: the lossy-link test will skip"
  fi
  FASTDDS_PKGS="libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools cmake g++ make"
  if ! command -v fastddsgen >/dev/null || ! command -v cmake >/dev/null \
     || [ ! -e /usr/include/fastdds/dds/domain/DomainParticipant.hpp ]; then
    echo "== installing Fast DDS 2.9, fastddsgen and cmake (apt)"
    # shellcheck disable=SC2086
    apt_install $FASTDDS_PKGS || echo "could not install $FASTDDS_PKGS: the Fast DDS tests will skip"
  fi
fi
echo "== installing pinned Python dependencies"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
echo "== building glo_env (PyO3) into .venv"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" \
  maturin develop --release --quiet -m nodes/glo-py/Cargo.toml
echo "== installing glo-train (policies/) into .venv"
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e policies
.venv/bin/python -c "import glo_env, glo_train; print('glo_env and glo_train ready')"
