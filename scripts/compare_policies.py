"""Fly several policies on held-out scenario seeds with `glo episode` and print a table.

    .venv/bin/python scripts/compare_policies.py heuristic random policies/glo_mappo_u2_v50.onnx \
        --seeds 2001-2020 [--json out.json]

Each seed is one ED layout (and one episode); the table gives the mean over seeds, and the
min-max of the per-seed values where it matters.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--seeds", default="2001-2020")
    ap.add_argument("--json", help="write the per-seed results here")
    a, extra = ap.parse_known_args()  # other flags go to `glo episode` (e.g. --set k=v)
    ss = seeds(a.seeds)
    results = {p: [run(p, s, extra) for s in ss] for p in a.policies}
    print(f"seeds {a.seeds} ({len(ss)} layouts), one episode each")
    print("| policy | EE eq. 22 (Mbit/J) | EE global (Mbit/J) | ED tx power (W) | EDs served | collisions (UAV-steps) | arrived | team reward |")
    print("|---|---|---|---|---|---|---|---|")
    for p, rs in results.items():
        v = {k: np.array([r[k] for r in rs], dtype=float) for k in KEYS}
        n_uavs = rs[0]["uavs"]
        print(
            f"| {Path(p).stem if p.endswith('.onnx') else p} | {v['ee_mbit_per_j'].mean():.2f} ({v['ee_mbit_per_j'].min():.1f}-{v['ee_mbit_per_j'].max():.1f})"
            f" | {v['ee_global_mbit_per_j'].mean():.2f} | {v['ed_tx_power_w'].mean():.4f} | {v['associated_mean'].mean():.1f}"
            f" | {v['collisions'].mean():.1f} (max {v['collisions'].max():.0f}) | {v['arrived'].mean():.2f} / {n_uavs} (all: {int((v['arrived'] == n_uavs).sum())}/{len(ss)} seeds)"
            f" | {v['reward_sum'].mean():.0f} |"
        )
    if a.json:
        Path(a.json).write_text(json.dumps({p: dict(zip(map(str, ss), rs)) for p, rs in results.items()}, indent=1))


if __name__ == "__main__":
    main()
