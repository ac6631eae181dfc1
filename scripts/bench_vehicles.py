#!/usr/bin/env python3
"""What the vehicle-model mismatch costs: the shipped policy flown through stand-in PX4s.

For each vehicle dynamics preset (`ideal`: the vehicle lands exactly on each setpoint; `mild`
and `rough`: a position loop with bounded speed and acceleration, a response lag, position
noise and, for `rough`, wind and gusts; see `vehicle_node --help` and
nodes/glo-nodes/src/dynamics.rs) and each seed, it flies one mission with

    glo mission --json --px4-dds --vehicle-dynamics PRESET --vehicle-seed S --seed S [--policy P]

(the gateways command the stand-in PX4s over uXRCE-DDS topics, and the sim takes the UAVs'
positions from their VehicleLocalPosition, in lock step on sim time, so every row is exactly
reproducible), and `glo episode --json --seed S` beside it (the model's own flight). The seed
is both the scenario's (the ED layout) and the dynamics' (noise, gusts). It reports, per
preset, the mean and a 95 % t-interval over the seeds of: EE (eq. 22's time average and the
global EE, Mbit/J), EDs served (time average of associated EDs), UAVs arrived at the CS,
D_safe events (UAV-steps closer than D_safe) and UAV-steps outside the area.

Writes CSV (one row per mission) and a Markdown table. Usage:

    python3 scripts/bench_vehicles.py [--presets ideal mild rough] [--seeds 7 41 233 490 688]
        [--policy policies/glo_mappo_u2_v50.onnx] [--out results/vehicles]

(Build first: cargo build --release --workspace.) Needs tqdm for the progress bar.
"""

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys

from tqdm import tqdm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GLO = os.path.join(ROOT, "target", "release", "glo")
FIELDS = [
    ("ee_mbit_per_j", "EE (Mbit/J)"),
    ("ee_global_mbit_per_j", "EE global (Mbit/J)"),
    ("associated_mean", "EDs served"),
    ("arrived", "arrived"),
    ("collisions", "D_safe events"),
    ("outside_area", "outside the area"),
]
# Two-sided 95 % Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def mean_ci(xs):
    """Mean and the half-width of its 95 % t-interval (0 for one value)."""
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, T95.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))


def run_json(args):
    r = subprocess.run([GLO, *args], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"glo {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["ideal", "mild", "rough"],
                    help="vehicle dynamics presets (or dynamics TOML files) to fly, in table order")
    ap.add_argument("--seeds", nargs="+", type=int, default=[7, 41, 233, 490, 688],
                    help="scenario and dynamics seeds; one mission per preset and seed")
    ap.add_argument("--policy", default="policies/glo_mappo_u2_v50.onnx",
                    help="policy of every gateway, for the missions and the episodes alike "
                         "(default: the shipped one, glo mission's default)")
    ap.add_argument("--velocity-feed-forward", action="store_true",
                    help="the gateways send each move's velocity as feed-forward (glo mission "
                         "--velocity-feed-forward); the rows are labelled PRESET+ff")
    ap.add_argument("--domain-id", type=int, default=97, help="DDS domain of the missions")
    ap.add_argument("--out", default=os.path.join(ROOT, "results", "vehicles"),
                    help="directory for vehicles.csv and vehicles.md (vehicles_ff.* with "
                         "--velocity-feed-forward)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    policy = ["--policy", a.policy]
    ff = ["--velocity-feed-forward"] if a.velocity_feed_forward else []
    tag = "_ff" if ff else ""
    label = {p: p + ("+ff" if ff else "") for p in a.presets}
    rows = []
    episodes = {}
    jobs = [(p, s) for p in a.presets for s in a.seeds]
    for preset, seed in tqdm(jobs, desc="missions", unit="mission"):
        if seed not in episodes:
            episodes[seed] = run_json(["episode", "--json", "--seed", str(seed), *policy])
        m = run_json(["mission", "--json", "--px4-dds", "--vehicle-dynamics", preset,
                      "--vehicle-seed", str(seed), "--seed", str(seed), "--domain-id", str(a.domain_id),
                      *policy, *ff])
        row = {"preset": label[preset], "seed": seed, "policy": m["policy"]}
        for k, _ in FIELDS:
            row[k] = m[k]
            row[f"episode_{k}"] = episodes[seed][k]
        row["equals_episode"] = all(
            abs(m[k] - episodes[seed][k]) <= 1e-6 * max(abs(m[k]), abs(episodes[seed][k]), 1e-300)
            for k, _ in FIELDS)
        row["lost_steps"] = sum(m["vehicles"]["lost_steps"])
        row["refused_reports"] = sum(m["vehicles"]["refused_reports"])
        rows.append(row)
    with open(os.path.join(a.out, f"vehicles{tag}.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"Policy `{rows[0]['policy']}`, seeds {' '.join(map(str, a.seeds))}: mean ± 95 % t-interval "
        f"over {len(a.seeds)} missions per row (lock step, PX4 over uXRCE-DDS, stand-in vehicles).",
        "",
        "| vehicle | " + " | ".join(h for _, h in FIELDS) + " |",
        "|---" * (len(FIELDS) + 1) + "|",
    ]
    def table_row(name, get):
        cells = []
        for k, _ in FIELDS:
            m, h = mean_ci([get(r, k) for r in rows if r["preset"] == name])
            cells.append(f"{m:.3f} ± {h:.3f}" if k.startswith("ee") else f"{m:.2f} ± {h:.2f}")
        return cells
    model_rows = [r for r in rows if r["preset"] == label[a.presets[0]]]
    cells = []
    for k, _ in FIELDS:
        m, h = mean_ci([r[f"episode_{k}"] for r in model_rows])
        cells.append(f"{m:.3f} ± {h:.3f}" if k.startswith("ee") else f"{m:.2f} ± {h:.2f}")
    lines.append("| model (`glo episode`) | " + " | ".join(cells) + " |")
    for p in a.presets:
        lines.append(f"| {label[p]} | " + " | ".join(table_row(label[p], lambda r, k: r[k])) + " |")
    equal = {label[p]: sum(r["equals_episode"] for r in rows if r["preset"] == label[p]) for p in a.presets}
    lines += ["", "Missions equal to `glo episode` to 1e-6 (every figure above): "
              + ", ".join(f"{p} {n}/{len(a.seeds)}" for p, n in equal.items()) + "."]
    lost = sum(r["lost_steps"] for r in rows)
    refused = sum(r["refused_reports"] for r in rows)
    lines += ["", f"Vehicle positions lost in {lost} UAV-steps and refused {refused} times over all missions.",
              "", "Command: `python3 scripts/bench_vehicles.py " + " ".join(sys.argv[1:]) + "`"]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(a.out, f"vehicles{tag}.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
