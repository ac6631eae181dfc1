#!/usr/bin/env bash
# The cross-check against EPyMARL (issue 13, item 2): glo-train's six learners and EPyMARL's on the
# same environment, scenario, layouts and budget; learning curves side by side (one PNG per
# algorithm) and a table (CSV + markdown).
#
#   EPYMARL_DIR=/path/to/epymarl bash scripts/epymarl_check.sh [--short] [--algs mappo,qmix]
#       [--seeds 1,2,3] [--steps 1e5] [--set KEY=VALUE ...] [--jobs N] [--resume] [--out DIR] [--work DIR]
#
# --algs items are ALG[:STEPS[:SEED+SEED...]] (e.g. mappo:1e5:1+2,qmix:4e4:1), the others taking
# --steps and --seeds; --jobs N runs N trainings at a time; --resume skips the runs WORK/runs.jsonl
# has finished with the same config (a stopped check goes on where it stopped).
# EPYMARL_DIR: a checkout of uoe-agents/epymarl at commit cbc38c0 (not on PyPI). Without it the
# script tries to clone that commit from GitHub and stops, saying so, when it cannot.
# What it does:
#  1. copies EPYMARL_DIR to a temporary folder (EPYMARL_DIR is never written) and patches the copy:
#     src/envs/__init__.py imports smaclite (not on PyPI) at the top: wrapped in try/except
#     ImportError; the GLo environment registered as REGISTRY["glo"] (glo_env.epymarl); our env
#     config policies/epymarl/glo.yaml copied to src/config/envs/glo.yaml (--env-config=glo);
#  2. EPyMARL's Python: EPYMARL_VENV (default target/epymarl-venv, under the ignored target/), a
#     venv of .venv's Python that sees .venv's packages (torch, numpy, gymnasium, pyyaml,
#     cloudpickle, glo_env) through a .pth file and gets what EPyMARL needs beyond them (sacred) from
#     PyPI; .venv and requirements.txt are left alone;
#  3. runs scripts/epymarl_check.py run (each algorithm x seed, ours and EPyMARL's, --jobs at a time,
#     niced) into WORK/runs, then scripts/epymarl_check.py report into OUT.
# Defaults: the six algorithms, seeds 1,2,3, 1e5 env steps, the mission scenario (U=2, V=50, T=400),
# WORK=target/epymarl_check/full, OUT=results/epymarl_check. --short (CI, a few minutes on 2 cores):
# mappo and qmix, seed 1, 3,200 steps of a 40-step scenario (--set time.steps=40),
# WORK=target/epymarl_check/short, OUT=WORK/report.
set -euo pipefail
CALLER=$PWD
abspath() { case "$1" in /*) echo "$1" ;; *) echo "$CALLER/$1" ;; esac; }
cd "$(dirname "$0")/.."
ROOT=$PWD
EPYMARL_COMMIT=cbc38c09588064eab978501d0f12c2cf58fa7fc2
EPYMARL_URL=https://github.com/uoe-agents/epymarl.git

SHORT=0 ALGS="" SEEDS="" STEPS="" OUT="" WORK="" JOBS=1 RESUME=() SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --short) SHORT=1 ;;
    --algs) ALGS=$2; shift ;;
    --seeds) SEEDS=$2; shift ;;
    --steps) STEPS=$2; shift ;;
    --set) SETS+=(--set "$2"); shift ;;
    --jobs) JOBS=$2; shift ;;
    --resume) RESUME=(--resume) ;;
    --out) OUT=$2; shift ;;
    --work) WORK=$2; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "epymarl_check: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
if [ "$SHORT" = 1 ]; then
  ALGS=${ALGS:-mappo,qmix} SEEDS=${SEEDS:-1} STEPS=${STEPS:-3200}
  [ ${#SETS[@]} -gt 0 ] || SETS=(--set time.steps=40)
  WORK=${WORK:-$ROOT/target/epymarl_check/short}
  OUT=${OUT:-$WORK/report}
else
  ALGS=${ALGS:-mappo,ippo,maa2c,coma,vdn,qmix} SEEDS=${SEEDS:-1,2,3} STEPS=${STEPS:-1e5}
  WORK=${WORK:-$ROOT/target/epymarl_check/full}
  OUT=${OUT:-$ROOT/results/epymarl_check}
fi
WORK=$(abspath "$WORK") OUT=$(abspath "$OUT")
[ -z "${EPYMARL_DIR:-}" ] || EPYMARL_DIR=$(abspath "$EPYMARL_DIR")
[ -x .venv/bin/python ] || { echo "epymarl_check: .venv is missing: run bash scripts/setup.sh first" >&2; exit 1; }
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)

TMP=$(mktemp -d "${TMPDIR:-/tmp}/glo-epymarl.XXXXXX")
trap 'rm -rf "$TMP"' EXIT

# --- 1. EPyMARL, copied and patched
if [ -z "${EPYMARL_DIR:-}" ]; then
  echo "== EPYMARL_DIR is not set: trying to clone $EPYMARL_URL at $EPYMARL_COMMIT"
  if command -v git >/dev/null && timeout 120 git clone --quiet "$EPYMARL_URL" "$TMP/clone" 2>/dev/null \
      && git -C "$TMP/clone" checkout --quiet "$EPYMARL_COMMIT" 2>/dev/null; then
    EPYMARL_DIR=$TMP/clone
  else
    echo "epymarl_check: EPYMARL_DIR is not set and $EPYMARL_URL could not be cloned (no network?)." >&2
    echo "  Set EPYMARL_DIR to a checkout of uoe-agents/epymarl at commit $EPYMARL_COMMIT." >&2
    exit 1
  fi
fi
[ -f "$EPYMARL_DIR/src/main.py" ] && [ -f "$EPYMARL_DIR/src/envs/__init__.py" ] \
  || { echo "epymarl_check: $EPYMARL_DIR is not an EPyMARL checkout (no src/main.py)" >&2; exit 1; }
SRC=$TMP/epymarl
mkdir -p "$SRC"
cp -r "$EPYMARL_DIR/src" "$SRC/src"
chmod -R u+w "$SRC"
cp policies/epymarl/glo.yaml "$SRC/src/config/envs/glo.yaml"
.venv/bin/python - "$SRC/src/envs/__init__.py" <<'PY'
import sys
path = sys.argv[1]
text = open(path).read()
old = "from .smaclite_wrapper import SMACliteWrapper\n"
if old not in text:
    sys.exit(f"epymarl_check: {path} has no line {old!r}: not EPyMARL cbc38c0?")
text = text.replace(old, "try:  # patched by GLo's scripts/epymarl_check.sh: smaclite is not on PyPI\n"
                         "    from .smaclite_wrapper import SMACliteWrapper\n"
                         "except ImportError:\n"
                         "    SMACliteWrapper = None\n")
text += '''

# registered by GLo's scripts/epymarl_check.sh: --env-config=glo (glo_env.epymarl)
def glo_fn(**kwargs) -> MultiAgentEnv:
    from glo_env.epymarl import GloEpymarlEnv

    return GloEpymarlEnv(**kwargs)


REGISTRY["glo"] = glo_fn
'''
open(path, "w").write(text)
PY
echo "== EPyMARL from $EPYMARL_DIR, patched copy in $SRC"

# --- 2. EPyMARL's Python
VENV=${EPYMARL_VENV:-$ROOT/target/epymarl-venv}
if ! "$VENV/bin/python" -c "import sacred, yaml, cloudpickle, torch, glo_env" 2>/dev/null; then
  echo "== EPyMARL's Python in $VENV (.venv's packages plus sacred from PyPI)"
  BASE_PY=$(.venv/bin/python -c 'import sys; print(sys._base_executable)')
  PURELIB=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  [ -x "$VENV/bin/python" ] || "$BASE_PY" -m venv "$VENV"
  VLIB=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  echo "import site; site.addsitedir('$PURELIB')" > "$VLIB/glo_dotvenv.pth"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check sacred==0.8.7
  "$VENV/bin/python" -c "import sacred, yaml, cloudpickle, torch, glo_env" \
    || { echo "epymarl_check: $VENV cannot import sacred, yaml, cloudpickle, torch and glo_env" >&2; exit 1; }
fi

# --- 3. the runs and the report
COMMON=(--algs "$ALGS" --seeds "$SEEDS" --steps "$STEPS" --work "$WORK" ${SETS[@]+"${SETS[@]}"})
echo "== runs: $ALGS, seeds $SEEDS, $STEPS steps ${SETS[*]+${SETS[*]}} (work $WORK, $JOBS at a time)"
t0=$(date +%s)
rc=0
.venv/bin/python scripts/epymarl_check.py run "${COMMON[@]}" --epymarl "$SRC" --epymarl-python "$VENV/bin/python" \
  --jobs "$JOBS" ${RESUME[@]+"${RESUME[@]}"} || rc=$?
echo "== runs took $(( $(date +%s) - t0 )) s"
.venv/bin/python scripts/epymarl_check.py report "${COMMON[@]}" --out "$OUT"
echo "== report in $OUT"
exit $rc
