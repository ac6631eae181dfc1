#!/usr/bin/env python3
"""End-to-end latency of one lock-step step of the node suite over DDS on loopback.

For each configuration it flies whole missions with `glo mission --latency-out` and reports,
over all steps of all missions, the median and p99 of the time from the sim node publishing a
step's gains until the last answer of that step (association, every gateway's setpoint and
LoRa configuration) has arrived back at the sim node. Step 0 is reported apart: it includes
DDS discovery (the nodes start together and match while the first step waits).

Usage: python3 scripts/bench_latency.py [--missions 3] [--domain-id 90]
(Build first: cargo build --release --workspace.) Standard library only.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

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
    args = ap.parse_args()
    if not os.path.isfile(GLO):
        sys.exit(f"{GLO} not found: cargo build --release --workspace")
    print("| policy | U | V | steps | median (ms) | p99 (ms) | max (ms) | step 0, mean (ms) |")
    print("|---|---|---|---|---|---|---|---|")
    for policy, u, v in CONFIGS:
        lat, first = [], []
        for k in range(args.missions):
            with tempfile.TemporaryDirectory() as d:
                out = os.path.join(d, "lat.json")
                cmd = [GLO, "mission", "--json", "--policy", policy, "--uavs", str(u), "--eds", str(v),
                       "--seed", str(7 + k), "--domain-id", str(args.domain_id), "--latency-out", out]
                subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                steps = json.load(open(out))["step_us"]
                first.append(steps[0] / 1000)
                lat += steps[1:]
        ms = [x / 1000 for x in lat]
        name = os.path.basename(policy)
        print(f"| {name} | {u} | {v} | {len(ms)} | {statistics.median(ms):.3f} | {percentile(ms, 0.99):.3f} | {max(ms):.3f} | {statistics.mean(first):.1f} |")


if __name__ == "__main__":
    main()
