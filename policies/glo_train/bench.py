"""``glo-train bench``: what each learner costs, in env steps per second, measured side by side in
one run on this machine: the rollout, the update and the total of each learner at its default
hyperparameters (the ones a user trains with), the ceiling (the batched Rust step alone, with
observations and state written, random actions) and, when ``EPYMARL_DIR`` names a checkout of
EPyMARL, EPyMARL's own training on the same env (``scripts/epymarl_check.sh``, one short run).

Each learner trains ``--warmup`` updates that are not counted (the replay of QMIX and VDN fills
until it holds ``batch_size`` episodes), then ``--updates`` that are: rollout steps/s is the
updates' env steps over their rollout time, update steps/s over their update time, total over
both. Evaluation is off. Results: OUT/bench.csv, OUT/bench.json and OUT/bench.md."""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

CEILING_ENVS = 128


def ceiling(cfg, threads: int, steps: int = 200) -> dict:
    """Env steps/s of the batched Rust step alone (``CEILING_ENVS`` environments with fresh
    layouts, obs and state written into preallocated arrays, random actions drawn beforehand)."""
    import glo_env

    from .envs import scenario_sets

    n = CEILING_ENVS
    vec = glo_env.VecEnv(n, sets=scenario_sets(cfg), layout_base=123_000, threads=threads)
    obs, state = vec.reset()
    reward, done = np.zeros((n, vec.n_agents), np.float32), np.zeros(n, bool)
    rng = np.random.default_rng(0)
    acts = [vec.sample_actions(rng) for _ in range(steps)]
    vec.step_into(acts[0], obs, state, reward, done)
    t0 = time.perf_counter()
    for a in acts:
        vec.step_into(a, obs, state, reward, done)
    wall = time.perf_counter() - t0
    return {"learner": "ceiling", "num_envs": n, "threads": threads, "total_steps_per_s": round(n * steps / wall)}


def learner_speed(name: str, cfg_kw: dict, warmup: int, updates: int, threads: int) -> dict:
    """Trains ``name`` at its defaults (plus ``cfg_kw``) for warmup + updates updates and times
    the counted ones."""
    from .learners import learner

    mod = learner(name)
    probe = mod.Config(**cfg_kw)
    E = probe.num_envs
    if hasattr(probe, "batch_size"):
        warmup = max(warmup, math.ceil(probe.batch_size / E))
    import glo_env

    from .envs import scenario_sets

    T = glo_env.make_scenario(sets=scenario_sets(probe)).steps  # the episode length of the run's scenario
    n = warmup + updates
    cfg = mod.Config(**{**cfg_kw, "total_steps": E * T * n, "eval_every": 10**12, "eval_seeds": [1001],
                        "checkpoint_every": 10**9, "progress": False, "threads": threads})
    with tempfile.TemporaryDirectory() as d:
        mod.train(cfg, d, log=lambda *a: None, learner=name)
        rows = [json.loads(x) for x in (Path(d) / "progress.jsonl").read_text().splitlines() if x.strip()]
    rows = rows[warmup:]
    steps = E * T * len(rows)
    ro, up = sum(r["rollout_s"] for r in rows), sum(r["update_s"] for r in rows)
    return {"learner": name, "num_envs": E, "threads": threads, "updates": len(rows), "env_steps": steps,
            "rollout_steps_per_s": round(steps / ro), "update_steps_per_s": round(steps / up),
            "total_steps_per_s": round(steps / (ro + up))}


def epymarl_speed(name: str, steps: int, sets: list[str]) -> dict | None:
    """EPyMARL's env steps/s on the same env (one run of ``scripts/epymarl_check.sh``), or None
    without ``EPYMARL_DIR``."""
    if not os.environ.get("EPYMARL_DIR"):
        return None
    root = Path(__file__).resolve().parents[2]
    work = Path(tempfile.mkdtemp(prefix="glo-bench-epymarl-"))
    cmd = ["bash", str(root / "scripts/epymarl_check.sh"), "--algs", f"{name}:{steps}:1", "--work", str(work),
           "--out", str(work / "report"), *[x for s in sets for x in ("--set", s)]]
    subprocess.run(cmd, check=True, cwd=root)
    for line in (work / "runs.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r["side"] == "epymarl" and r["alg"] == name and r["rc"] == 0:
            return {"learner": name, "epymarl_steps_per_s": round(r["final_env_steps"] / r["wall_s"])}
    return None


def write(out: Path, rows: list[dict], meta: dict) -> list[Path]:
    """OUT/bench.csv, OUT/bench.json and OUT/bench.md."""
    out.mkdir(parents=True, exist_ok=True)
    cols = ["learner", "num_envs", "threads", "rollout_steps_per_s", "update_steps_per_s", "total_steps_per_s", "epymarl_steps_per_s"]
    with open(out / "bench.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    (out / "bench.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    lines = [f"Command: `{meta['command']}` ({meta['machine']}, {meta['date']})", "",
             "| learner | envs | torch threads | rollout steps/s | update steps/s | total steps/s | EPyMARL steps/s |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "")) if r.get(c) is not None else "" for c in cols) + " |")
    (out / "bench.md").write_text("\n".join(lines) + "\n")
    return [out / "bench.csv", out / "bench.json", out / "bench.md"]


def main(args) -> int:
    from .learners import REGISTRY

    names = list(REGISTRY) if args.learner == "all" else args.learner.split(",")
    for n in names:
        if n not in REGISTRY:
            raise SystemExit(f"glo-train bench: unknown learner {n!r}; known: {', '.join(REGISTRY)}, all")
    kw = {"uavs": args.uavs, "eds": args.eds, "preset": args.preset, "sets": list(args.sets)}
    from tqdm import tqdm

    rows = []
    from .learners import learner

    rows.append(ceiling(learner("mappo").Config(**kw), args.threads))
    for n in tqdm(names, unit="learner", disable=not args.progress):
        r = learner_speed(n, kw, args.warmup, args.updates, args.threads)
        ep = epymarl_speed(n, args.epymarl_steps, kw["sets"])
        r["epymarl_steps_per_s"] = ep["epymarl_steps_per_s"] if ep else None
        rows.append(r)
        tqdm.write(json.dumps(r))
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    meta = {"command": "glo-train bench " + " ".join(args.argv), "machine": machine,
            "date": time.strftime("%Y-%m-%d"), "uavs": args.uavs, "eds": args.eds, "preset": args.preset, "sets": list(args.sets)}
    for p in write(Path(args.out), rows, meta):
        print(p)
    return 0


def add_parser(sub) -> None:
    """The ``bench`` subcommand's flags."""
    b = sub.add_parser("bench", help="env steps/s of each learner (rollout, update, total), the Rust ceiling and EPyMARL",
                       description=(__doc__ or "").split("\n\n")[0])
    b.add_argument("--learner", default="all", help="a learner, a comma-separated list, or all (default all)")
    b.add_argument("--uavs", type=int, default=2, help="U (default 2)")
    b.add_argument("--eds", type=int, default=50, help="V (default 50)")
    b.add_argument("--preset", default="mission", help="scenario preset (default mission)")
    b.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE", help="extra scenario keys (repeatable)")
    b.add_argument("--warmup", type=int, default=1,
                   help="updates trained before timing starts (default 1; QMIX/VDN: until the replay holds a batch)")
    b.add_argument("--updates", type=int, default=3, help="updates timed per learner (default 3)")
    b.add_argument("--threads", type=int, default=1,
                   help="torch threads of the learners and threads of the ceiling's Rust step (default 1)")
    b.add_argument("--epymarl-steps", type=int, default=20_000,
                   help="env steps of the EPyMARL run, when EPYMARL_DIR is set (default 20000)")
    b.add_argument("--out", default="results/bench", help="results directory (default results/bench)")
    b.add_argument("--progress", action=__import__("argparse").BooleanOptionalAction, default=True, help="show a progress bar")
