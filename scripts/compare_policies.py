"""Fly several policies on held-out scenario seeds with `glo episode` and print a table.

    .venv/bin/python scripts/compare_policies.py heuristic random policies/glo_mappo_u2_v50.onnx \
        [NAME=a.onnx,b.onnx,...] --seeds 2001-2020 [--json out.json] [--set KEY=VALUE ...]

Each seed is one ED layout (and one episode). A plain policy gets the mean over the layouts
(and the min-max where it matters). A group `NAME=a.onnx,b.onnx,...` (one policy per training
seed) gets, for each figure, the mean over its policies of their layout means, with the 95 %
interval over training seeds (Student t, n - 1 degrees of freedom), and the layouts on which
every UAV was at the CS at T, per policy. Other flags go to `glo episode`.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from glo_train.experiments.figures import interval as t_interval

ROOT = Path(__file__).resolve().parent.parent
KEYS = ["ee_mbit_per_j", "ee_global_mbit_per_j", "ed_tx_power_w", "associated_mean", "collisions", "arrived", "reward_sum"]


def seeds(spec: str) -> list[int]:
    out = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def run(policy: str, seed: int, extra: list[str]) -> dict:
    cmd = [str(ROOT / "target/release/glo"), "episode", "--policy", policy, "--seed", str(seed), "--json", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return json.loads(r.stdout)


def interval(x: np.ndarray) -> str:
    """mean +- the 95 % half-width over training seeds (or the mean alone for one)."""
    m, hw = t_interval(x)
    return f"{m:.2f}" if len(x) < 2 else f"{m:.2f} ± {hw:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policies", nargs="+", help="heuristic, random, PATH.onnx, or NAME=a.onnx,b.onnx,... (a group of training seeds)")
    ap.add_argument("--seeds", default="2001-2020", help="held-out layouts (scenario seeds), e.g. 2001-2020")
    ap.add_argument("--json", help="write the per-seed results here")
    a, extra = ap.parse_known_args()  # other flags go to `glo episode` (e.g. --set k=v)
    ss = seeds(a.seeds)
    groups = {}
    for p in a.policies:
        name, eq, members = p.partition("=")
        if eq:
            groups[name] = members.split(",")
        else:
            groups[Path(p).stem if p.endswith(".onnx") else p] = [p]
    results = {name: {m: [run(m, s, extra) for s in ss] for m in ms} for name, ms in groups.items()}
    print(f"seeds {a.seeds} ({len(ss)} layouts), one episode each")
    print("| policy | EE eq. 22 (Mbit/J) | EE global (Mbit/J) | ED tx power (W) | EDs served | collisions (UAV-steps, total) | UAVs at the CS at T | layouts with all home | team reward |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, per in results.items():
        n_uavs = next(iter(per.values()))[0]["uavs"]
        mean = {k: np.array([np.mean([r[k] for r in rs]) for rs in per.values()]) for k in KEYS}
        all_home = [int(sum(r["arrived"] == n_uavs for r in rs)) for rs in per.values()]
        total_coll = [int(sum(r["collisions"] for r in rs)) for rs in per.values()]
        if len(per) == 1:
            rs = next(iter(per.values()))
            ee = np.array([r["ee_mbit_per_j"] for r in rs])
            cells = [f"{ee.mean():.2f} ({ee.min():.1f}-{ee.max():.1f})", f"{mean['ee_global_mbit_per_j'][0]:.2f}",
                     f"{mean['ed_tx_power_w'][0]:.4f}", f"{mean['associated_mean'][0]:.1f}", f"{total_coll[0]}",
                     f"{mean['arrived'][0]:.2f} / {n_uavs}", f"{all_home[0]}/{len(ss)}", f"{mean['reward_sum'][0]:.0f}"]
        else:
            cells = [interval(mean["ee_mbit_per_j"]), interval(mean["ee_global_mbit_per_j"]), f"{mean['ed_tx_power_w'].mean():.4f}",
                     interval(mean["associated_mean"]), " / ".join(map(str, total_coll)), f"{interval(mean['arrived'])} / {n_uavs}",
                     " / ".join(f"{h}/{len(ss)}" for h in all_home), f"{mean['reward_sum'].mean():.0f}"]
        label = name if len(per) == 1 else f"{name} ({len(per)} training seeds)"
        print(f"| {label} | " + " | ".join(cells) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps({n: {m: dict(zip(map(str, ss), rs)) for m, rs in per.items()} for n, per in results.items()}, indent=1))


if __name__ == "__main__":
    main()
