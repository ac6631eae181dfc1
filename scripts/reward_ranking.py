"""Rank behaviours by their team return under each reward preset (reading 16).

    .venv/bin/python scripts/reward_ranking.py [--seeds 2001-2020] [--policy P.onnx ...] [--csv out.csv]

A reward preset is meant to train the mission; it can only do so if the mission's team return
(sum over t and UAVs of R_u) beats every degenerate behaviour. Each behaviour flies one episode
per held-out layout; its return is scored under the reward keys of each preset (the preset's
observation keys do not change what a behaviour does):

- heuristic: the built-in heuristic (`glo episode --policy heuristic`), the mission done by hand;
- hover: every UAV hovers where it starts;
- random: uniformly random actions;
- crowd: both UAVs fly to the CS at once and hover there (eq. 22's idle-gateway trap);
- stay: every UAV flies to the middle of the area and hovers there to the end, never home;
- each --policy: a trained ONNX policy, greedy (`glo episode --policy P.onnx`).

The scripted flights steer by the model's best one-step move (`Scenario.best_move`, the
heuristic's steering); they use one SF per UAV (the UAV's index) and the lowest TP, so that only
their flight differs from the heuristic's LoRa choice.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np

import glo_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_policies import seeds  # noqa: E402  (one parser of seed ranges)

ROOT = Path(__file__).resolve().parent.parent
GLO = ROOT / "target" / "release" / "glo"


def reward_keys(spec: str) -> list[str]:
    """The reward keys of a preset (its observation keys change no behaviour's score); a spec
    `NAME:KEY=VALUE:...` scores a variant of the preset with those reward keys changed."""
    name, *extra = spec.split(":")
    return [k for k in glo_env.preset_overrides(name) if k.startswith("reward.")] + extra


def scripted(kind: str, seed: int, sets: list[str]) -> dict:
    """One episode of a scripted behaviour on layout `seed`; returns the episode summary."""
    env = glo_env.VecEnv(1, seed=seed, sets=sets)
    sc = env.scenario
    tables = sc.action_tables
    cs = tomllib.loads(sc.toml)["uav"]["cs"]
    rng = np.random.default_rng(seed)
    env.reset()
    n_sf = len(tables["sf"])
    while True:
        pos = np.asarray(env.positions)[0]
        acts = []
        for u in range(sc.n_agents):
            if kind == "random":
                acts.append([rng.integers(n) for n in sc.action_nvec])
                continue
            if kind == "hover":
                d, s = len(tables["direction_deg"]) // 2, 0
            elif kind == "crowd":
                d, s = sc.best_move(list(pos[u]), cs)
            elif kind == "stay":
                d, s = sc.best_move(list(pos[u]), [500.0 + 20.0 * u, 500.0 - 20.0 * u])
            else:
                raise ValueError(kind)
            acts.append([d, s, u % n_sf, 0])
        _, _, _, done, info = env.step(np.array([acts], dtype=np.int64))
        if done[0]:
            return {
                "reward_sum": float(info["final_reward_sum"][0]),
                "associated_mean": float(info["final_associated_mean"][0]),
                "ee_global_mbit_per_j": float(info["final_ee_global_mbit_per_j"][0]),
                "ee_mbit_per_j": float(info["final_ee_mbit_per_j"][0]),
                "arrived": int(info["final_arrived"][0]),
                "collisions": int(info["final_collisions"][0]),
            }


def glo_episode(policy: str, seed: int, sets: list[str]) -> dict:
    cmd = [str(GLO), "episode", "--policy", policy, "--seed", str(seed), "--json"]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return json.loads(r.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="2001-2020", help="held-out layouts (scenario seeds), e.g. 2001-2020")
    ap.add_argument("--presets", default="paper,mission",
                    help="comma-separated reward presets to score under; NAME:KEY=VALUE:... scores a variant")
    ap.add_argument("--policy", action="append", default=[], help="a trained ONNX policy to rank too (repeatable)")
    ap.add_argument("--csv", help="write one row per behaviour, preset and seed here")
    a = ap.parse_args()
    ss = seeds(a.seeds)
    behaviours = ["heuristic", "hover", "random", "crowd", "stay", *a.policy]
    rows = []
    for preset in a.presets.split(","):
        sets = reward_keys(preset)
        for b in behaviours:
            for s in ss:
                if b in ("heuristic",) or b.endswith(".onnx"):
                    r = glo_episode(b, s, sets)
                else:
                    r = scripted(b, s, ["observation.version=1", *sets])
                rows.append({"preset": preset, "behaviour": Path(b).stem if b.endswith(".onnx") else b, "seed": s,
                             **{k: r[k] for k in ["reward_sum", "associated_mean", "ee_global_mbit_per_j", "ee_mbit_per_j", "arrived", "collisions"]}})
    print(f"team return (sum over t and UAVs of R_u), mean over {len(ss)} held-out layouts ({a.seeds})")
    names = list(dict.fromkeys(r["behaviour"] for r in rows))
    presets = a.presets.split(",")
    print("| behaviour | EDs served | EE global (Mbit/J) | EE eq. 22 (Mbit/J) | arrived | " + " | ".join(f"return `{p}`" for p in presets) + " |")
    print("|---|---|---|---|---|" + "---|" * len(presets))
    for n in names:
        mine = [r for r in rows if r["behaviour"] == n and r["preset"] == presets[-1]]
        cells = []
        for p in presets:
            v = [r["reward_sum"] for r in rows if r["behaviour"] == n and r["preset"] == p]
            cells.append(f"{np.mean(v):,.0f}")
        print(f"| {n} | {np.mean([r['associated_mean'] for r in mine]):.1f} | {np.mean([r['ee_global_mbit_per_j'] for r in mine]):.2f}"
              f" | {np.mean([r['ee_mbit_per_j'] for r in mine]):.2f} | {np.mean([r['arrived'] for r in mine]):.2f} | " + " | ".join(cells) + " |")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
