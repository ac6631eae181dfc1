"""The cross-check of glo-train's six learners against EPyMARL's (issue 13, item 2): each
algorithm trained by both on the same environment, scenario, layouts and budget; learning curves
side by side and a table. ``scripts/epymarl_check.sh`` prepares a patched copy of EPyMARL and its
Python environment, then calls this script:

    python scripts/epymarl_check.py run    --epymarl SRC_COPY --epymarl-python PY [options]
    python scripts/epymarl_check.py report [options]

``run`` trains every (algorithm, seed) on both sides (``--jobs`` at a time, each process
niced and timed) into WORK/runs/{ours,epymarl}/ALG_sSEED/ and appends one line per finished run
to WORK/runs.jsonl (its config, wall time and final env steps); ``--resume`` skips the runs that
already finished with the same config. ``report`` reads them (ours: progress.jsonl; EPyMARL: the
sacred FileStorageObserver's metrics.json, {key: {"steps", "timestamps", "values"}}) and writes
OUT/curves.csv, OUT/table.csv, OUT/table.md and OUT/ALG.png.

What both sides get: the scenario (U, V, the preset, ``--set`` keys), fresh ED layouts per
episode from the same stream (scenario seeds 1e6 x seed + k; EPyMARL through
``glo_env.epymarl`` with ``layout_seed = seed``), the training seed, and the budget in env steps.
Each side keeps its own published hyperparameters (glo-train's defaults; EPyMARL's
src/config/algs/ALG.yaml), except these EPyMARL settings: ``t_max = steps - 1`` (its loop runs
while t_env <= t_max), ``buffer_size = 64`` for qmix/vdn (its 5,000 would need ~49 GB),
``test_nepisode = 1`` and a test interval past the budget (one test run, at the start: tests are
not part of the comparison), per-agent rewards (``common_reward = False``) for mappo, ippo and
maa2c and the summed team reward for coma, vdn and qmix, as glo-train's learners train, and the
training return logged after every run of the parallel runner (10 episodes) and every episode of
the episode runner.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ALGS = ["mappo", "ippo", "maa2c", "coma", "vdn", "qmix"]
PER_AGENT_REWARD = {"mappo", "ippo", "maa2c"}  # glo-train trains these on R_u; the others on the team reward
EPISODE_RUNNER = {"vdn", "qmix"}  # EPyMARL's episode runner (one env); the others its parallel runner
EPYMARL_BATCH_RUN = 10  # batch_size_run of EPyMARL's mappo/ippo/maa2c/coma configs
VALUE_BUFFER = 64  # EPyMARL buffer_size for qmix/vdn (episodes)
FIGURES = ["ee_mbit_per_j", "ee_global_mbit_per_j", "associated_mean", "ed_tx_power_w", "collisions", "arrived"]
FINAL_FRACTION = 0.2  # "final" figures: the training episodes of the last 20 % of the budget
SIDES = ("ours", "epymarl")


# --- the scenario ------------------------------------------------------------------------------


def episode_length(sets: list[str]) -> int:
    """T of the scenario both sides train on (mission preset, U = 2, V = 50, plus ``sets``)."""
    import glo_env
    from glo_env.epymarl import scenario_sets

    return int(glo_env.make_scenario(seed=1, sets=scenario_sets(2, 50, "mission", sets)).steps)


def ours_num_envs(alg: str) -> int:
    from glo_train.learners import learner

    return int(learner(alg).Config().num_envs)


def expected_steps(side: str, alg: str, steps: int, T: int) -> int:
    """The env steps of the last point of a side's curve: glo-train runs steps // (E T) updates
    of E whole episodes; EPyMARL runs whole batches of B episodes while t_env <= steps - 1 and
    logs every batch."""
    if side == "ours":
        per = ours_num_envs(alg) * T
        return max(1, steps // per) * per
    per = (1 if alg in EPISODE_RUNNER else EPYMARL_BATCH_RUN) * T
    return math.ceil(steps / per) * per


def plan(algs: str, steps: str, seeds: str) -> list[tuple[str, int, list[int]]]:
    """(algorithm, steps, seeds) of each item of ``--algs`` ("ALG[:STEPS[:SEED+SEED...]]", comma
    separated), the defaults from ``--steps`` and ``--seeds``."""
    out = []
    for item in algs.split(","):
        parts = item.strip().split(":")
        if parts[0] not in ALGS or len(parts) > 3:
            raise ValueError(f"--algs: bad item {item!r}: ALG[:STEPS[:SEED+SEED...]] with ALG one of {','.join(ALGS)}")
        n = int(float(parts[1])) if len(parts) > 1 and parts[1] else int(float(steps))
        sd = [int(x) for x in parts[2].split("+")] if len(parts) > 2 else [int(x) for x in seeds.split(",")]
        out.append((parts[0], n, sd))
    return out


# --- running -----------------------------------------------------------------------------------


def run_key(side: str, alg: str, seed: int, steps: int, sets: list[str]) -> dict:
    return {"side": side, "alg": alg, "seed": seed, "steps": steps, "sets": list(sets)}


def read_runs(work: Path) -> list[dict]:
    p = work / "runs.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def finished(work: Path, key: dict) -> dict | None:
    """The last finished run of ``key`` in WORK/runs.jsonl, or None."""
    hit = None
    for r in read_runs(work):
        if all(r.get(k) == v for k, v in key.items()) and r.get("rc") == 0:
            hit = r
    return hit


def ours_command(alg: str, seed: int, steps: int, sets: list[str], out: Path) -> list[str]:
    cmd = [str(ROOT / ".venv/bin/glo-train"), alg, "--seed", str(seed), "--steps", str(steps), "--uavs", "2", "--eds", "50",
           "--preset", "mission", "--layouts", "0", "--no-progress", "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def epymarl_command(python: str, alg: str, seed: int, steps: int, sets: list[str], T: int, key: str) -> list[str]:
    B = 1 if alg in EPISODE_RUNNER else EPYMARL_BATCH_RUN
    updates = [
        f"seed={seed}",
        f"t_max={steps - 1}",
        "use_cuda=False",
        "save_model=False",
        f"env_args.key={key}",
        f"env_args.layout_seed={seed}",
        "env_args.layouts=0",
        f"env_args.layout_stride={B}",
        f"env_args.sets={sets!r}",
        f"common_reward={alg not in PER_AGENT_REWARD}",
        "reward_scalarisation=sum",
        "test_nepisode=1",
        f"test_interval={10 * steps + 1}",
        f"runner_log_interval={B * T}",
        f"log_interval={max(B * T, steps // 10)}",
        f"learner_log_interval={B * T}",
    ]
    if alg in EPISODE_RUNNER:
        updates.append(f"buffer_size={VALUE_BUFFER}")
    return [python, "src/main.py", f"--config={alg}", "--env-config=glo", "with", *updates]


def run_one(args, side: str, alg: str, seed: int, steps: int, T: int) -> dict:
    work = Path(args.work)
    key = run_key(side, alg, seed, steps, args.sets)
    if args.resume and (hit := finished(work, key)):
        print(f"[skip] {side} {alg} seed {seed}: finished ({hit['wall_s']:.0f} s)", flush=True)
        return hit
    out = work / "runs" / side / f"{alg}_s{seed}"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    if side == "ours":
        cmd, cwd = ours_command(alg, seed, steps, args.sets, out), ROOT
    else:
        label = f"glo_{alg}_s{seed}"
        cmd, cwd = epymarl_command(args.epymarl_python, alg, seed, steps, args.sets, T, label), Path(args.epymarl)
        sacred = Path(args.epymarl) / "results" / "sacred" / alg / label
        if sacred.exists():
            shutil.rmtree(sacred)
    (out / "command.txt").write_text(" ".join(cmd) + "\n")
    print(f"[start] {side} {alg} seed {seed}", flush=True)
    t0 = time.time()
    with open(out / "log.txt", "w") as log:
        rc = subprocess.run(["nice", "-n", str(args.nice), *cmd], cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    wall = time.time() - t0
    if side == "epymarl" and rc == 0:
        runs = sorted((p for p in sacred.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))
        if not runs:
            rc = 99
        else:
            for name in ("metrics.json", "config.json", "run.json", "info.json"):
                if (runs[-1] / name).exists():
                    shutil.copy(runs[-1] / name, out / name)
    final = last_step(side, out) if rc == 0 else None
    row = {**key, "rc": rc, "wall_s": round(wall, 2), "final_env_steps": final, "command": " ".join(cmd),
           "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S")}
    with open(work / "runs.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")
    status = "done" if rc == 0 else f"FAILED rc={rc} (see {out / 'log.txt'})"
    print(f"[{status}] {side} {alg} seed {seed}: {wall:.0f} s, {final} env steps", flush=True)
    return row


def cmd_run(args) -> int:
    T = episode_length(args.sets)
    # seed-major: every algorithm's first seed before any second seed (a stopped check then has them all)
    depth = max(len(seeds) for _, _, seeds in args.plan)
    jobs = [(side, alg, seeds[i], steps) for i in range(depth) for alg, steps, seeds in args.plan if i < len(seeds) for side in SIDES]
    Path(args.work).mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda j: run_one(args, *j, T), jobs))
    failed = [r for r in rows if r["rc"] != 0]
    for r in failed:
        print(f"failed: {r['side']} {r['alg']} seed {r['seed']} (rc {r['rc']})", file=sys.stderr)
    return 1 if failed else 0


# --- reading the logs --------------------------------------------------------------------------


def read_ours(run: Path) -> list[dict]:
    """Per update: env_steps, episode_return (mean over the update's episodes) and the figures."""
    rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines() if line.strip()]
    return [{"env_steps": int(r["env_steps"]), "episode_return": float(r["episode_return"]),
             **{k: float(r[k]) for k in FIGURES if k in r}} for r in rows]


def read_epymarl(run: Path) -> list[dict]:
    """Per log of EPyMARL's runner (metrics.json of sacred's FileStorageObserver): t_env, the mean
    training return since the last log (``return_mean`` with a common reward, else
    ``total_return_mean``, the sum over agents) and the episode figures (``KEY_mean``)."""
    m = json.loads((run / "metrics.json").read_text())
    ret = "return_mean" if "return_mean" in m else "total_return_mean"
    series = {"episode_return": m[ret]}
    for k in FIGURES:
        if f"{k}_mean" in m:
            series[k] = m[f"{k}_mean"]
    rows: dict[int, dict] = {}
    for name, s in series.items():
        for t, v in zip(s["steps"], s["values"]):
            rows.setdefault(int(t), {"env_steps": int(t)})[name] = float(v)
    return [rows[t] for t in sorted(rows)]


def last_step(side: str, run: Path) -> int | None:
    try:
        rows = read_ours(run) if side == "ours" else read_epymarl(run)
    except (OSError, KeyError, ValueError):
        return None
    return rows[-1]["env_steps"] if rows else None


def training_time(side: str, run: Path) -> float | None:
    """Seconds from the first to the last training log (EPyMARL: sacred's timestamps; ours: wall_s)."""
    try:
        if side == "ours":
            rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines() if line.strip()]
            return float(rows[-1]["wall_s"])
        from datetime import datetime

        m = json.loads((run / "metrics.json").read_text())
        key = "return_mean" if "return_mean" in m else "total_return_mean"
        ts = [datetime.fromisoformat(x) for x in m[key]["timestamps"]]
        run_json = json.loads((run / "run.json").read_text())
        start = datetime.fromisoformat(run_json["start_time"])
        return (ts[-1] - start).total_seconds()
    except (OSError, KeyError, ValueError, IndexError):
        return None


# --- the report --------------------------------------------------------------------------------


def smooth(points: list[tuple[int, float]], window: int) -> list[tuple[int, float]]:
    """Trailing mean over (x - window, x] in env steps, so every point covers >= 10 episodes."""
    out = []
    for i, (x, _) in enumerate(points):
        ys = [y for (x2, y) in points[: i + 1] if x2 > x - window]
        out.append((x, sum(ys) / len(ys)))
    return out


def interp(points: list[tuple[int, float]], grid: list[float]) -> list[float]:
    import numpy as np

    xs, ys = zip(*points)
    return list(np.interp(grid, xs, ys, left=float("nan"), right=float("nan")))


def final_mean(rows: list[dict], key: str, total: int) -> float:
    vals = [r[key] for r in rows if key in r and r["env_steps"] > (1 - FINAL_FRACTION) * total]
    return sum(vals) / len(vals) if vals else float("nan")


def stats(xs: list[float]) -> tuple[float, float]:
    import numpy as np

    a = np.array([x for x in xs if x is not None and not math.isnan(x)], dtype=float)
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=0))


def cmd_report(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    T = episode_length(args.sets)
    work, out = Path(args.work), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    curves, table, missing = [], [], []
    colours = {"ours": "tab:blue", "epymarl": "tab:orange"}
    labels = {"ours": "glo-train", "epymarl": "EPyMARL"}
    for alg, steps, seeds in args.plan:
        per_side: dict[str, list] = {}
        for side in SIDES:
            runs = []
            for seed in seeds:
                hit = finished(work, run_key(side, alg, seed, steps, args.sets))
                if hit is None:
                    missing.append(f"{side} {alg} seed {seed}")
                    continue
                run = work / "runs" / side / f"{alg}_s{seed}"
                rows = read_ours(run) if side == "ours" else read_epymarl(run)
                runs.append((seed, rows, hit, run))
                for r in rows:
                    curves.append({"side": side, "alg": alg, "seed": seed, **r})
            per_side[side] = runs
            if not runs:
                continue
            total = expected_steps(side, alg, steps, T)
            fin = [final_mean(rows, "episode_return", total) for _, rows, _, _ in runs]
            row = {"alg": alg, "side": side, "seeds": " ".join(str(s) for s, *_ in runs),
                   "env_steps": int(np.mean([rows[-1]["env_steps"] for _, rows, _, _ in runs])),
                   "final_return": stats(fin)[0], "final_return_std": stats(fin)[1]}
            for k in FIGURES:
                row[f"final_{k}"] = stats([final_mean(rows, k, total) for _, rows, _, _ in runs])[0]
            walls = [hit["wall_s"] for _, _, hit, _ in runs]
            steps_done = [rows[-1]["env_steps"] for _, rows, _, _ in runs]
            row["wall_s"] = stats(walls)[0]
            row["steps_per_s"] = stats([s / w for s, w in zip(steps_done, walls)])[0]
            tt = [training_time(side, run) for _, _, _, run in runs]
            row["train_steps_per_s"] = stats([s / t if t else float("nan") for s, t in zip(steps_done, tt)])[0]
            table.append(row)
        # the plot: training return vs env steps, mean and min-max band over seeds
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for side, runs in per_side.items():
            if not runs:
                continue
            end = min(rows[-1]["env_steps"] for _, rows, _, _ in runs)
            start = max(rows[0]["env_steps"] for _, rows, _, _ in runs)
            grid = list(np.linspace(start, end, 60))
            ys = np.array([interp(smooth([(r["env_steps"], r["episode_return"]) for r in rows], 10 * T), grid)
                           for _, rows, _, _ in runs])
            ax.plot(grid, ys.mean(0), color=colours[side], label=f"{labels[side]} ({len(runs)} seed{'s' if len(runs) > 1 else ''})")
            if len(runs) > 1:
                ax.fill_between(grid, ys.min(0), ys.max(0), color=colours[side], alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("training episode return (sum over t and UAVs)")
        extra = f", {' '.join(args.sets)}" if args.sets else ""
        ax.set_title(f"{alg}: glo-train vs EPyMARL cbc38c0, {steps:.0e} steps, seeds {','.join(map(str, seeds))}\n"
                     f"U=2, V=50, T={T}, mission preset{extra}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, title="mean; band: min-max over seeds" if max(map(len, per_side.values())) > 1 else None, title_fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"{alg}.png", dpi=110)
        plt.close(fig)

    cols = ["side", "alg", "seed", "env_steps", "episode_return", *FIGURES]
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(curves)
    tcols = ["alg", "side", "seeds", "env_steps", "final_return", "final_return_std", *[f"final_{k}" for k in FIGURES],
             "wall_s", "steps_per_s", "train_steps_per_s"]
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=tcols)
        w.writeheader()
        for r in table:
            w.writerow({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})
    budgets = "; ".join(f"{alg} {steps} env steps x seeds {','.join(map(str, seeds))}" for alg, steps, seeds in args.plan)
    md = [f"Budgets: {budgets}. U=2, V=50, T={T}, "
          f"mission preset{(', ' + ' '.join(args.sets)) if args.sets else ''}. Final figures: training episodes of the "
          f"last {int(FINAL_FRACTION * 100)} % of the budget, mean over seeds (return: +- std over seeds). steps/s: env "
          f"steps over the whole process's wall time (start-up and evaluation included); train: up to the last "
          f"training log.", "",
          "| algorithm | side | seeds | env steps | final return | EE (Mbit/J) | EE global (Mbit/J) | EDs served | "
          "UAVs arrived | collisions | steps/s | train steps/s |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        spread = f" +- {r['final_return_std']:.0f}" if " " in r["seeds"] else ""
        md.append(f"| {r['alg']} | {labels[r['side']]} | {r['seeds']} | {r['env_steps']} | {r['final_return']:.0f}{spread} "
                  f"| {r['final_ee_mbit_per_j']:.2f} | {r['final_ee_global_mbit_per_j']:.3f} | "
                  f"{r['final_associated_mean']:.1f} | {r['final_arrived']:.2f} | {r['final_collisions']:.2f} | "
                  f"{r['steps_per_s']:.0f} | {r['train_steps_per_s']:.0f} |")
    (out / "table.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    if missing:
        print("missing runs (not in the table): " + ", ".join(missing), file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    for name in ("run", "report"):
        p = sub.add_parser(name)
        p.add_argument("--algs", default=",".join(ALGS),
                       help="ALG[:STEPS[:SEED+SEED...]],...: algorithms, each with its own budget and seeds if given")
        p.add_argument("--seeds", default="1,2,3", help="the seeds of the algorithms that do not give theirs")
        p.add_argument("--steps", default="1e5", help="the budget (env steps) of the algorithms that do not give theirs")
        p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
        p.add_argument("--work", default=str(ROOT / "target/epymarl_check/full"))
        if name == "run":
            p.add_argument("--epymarl", required=True, help="the patched copy of EPyMARL (its src/main.py is run)")
            p.add_argument("--epymarl-python", required=True, help="the Python that runs EPyMARL")
            p.add_argument("--jobs", type=int, default=1)
            p.add_argument("--nice", type=int, default=10)
            p.add_argument("--resume", action="store_true", help="skip runs already finished with the same config")
        else:
            p.add_argument("--out", default=str(ROOT / "results/epymarl_check"))
    args = ap.parse_args(argv)
    try:
        args.plan = plan(args.algs, args.steps, args.seeds)
    except ValueError as e:
        ap.error(str(e))
    return cmd_run(args) if args.command == "run" else cmd_report(args)


if __name__ == "__main__":
    sys.exit(main())
