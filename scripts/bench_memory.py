#!/usr/bin/env python3
"""Peak memory of every node of a lock-step mission (issue 27, item 2): RSS per node at
several fleet sizes, from `/proc/PID/status` (VmHWM, the kernel's high-water mark of the
resident set, read every 0.1 s while the node runs, so the peak is the kernel's, not a sample).

    python3 scripts/bench_memory.py                       # (2, 50), (20, 5000), (50, 10000)
    python3 scripts/bench_memory.py --sizes 2x50 --steps 400

Each size flies one `glo mission --policy heuristic --json` (lock step, seed 7) with its run
directory kept, reads the pids it lists (`RUN_DIR/pids`) and prints a markdown table: the peak
RSS of the sim, of the association node, the largest and the mean over the gateways, and the
sum over all nodes. Results go to results/memory/rss.json and rss.md. Processes are only ever
signalled by PID (glo stops its own nodes).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
GLO = ROOT / "target" / "release" / "glo"
OUT = ROOT / "results" / "memory"


def hwm_kib(pid: int) -> int | None:
    """VmHWM of a live process in KiB (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def pids(run_dir: Path) -> list[tuple[str, int]]:
    try:
        text = (run_dir / "pids").read_text()
    except OSError:
        return []
    out = []
    for line in text.splitlines():
        name, _, pid = line.partition(" ")
        if pid.isdigit():
            out.append((name, int(pid)))
    return out


def fly(uavs: int, eds: int, steps: int, domain: int, timeout_s: float) -> dict:
    run_dir = Path(tempfile.mkdtemp(prefix=f"glo-mem-{uavs}x{eds}-"))
    cmd = [str(GLO), "mission", "--policy", "heuristic", "--uavs", str(uavs), "--eds", str(eds), "--seed", "7",
           "--set", f"time.steps={steps}", "--set", f"time.t_total_s={steps * 0.5}",
           "--json", "--domain-id", str(domain), "--log-dir", str(run_dir), "--timeout-s", str(timeout_s)]
    t0 = time.time()
    glo = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak: dict[str, int] = {}
    while glo.poll() is None:
        for name, pid in pids(run_dir):
            v = hwm_kib(pid)
            if v is not None:
                peak[name] = max(peak.get(name, 0), v)
        time.sleep(0.1)
    out, err = glo.communicate()
    wall = time.time() - t0
    if glo.returncode != 0:
        return {"uavs": uavs, "eds": eds, "steps": steps, "ok": False, "error": err[-2000:], "wall_s": round(wall, 1)}
    summary = json.loads(out)
    gw = [v for n, v in peak.items() if n.startswith("gateway_")]
    mib = lambda k: round(k / 1024, 1)  # noqa: E731
    return {
        "uavs": uavs, "eds": eds, "steps": steps, "ok": True, "wall_s": round(wall, 1),
        "steps_flown": summary["steps"], "gateway_events": summary["gateways"]["events"],
        "peak_rss_mib": {
            "sim": mib(peak.get("sim", 0)),
            "association": mib(peak.get("association", 0)),
            "gateway_max": mib(max(gw)) if gw else None,
            "gateway_mean": mib(sum(gw) / len(gw)) if gw else None,
            "all_nodes": mib(sum(peak.values())),
        },
        "command": " ".join(cmd[:-4]),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="2x50,20x5000,50x10000", help="comma-separated UxV (default 2x50,20x5000,50x10000)")
    ap.add_argument("--steps", type=int, default=400, help="steps T of each mission (default 400, the paper's)")
    ap.add_argument("--domain", type=int, default=93, help="DDS domain id (default 93)")
    ap.add_argument("--timeout-s", type=float, default=1800, help="glo mission --timeout-s (default 1800)")
    ap.add_argument("--out", default=str(OUT), help="results directory (default results/memory)")
    a = ap.parse_args()
    if not GLO.is_file():
        sys.exit("build first: cargo build --release --workspace")
    sizes = [tuple(int(x) for x in s.split("x")) for s in a.sizes.split(",")]
    rows = [fly(u, v, a.steps, a.domain, a.timeout_s) for u, v in tqdm(sizes, desc="missions", unit="mission")]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rss.json").write_text(json.dumps(rows, indent=2) + "\n")
    lines = ["| U | V | T | sim | association | gateway (max) | gateway (mean) | all nodes | wall |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if not r["ok"]:
            last = r["error"].splitlines()[-1] if r["error"] else "?"
            lines.append(f"| {r['uavs']} | {r['eds']} | {r['steps']} | failed: {last} ||||| {r['wall_s']} s |")
            continue
        p = r["peak_rss_mib"]
        lines.append(f"| {r['uavs']} | {r['eds']} | {r['steps']} | {p['sim']} MiB | {p['association']} MiB | {p['gateway_max']} MiB | "
                     f"{p['gateway_mean']} MiB | {p['all_nodes']} MiB | {r['wall_s']} s |")
    text = "\n".join(lines) + "\n"
    (out / "rss.md").write_text(f"Peak RSS (VmHWM) per node, `python3 scripts/bench_memory.py --sizes {a.sizes} --steps {a.steps}`\n\n" + text)
    print(text)
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
