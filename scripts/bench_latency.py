#!/usr/bin/env python3
"""End-to-end latency of one lock-step step of the node suite over DDS on loopback.

For each configuration it flies whole missions with `glo mission --latency-out` and reports,
over all steps of all missions, the median and p99 of the time from the sim node publishing a
step's gains until the last answer of that step (association, every gateway's setpoint and
LoRa configuration) has arrived back at the sim node. Step 0 is reported apart: it includes
DDS discovery (the nodes start together and match while the first step waits). "start" is the
time from launching `glo mission` until the sim has every answer of step 0 (all nodes up,
matched, and through their first step).

Usage: python3 scripts/bench_latency.py [--missions 3] [--domain-id 90]
       [--config heuristic:20:5000 ...]
(Build first: cargo build --release --workspace.) Standard library only.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GLO = os.path.join(ROOT, "target", "release", "glo")

CONFIGS = [
    ("heuristic", 2, 50),
    ("policies/glo_mappo_u2_v50.onnx", 2, 50),
    ("heuristic", 5, 400),
]


def percentile(xs, q):
    xs = sorted(xs)
    k = min(len(xs) - 1, max(0, int(round(q * (len(xs) - 1)))))
    return xs[k]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--missions", type=int, default=3, help="missions per configuration")
    ap.add_argument("--domain-id", type=int, default=90, help="DDS domain of the runs")
    ap.add_argument("--config", action="append", default=[], metavar="POLICY:U:V",
                    help="a configuration to run instead of the default ones (repeatable), e.g. "
                         "heuristic:20:5000")
    args = ap.parse_args()
    configs = CONFIGS
    if args.config:
        configs = []
        for c in args.config:
            policy, u, v = c.rsplit(":", 2)
            configs.append((policy, int(u), int(v)))
    if not os.path.isfile(GLO):
        sys.exit(f"{GLO} not found: cargo build --release --workspace")
    print("| policy | U | V | steps | median (ms) | p99 (ms) | max (ms) | step 0, mean (ms) | start, mean (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for policy, u, v in configs:
        lat, first, start = [], [], []
        for k in range(args.missions):
            with tempfile.TemporaryDirectory() as d:
                out = os.path.join(d, "lat.json")
                cmd = [GLO, "mission", "--json", "--policy", policy, "--uavs", str(u), "--eds", str(v),
                       "--seed", str(7 + k), "--domain-id", str(args.domain_id), "--latency-out", out]
                launched = time.time()
                subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                rec = json.load(open(out))
                steps = rec["step_us"]
                start.append(rec["step0_done_unix_s"] - launched)
                first.append(steps[0] / 1000)
                lat += steps[1:]
        ms = [x / 1000 for x in lat]
        name = os.path.basename(policy)
        print(f"| {name} | {u} | {v} | {len(ms)} | {statistics.median(ms):.3f} | {percentile(ms, 0.99):.3f} | {max(ms):.3f} | {statistics.mean(first):.1f} | {statistics.mean(start):.2f} |")


if __name__ == "__main__":
    main()
