#!/usr/bin/env python3
"""Soak tests of the node suite (issue 14, item 7): long runs that look for leaked processes,
growing memory and wrong summaries. Too long for CI; run by hand, results under results/soak/.

    python3 scripts/soak.py lockstep [--missions 200] [--domain 90]
        `glo mission --json` back to back (seeds 7, 8, ...), each checked against `glo episode`
        for the same seed (every summary field to 1e-9 relative), with no node left running
        after it; the peak RSS of every node of every mission is sampled.

    python3 scripts/soak.py realtime [--minutes 30] [--dt 0.5] [--restart-every-s 60] [--domain 91]
        One `--realtime` mission of MINUTES (steps of DT seconds) with the nodes started by hand;
        gateway 1 is killed (SIGKILL) and started again every RESTART_EVERY_S seconds (killed
        half-way, restarted at the end of each period). The RSS of the sim, the association node
        and gateway 0 is sampled every 10 s, and its growth after the first 10 minutes (warm-up)
        fitted as a line (KiB per hour); at the end the summary must list every loss and rejoin
        and the mission must have flown all its steps.

Both write a CSV of their samples and a JSON summary to results/soak/ and print the summary.
Processes are stopped by PID (SIGINT, then SIGKILL), never by name.
"""

import argparse
import csv
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release"
OUT = ROOT / "results" / "soak"


def rss_kib(pid: int) -> int | None:
    """The resident set size of `pid` in KiB, or None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    return None


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is not running.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def stop(p: subprocess.Popen, within: float = 10.0):
    """SIGINT (the nodes stop in order), then SIGKILL if it lingers."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=within)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def same(a, b, path="summary"):
    """Whether two summaries agree: numbers to 1e-9 relative, the rest exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k], f"{path}.{k}") for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)
    return a == b


def lockstep(args):
    OUT.mkdir(parents=True, exist_ok=True)
    rows, wrong, leaked = [], [], []
    env = dict(os.environ, RUST_LOG="warn")
    env.pop("ROS_DOMAIN_ID", None)
    t0 = time.time()
    for i in tqdm(range(args.missions), desc="lock-step missions", unit="mission"):
        seed = 7 + i
        with tempfile.TemporaryDirectory() as d:
            run_dir = Path(d) / "run"
            cmd = [BIN / "glo", "mission", "--json", "--policy", "heuristic", "--seed", str(seed),
                   "--domain-id", str(args.domain), "--log-dir", run_dir]
            start = time.time()
            p = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
            peak = {}
            pids = {}
            while p.poll() is None:
                f = run_dir / "pids"
                if f.is_file():
                    for line in f.read_text().splitlines():
                        parts = line.split()
                        if len(parts) == 2 and parts[1].isdigit():
                            pids[parts[0]] = int(parts[1])
                for name, pid in pids.items():
                    r = rss_kib(pid)
                    if r is not None:
                        peak[name] = max(peak.get(name, 0), r)
                time.sleep(0.05)
            out, err = p.communicate()
            wall = time.time() - start
            time.sleep(0.2)
            left = [n for n, pid in pids.items() if alive(pid)]
            leaked += [(seed, n) for n in left]
            ok = p.returncode == 0
            if ok:
                mission = json.loads(out)
                episode = json.loads(subprocess.run(
                    [str(BIN / "glo"), "episode", "--json", "--policy", "heuristic", "--seed", str(seed)],
                    cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout)
                clean = mission["dropped"] == {} and mission["gateways"]["events"] == [] and mission["respawns"] == []
                for k in ("mission", "dropped", "gateways", "respawns"):
                    mission.pop(k)
                ok = clean and same(mission, episode)
            if not ok:
                wrong.append({"seed": seed, "rc": p.returncode, "stderr": err[-2000:]})
            rows.append({"mission": i, "seed": seed, "ok": ok, "wall_s": round(wall, 3),
                         "leaked": len(left),
                         **{f"peak_rss_kib_{n}": peak.get(n, "") for n in ("sim", "association", "gateway_0", "gateway_1")}})
    path = OUT / "lockstep.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    first, last = rows[: len(rows) // 10 or 1], rows[-(len(rows) // 10 or 1):]

    def mean_peak(rs, n):
        v = [r[f"peak_rss_kib_{n}"] for r in rs if r[f"peak_rss_kib_{n}"] != ""]
        return round(sum(v) / len(v)) if v else None

    summary = {
        "command": f"python3 scripts/soak.py lockstep --missions {args.missions} --domain {args.domain}",
        "missions": len(rows), "correct": sum(r["ok"] for r in rows), "wrong": wrong,
        "leaked_processes": leaked, "wall_s": round(time.time() - t0, 1),
        "peak_rss_kib_first_tenth": {n: mean_peak(first, n) for n in ("sim", "association", "gateway_0")},
        "peak_rss_kib_last_tenth": {n: mean_peak(last, n) for n in ("sim", "association", "gateway_0")},
    }
    (OUT / "lockstep.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0 if not wrong and not leaked else 1


def realtime(args):
    OUT.mkdir(parents=True, exist_ok=True)
    steps = int(round(args.minutes * 60 / args.dt))
    common = ["--domain-id", str(args.domain), "--loopback", "--mission-id", "50a4",
              "--set", f"time.steps={steps}", "--set", f"time.t_total_s={steps * args.dt}"]
    env = dict(os.environ, RUST_LOG="warn")
    env.pop("ROS_DOMAIN_ID", None)
    logs = Path(tempfile.mkdtemp(prefix="glo-soak-"))
    procs = {}

    def start(name, exe, extra=()):
        procs[name] = subprocess.Popen([str(BIN / exe), *common, *extra], cwd=ROOT, env=env,
                                       stdout=open(logs / f"{name}.out", "w"),
                                       stderr=open(logs / f"{name}.log", "w"))

    start("association", "association_node")
    start("gateway_0", "gateway_node", ["--uav", "0"])
    start("gateway_1", "gateway_node", ["--uav", "1"])
    time.sleep(1.0)
    start("sim", "sim_node", ["--realtime"])
    t0 = time.time()
    rows, kills, restarts = [], 0, 0
    next_sample, period = t0, args.restart_every_s
    next_kill, next_restart = t0 + period / 2, None
    bar = tqdm(total=int(args.minutes * 60), desc="real-time soak", unit="s")
    all_pids = []
    try:
        while procs["sim"].poll() is None:
            now = time.time()
            bar.update(min(int(now - t0), bar.total) - bar.n)
            if now >= next_sample:
                rows.append({"t_s": round(now - t0, 1),
                             **{f"rss_kib_{n}": rss_kib(procs[n].pid) or "" for n in ("sim", "association", "gateway_0")}})
                next_sample += 10
            if next_restart is None and now >= next_kill:
                g = procs.pop("gateway_1")
                all_pids.append(g.pid)
                g.kill()
                g.wait()
                kills += 1
                next_restart = now + period / 2
            elif next_restart is not None and now >= next_restart:
                start("gateway_1", "gateway_node", ["--uav", "1"])
                restarts += 1
                next_restart, next_kill = None, now + period / 2
            time.sleep(0.2)
        bar.close()
        rc = procs["sim"].wait()
    finally:
        for n, p in list(procs.items()):
            all_pids.append(p.pid)
            stop(p)
    time.sleep(0.5)
    leaked = [pid for pid in all_pids if alive(pid)]
    out = (logs / "sim.out").read_text()
    result = json.loads(out) if rc == 0 and out.strip() else None
    events = result["gateways"]["events"] if result else []
    with open(OUT / f"{args.name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    lost = sum(1 for e in events if e["event"] == "lost")
    back = sum(1 for e in events if e["event"] == "rejoined")
    # Memory after the start-up minute (the first samples are taken while the nodes start).
    settled = [r for r in rows if r["t_s"] >= 60] or rows
    tenth = max(1, len(settled) // 10)

    def mean(rs, n):
        v = [r[f"rss_kib_{n}"] for r in rs if r[f"rss_kib_{n}"] != ""]
        return round(sum(v) / len(v)) if v else None

    def slope_kib_per_h(n, warm_s=600):
        pts = [(r["t_s"], r[f"rss_kib_{n}"]) for r in rows if r["t_s"] >= warm_s and r[f"rss_kib_{n}"] != ""]
        if len(pts) < 3:
            return None
        mt = sum(t for t, _ in pts) / len(pts)
        mv = sum(v for _, v in pts) / len(pts)
        num = sum((t - mt) * (v - mv) for t, v in pts)
        den = sum((t - mt) ** 2 for t, _ in pts)
        return round(num / den * 3600, 1)

    summary = {
        "command": f"python3 scripts/soak.py realtime --minutes {args.minutes} --dt {args.dt} "
                   f"--restart-every-s {args.restart_every_s} --domain {args.domain} --name {args.name}",
        "dt_s": args.dt,
        "sim_rc": rc, "steps": result["steps"] if result else None, "steps_expected": steps,
        "kills": kills, "restarts": restarts, "lost_events": lost, "rejoined_events": back,
        "up_steps": result["gateways"]["up_steps"] if result else None,
        "ee_mbit_per_j": result["ee_mbit_per_j"] if result else None,
        "leaked_processes": leaked,
        "rss_kib_first_tenth_after_1_min": {n: mean(settled[:tenth], n) for n in ("sim", "association", "gateway_0")},
        "rss_kib_last_tenth": {n: mean(settled[-tenth:], n) for n in ("sim", "association", "gateway_0")},
        "rss_growth_kib_per_h_after_10_min": {n: slope_kib_per_h(n) for n in ("sim", "association", "gateway_0")},
        "logs": str(logs),
    }
    (OUT / f"{args.name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    ok = rc == 0 and result and result["steps"] == steps and lost == kills and not leaked
    return 0 if ok else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="mode", required=True)
    a = sub.add_parser("lockstep", help="lock-step missions back to back")
    a.add_argument("--missions", type=int, default=200, help="how many missions (default 200)")
    a.add_argument("--domain", type=int, default=90, help="DDS domain id (default 90)")
    b = sub.add_parser("realtime", help="one long real-time mission with gateway restarts")
    b.add_argument("--minutes", type=float, default=30, help="mission length in minutes (default 30)")
    b.add_argument("--restart-every-s", type=float, default=60,
                   help="kill gateway 1 half-way through each period and restart it at its end (default 60)")
    b.add_argument("--dt", type=float, default=0.5, help="step length in seconds (default 0.5, the paper's)")
    b.add_argument("--domain", type=int, default=91, help="DDS domain id (default 91)")
    b.add_argument("--name", default="realtime", help="results/soak/NAME.csv and NAME.json (default realtime)")
    args = ap.parse_args()
    if not (BIN / "glo").is_file():
        sys.exit("build first: cargo build --release --workspace")
    return lockstep(args) if args.mode == "lockstep" else realtime(args)


if __name__ == "__main__":
    sys.exit(main())
