#!/usr/bin/env python3
"""The node suite over lossy and slow links (issue 27, item 3): each gateway on its own
"host" (a Linux network namespace, as tests/cli_multihost.rs builds them), the sim and the
association node on another, joined by veth pairs on a bridge. On every host's link, nftables
drops outgoing UDP at random (`numgen random mod 100 < LOSS drop`, the kernel here has no netem)
and `tc tbf` limits the rate. Discovery is by unicast peers only (`ROS_STATIC_PEERS`).

    sudo python3 scripts/bench_links.py --loss-pct 0,1,5,10 --rate-kbit 0
    sudo python3 scripts/bench_links.py --loss-pct 5 --rate-kbit 0,1000,250 --realtime

Each (loss, rate) case flies one `glo mission --json --policy heuristic --seed 7` over the hosts
(`--suite launch_scripts/suite_hosts.toml` with this run's namespaces, `--latency-out`) and:
- lock step (default): compares the summary with `glo episode` (every number to 1e-9), and
  reports the wall time and the median and p99 step latency (gains out -> last answer in);
- `--realtime`: reports whether the mission completed, the steps each gateway missed
  (`gateways.up_steps`) and its loss and rejoin events.

Rate 0 means no limit. Results: results/links/links.json and links.md (a markdown table).
Needs root (or CAP_NET_ADMIN and CAP_SYS_ADMIN), `ip`, `nft` and `tc`; the namespaces, the
bridge and the rules are removed when a case ends, whatever happens. Processes are stopped by
PID only (glo stops its own nodes).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
GLO = ROOT / "target" / "release" / "glo"
OUT = ROOT / "results" / "links"
EPISODE_KEYS = ["ee_mbit_per_j", "ee_global_mbit_per_j", "ee_sys_sum_bit_per_j", "associated_mean",
                "decoded_mean", "reward_sum", "collisions", "arrived", "steps"]


def run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(list(cmd), capture_output=True, text=True)
    if check and r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return r


class Hosts:
    """Host 0 (sim, association) and one host per gateway, on 10.214.BLOCK.0/24, each link with
    `loss_pct` % random drop of outgoing UDP and a `rate_kbit` token bucket (0: none)."""

    def __init__(self, uavs: int, block: int, loss_pct: int, rate_kbit: int):
        self.tag = f"gl{os.getpid() % 10000}b{block}"
        self.bridge = f"{self.tag}br"
        self.namespaces: list[str] = []
        self.addresses: list[str] = []
        try:
            run("ip", "link", "add", self.bridge, "type", "bridge")
            run("ip", "link", "set", self.bridge, "multicast", "off")
            run("ip", "link", "set", self.bridge, "up")
            for i in range(uavs + 1):
                ns = self.host(i)
                outer, inner, addr = f"{self.tag}v{i}", f"{self.tag}i{i}", f"10.214.{block}.{i + 1}"
                run("ip", "netns", "add", ns)
                self.namespaces.append(ns)
                run("ip", "link", "add", outer, "type", "veth", "peer", "name", inner)
                for a in (["master", self.bridge], ["multicast", "off"], ["up"]):
                    run("ip", "link", "set", outer, *a)
                run("ip", "link", "set", inner, "netns", ns)
                x = lambda *a: run("ip", "-n", ns, *a)  # noqa: E731
                x("link", "set", "lo", "up")
                x("addr", "add", f"{addr}/24", "dev", inner)
                x("link", "set", inner, "multicast", "off")
                x("link", "set", inner, "up")
                if loss_pct > 0:
                    nft = lambda rule: run("ip", "netns", "exec", ns, "nft", rule)  # noqa: E731
                    nft("add table inet glo")
                    nft("add chain inet glo out { type filter hook output priority 0 ; }")
                    nft(f"add rule inet glo out udp dport 1-65535 numgen random mod 100 < {loss_pct} drop")
                if rate_kbit > 0:
                    # A bucket of at least one jumbo datagram (64 KB), queueing up to 1 s.
                    burst = max(65536, rate_kbit * 1000 // 8 // 10)
                    run("ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", inner, "root", "tbf",
                        "rate", f"{rate_kbit}kbit", "burst", str(burst), "latency", "1000ms")
                self.addresses.append(addr)
        except Exception:
            self.close()
            raise

    def host(self, i: int) -> str:
        return f"{self.tag}h0" if i == 0 else f"{self.tag}g{i - 1}"

    def suite(self, d: Path) -> Path:
        text = (ROOT / "launch_scripts" / "suite_hosts.toml").read_text()
        text = text.replace('"glo-h0"', f'"{self.host(0)}"').replace('"glo-g{uav}"', f'"{self.tag}g{{uav}}"')
        assert '"glo-' not in text, "a namespace of suite_hosts.toml was not replaced"
        p = d / "suite.toml"
        p.write_text(text)
        return p

    def close(self):
        for ns in self.namespaces:
            run("ip", "netns", "del", ns, check=False)
        run("ip", "link", "del", self.bridge, check=False)


def fly(loss: int, rate: int, realtime: bool, steps: int, block: int, domain: int, episode: dict) -> dict:
    d = Path(tempfile.mkdtemp(prefix=f"glo-links-{loss}-{rate}-"))
    hosts = Hosts(2, block, loss, rate)
    try:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS=";".join(hosts.addresses),
                   RUST_LOG="warn")
        env.pop("ROS_DOMAIN_ID", None)
        cmd = [str(GLO), "mission", "--json", "--policy", "heuristic", "--seed", "7", "--network",
               "--domain-id", str(domain), "--suite", str(hosts.suite(d)), "--log-dir", str(d / "run"),
               "--latency-out", str(d / "latency.json"), "--set", f"time.steps={steps}",
               "--set", f"time.t_total_s={steps * 0.5}", "--timeout-s", "1200"]
        if realtime:
            cmd.append("--realtime")
        t0 = time.time()
        p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.time() - t0
    finally:
        hosts.close()
    row = {"loss_pct": loss, "rate_kbit": rate, "mode": "real time" if realtime else "lock step", "steps": steps,
           "wall_s": round(wall, 1), "ok": p.returncode == 0}
    if p.returncode != 0:
        row["error"] = p.stderr[-1500:]
        return row
    m = json.loads(p.stdout)
    row["steps_flown"] = m["steps"]
    row["up_steps"] = m["gateways"]["up_steps"]
    row["gateway_events"] = m["gateways"]["events"]
    row["missed_steps"] = [m["steps"] - u for u in m["gateways"]["up_steps"]]
    row["dropped"] = m["dropped"]
    try:
        lat = json.loads((d / "latency.json").read_text())["step_us"]
        q = statistics.quantiles(lat, n=100)
        row["latency_ms"] = {"median": round(statistics.median(lat) / 1000, 2), "p99": round(q[98] / 1000, 2),
                             "max": round(max(lat) / 1000, 2)}
    except (OSError, KeyError, ValueError, statistics.StatisticsError):
        row["latency_ms"] = None
    if not realtime:
        row["equals_episode"] = all(
            abs(float(m[k]) - float(episode[k])) <= 1e-9 * max(abs(float(m[k])), abs(float(episode[k]))) for k in EPISODE_KEYS)
    shutil.rmtree(d, ignore_errors=True)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loss-pct", default="0,1,5,10", help="comma-separated % of outgoing UDP dropped on every link (default 0,1,5,10)")
    ap.add_argument("--rate-kbit", default="0", help="comma-separated link rates in kbit/s, 0 for none (default 0)")
    ap.add_argument("--realtime", action="store_true", help="fly --realtime missions instead of lock step")
    ap.add_argument("--steps", type=int, default=400, help="mission steps T (default 400, the paper's)")
    ap.add_argument("--domain", type=int, default=94, help="DDS domain id (default 94)")
    ap.add_argument("--out", default=str(OUT), help="results directory (default results/links)")
    ap.add_argument("--name", default="links", help="results file name (default links)")
    a = ap.parse_args()
    for tool in ("ip", "nft", "tc"):
        if shutil.which(tool) is None:
            sys.exit(f"{tool} is needed (apt install iproute2 nftables)")
    if not GLO.is_file():
        sys.exit("build first: cargo build --release --workspace")
    ep = subprocess.run([str(GLO), "episode", "--json", "--policy", "heuristic", "--seed", "7", "--set",
                         f"time.steps={a.steps}", "--set", f"time.t_total_s={a.steps * 0.5}"],
                        cwd=ROOT, capture_output=True, text=True, check=True)
    episode = json.loads(ep.stdout)
    cases = [(int(loss), int(rate)) for loss in a.loss_pct.split(",") for rate in a.rate_kbit.split(",")]
    rows = []
    for k, (loss, rate) in enumerate(tqdm(cases, desc="link cases", unit="mission")):
        rows.append(fly(loss, rate, a.realtime, a.steps, 100 + k, a.domain, episode))
        tqdm.write(json.dumps(rows[-1]))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{a.name}.json").write_text(json.dumps(rows, indent=2) + "\n")
    lines = ["| mode | loss | rate | completed | equals `glo episode` | steps missed (per gateway) | wall | median step | p99 step |",
             "|---|---:|---:|---|---|---|---:|---:|---:|"]
    for r in rows:
        rate = f"{r['rate_kbit']} kbit/s" if r["rate_kbit"] else "no limit"
        if not r["ok"]:
            last = r["error"].strip().splitlines()[-1] if r["error"].strip() else "?"
            lines.append(f"| {r['mode']} | {r['loss_pct']} % | {rate} | no: {last[:120]} | | | {r['wall_s']} s | | |")
            continue
        lat = r["latency_ms"] or {}
        eq = {True: "yes", False: "no"}.get(r.get("equals_episode"), "n/a")
        lines.append(f"| {r['mode']} | {r['loss_pct']} % | {rate} | yes ({r['steps_flown']} steps) | {eq} | "
                     f"{', '.join(map(str, r['missed_steps']))} | {r['wall_s']} s | {lat.get('median', '?')} ms | {lat.get('p99', '?')} ms |")
    cmd = " ".join(["python3 scripts/bench_links.py", "--loss-pct", a.loss_pct, "--rate-kbit", a.rate_kbit,
                    *(["--realtime"] if a.realtime else []), "--steps", str(a.steps)])
    text = f"`{cmd}`\n\n" + "\n".join(lines) + "\n"
    (out / f"{a.name}.md").write_text(text)
    print(text)
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
