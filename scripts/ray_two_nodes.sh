#!/usr/bin/env bash
# A glo-experiments sweep on a two-node Ray cluster on this machine: the path a user with a
# cluster takes (--address), shown with two Ray nodes of one CPU each.
#
#   bash scripts/ray_two_nodes.sh [FIGURE] [BUDGET] [OUT]      (default: fig7 smoke target/ray_two_nodes)
#
# Starts a head node (`ray start --head --num-cpus 1 --block`) and a worker node that joins it
# (`ray start --address HEAD --num-cpus 1 --block`), in one Ray session with the ports Ray picks,
# both on this machine's node IP, waits until the cluster has 2 CPUs on 2 nodes, runs
# `glo-experiments FIGURE --budget BUDGET --address HEAD --out OUT`, and stops both nodes by the
# PIDs this script started (each `--block` node takes its own processes down when it ends).
set -euo pipefail
cd "$(dirname "$0")/.."
FIG=${1:-fig7}
BUDGET=${2:-smoke}
OUT=${3:-target/ray_two_nodes}
PORT=${RAY_PORT:-6391}
RAY=.venv/bin/ray
# The head is addressed by this machine's node IP, the one Ray itself advertises.
HEAD="$(hostname -I | awk '{print $1}'):$PORT"
export PYTHONPATH="$PWD/policies${PYTHONPATH:+:$PYTHONPATH}"
# Ray 2.60 clusters started by `ray start` take token authentication: a random token of this
# demo's own (Python's secrets module, in a file beside OUT, mode 600), shared by both nodes and
# the sweep's driver through RAY_AUTH_TOKEN_PATH.
mkdir -p "$(dirname "$OUT")"
case "$OUT" in /*) TOKEN="$OUT.auth_token" ;; *) TOKEN="$PWD/$OUT.auth_token" ;; esac
export RAY_AUTH_MODE=token RAY_AUTH_TOKEN_PATH="$TOKEN"
if [ ! -s "$RAY_AUTH_TOKEN_PATH" ]; then
  (umask 077; .venv/bin/python -c "import secrets; print(secrets.token_hex(32))" > "$RAY_AUTH_TOKEN_PATH")
fi
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
"$RAY" start --head --port "$PORT" --num-cpus 1 --include-dashboard false --disable-usage-stats --block > "$OUT.head.log" 2>&1 &
pids+=($!)
for _ in $(seq 60); do
  timeout 20 .venv/bin/python -c "import ray; ray.init(address='$HEAD', log_to_driver=False); ray.shutdown()" >/dev/null 2>&1 && break
  sleep 1
done
"$RAY" start --address "$HEAD" --num-cpus 1 --disable-usage-stats --block > "$OUT.worker.log" 2>&1 &
pids+=($!)
for _ in $(seq 60); do
  n=$(timeout 20 .venv/bin/python -c "import ray; ray.init(address='$HEAD', log_to_driver=False); print(len([x for x in ray.nodes() if x['Alive']]), int(ray.cluster_resources().get('CPU', 0))); ray.shutdown()" 2>/dev/null || echo "0 0")
  [ "$n" = "2 2" ] && break
  sleep 1
done
echo "ray cluster: nodes, CPUs = $n"
[ "$n" = "2 2" ] || { echo "the two-node cluster did not come up" >&2; exit 1; }
.venv/bin/glo-experiments "$FIG" --budget "$BUDGET" --address "$HEAD" --out "$OUT"
