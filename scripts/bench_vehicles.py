#!/usr/bin/env python3
"""Does every UAV come home on a real vehicle? Policies flown through stand-in PX4s (issue 25).

For each vehicle dynamics preset (`ideal`: the vehicle lands exactly on each setpoint; `mild`
and `rough`: a position loop with bounded speed and acceleration, a response lag, position
noise and, for `rough`, wind and gusts; see `vehicle_node --help` and
nodes/glo-model/src/dynamics.rs), each variant and each held-out layout it flies one mission

    glo mission --json --px4-dds --vehicle-dynamics PRESET --vehicle-seed S --seed S
                --policy P --guard on|off --log-dir DIR

(the gateways command the stand-in PX4s over uXRCE-DDS topics and the sim takes the UAVs'
positions from their VehicleLocalPosition, in lock step on sim time, so every row is exactly
reproducible). The seed is both the scenario's (the ED layout) and the dynamics' (noise,
gusts); the default seeds 2001-2020 are layouts no training used (training: 7000000 + k;
evaluations during training: 1001-1005). Variants (`--variants`):

- `policy`: the learned policy alone, the return guard off (what the policy itself does);
- `policy+guard`: the same with the return guard on (glo mission's default);
- `heuristic+guard`: the heuristic, guard on;
- `heuristic`: the heuristic alone, guard off.

Per preset and variant it reports the layouts on which every UAV was home at T, the mean and a
95 % t-interval over the layouts of EDs served (time average of associated EDs), global EE and
eq. 22's EE (Mbit/J), D_safe events (UAV-steps closer than D_safe), the distance to the CS at T
of the UAV that ended farthest, and the return guard's takeovers (UAVs it flew home, from the
gateways' logs, and the steps it flew). Writes CSV (one row per mission) and a Markdown table.

    python3 scripts/bench_vehicles.py [--presets ideal mild rough] [--seeds 2001 ... 2020]
        [--policy policies/glo_mappo_u2_v50.onnx] [--variants ...] [--out results/vehicles]

(Build first: cargo build --release --workspace.) Needs tqdm for the progress bar.
"""

import argparse
import csv
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile

from tqdm import tqdm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GLO = os.environ.get("GLO_BIN", os.path.join(ROOT, "target", "release", "glo"))
VARIANTS = {
    "policy": ("POLICY", "off"),
    "policy+guard": ("POLICY", "on"),
    "heuristic+guard": ("heuristic", "on"),
    "heuristic": ("heuristic", "off"),
}
# Two-sided 95 % Student t quantiles by degrees of freedom (1.96 beyond).
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
       10: 2.228, 12: 2.179, 15: 2.131, 19: 2.093, 24: 2.064, 29: 2.045}
TAKEOVER = re.compile(r"return guard takes over.*step=(\d+)")


def t95(df):
    """The two-sided 95 % t quantile for `df` degrees of freedom (the nearest tabulated below)."""
    keys = [k for k in T95 if k <= df]
    return T95[max(keys)] if keys else 1.96


def mean_ci(xs):
    """Mean and the half-width of its 95 % t-interval (0 for one value)."""
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, t95(len(xs) - 1) * statistics.stdev(xs) / math.sqrt(len(xs))


def run_json(args):
    r = subprocess.run([GLO, *args], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"glo {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout)


def takeovers(log_dir, n_uavs, steps):
    """(UAVs the guard took over, steps it flew) from the gateways' logs of one mission of
    `steps` steps (the guard flies from its takeover to the end)."""
    took, flown = 0, 0
    for u in range(n_uavs):
        path = os.path.join(log_dir, f"gateway_{u}.log")
        if not os.path.exists(path):
            continue
        with open(path, errors="replace") as f:
            m = [TAKEOVER.search(line) for line in f]
        at = [int(x.group(1)) for x in m if x]
        if at:
            took += 1
            flown += max(0, steps - min(at))
    return took, flown


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["ideal", "mild", "rough"],
                    help="vehicle dynamics presets (or dynamics TOML files) to fly, in table order")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(2001, 2021)),
                    help="held-out scenario and dynamics seeds; one mission per preset, variant and seed")
    ap.add_argument("--policy", default="policies/glo_mappo_u2_v50.onnx",
                    help="the learned policy of the policy variants (default: the shipped one)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                    help="what flies: the policy or the heuristic, with the return guard on or off")
    ap.add_argument("--domain-id", type=int, default=97, help="DDS domain of the missions")
    ap.add_argument("--out", default=os.path.join(ROOT, "results", "vehicles"),
                    help="directory for vehicles.csv and vehicles.md")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = []
    jobs = [(p, v, s) for p in a.presets for v in a.variants for s in a.seeds]
    for preset, variant, seed in tqdm(jobs, desc="missions", unit="mission"):
        policy, guard = VARIANTS[variant]
        policy = a.policy if policy == "POLICY" else policy
        with tempfile.TemporaryDirectory() as logs:
            m = run_json(["mission", "--json", "--px4-dds", "--vehicle-dynamics", preset,
                          "--vehicle-seed", str(seed), "--seed", str(seed), "--domain-id", str(a.domain_id),
                          "--policy", policy, "--guard", guard, "--log-dir", logs])
            took, guard_steps = takeovers(logs, m["uavs"], m["steps"])
        row = {"preset": preset, "variant": variant, "seed": seed, "policy": m["policy"],
               "home": int(m["arrived"] == m["uavs"]), "arrived": m["arrived"],
               "associated_mean": m["associated_mean"], "ee_global_mbit_per_j": m["ee_global_mbit_per_j"],
               "ee_mbit_per_j": m["ee_mbit_per_j"], "collisions": m["collisions"],
               "max_final_d_cs_m": max(m["final_d_cs_m"]), "guard_takeovers": took, "guard_steps": guard_steps,
               "lost_steps": sum(m["vehicles"]["lost_steps"])}
        rows.append(row)
    with open(os.path.join(a.out, "vehicles.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    n = len(a.seeds)
    lines = [
        f"Policy `{a.policy}`; {n} held-out layouts (seeds {a.seeds[0]}-{a.seeds[-1]}), one lock-step mission "
        "each through stand-in PX4s over uXRCE-DDS; mean ± 95 % t-interval over the layouts.",
        "",
        "| vehicle | variant | all home | EDs served | EE global (Mbit/J) | EE eq. 22 (Mbit/J) | D_safe events "
        "| farthest from CS at T (m) | guard takeovers (UAVs) | guard steps |",
        "|---" * 10 + "|",
    ]
    for p in a.presets:
        for v in a.variants:
            rs = [r for r in rows if r["preset"] == p and r["variant"] == v]
            cells = [f"{sum(r['home'] for r in rs)}/{len(rs)}"]
            for k, fmt in [("associated_mean", "{:.2f} ± {:.2f}"), ("ee_global_mbit_per_j", "{:.3f} ± {:.3f}"),
                           ("ee_mbit_per_j", "{:.3f} ± {:.3f}"), ("collisions", "{:.2f} ± {:.2f}"),
                           ("max_final_d_cs_m", "{:.1f} ± {:.1f}")]:
                cells.append(fmt.format(*mean_ci([r[k] for r in rs])))
            cells.append(str(sum(r["guard_takeovers"] for r in rs)))
            cells.append(str(sum(r["guard_steps"] for r in rs)))
            lines.append(f"| {p} | {v} | " + " | ".join(cells) + " |")
    lost = sum(r["lost_steps"] for r in rows)
    lines += ["", f"Vehicle positions lost in {lost} UAV-steps over all missions.",
              "", "Command: `python3 scripts/bench_vehicles.py " + " ".join(sys.argv[1:]) + "`"]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(a.out, "vehicles.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
