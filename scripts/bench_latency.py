#!/usr/bin/env python3
"""End-to-end latency of one lock-step step of the node suite over DDS on loopback.

For each configuration it flies whole missions with `glo mission --latency-out` and reports,
over all steps of all missions, the median and p99 of the time from the sim node publishing a
step's gains until the last answer of that step (association, every gateway's setpoint and
LoRa configuration) has arrived back at the sim node. Step 0 is reported apart: it includes
DDS discovery (the nodes start together and match while the first step waits). "start" is the
time from launching `glo mission` until the sim has every answer of step 0 (all nodes up,
matched, and through their first step).

With --hosts every gateway runs on a host of its own: a Linux network namespace per gateway
and one for the sim and the association node, joined by veth pairs on a bridge, multicast off
on every link, DDS discovery through ROS_STATIC_PEERS only (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF),
as tests/cli_multihost.rs flies it. --delay-ms and --loss-pct then add a netem delay and loss on
every host's link (both ways, so a round trip between two hosts sees four times the delay);
they need the kernel's sch_netem. --hosts needs root (or CAP_NET_ADMIN and CAP_SYS_ADMIN) and
iproute2; the namespaces are removed when the script ends.

Usage: python3 scripts/bench_latency.py [--missions 3] [--domain-id 90]
       [--config heuristic:20:5000 ...] [--hosts [--delay-ms 5] [--loss-pct 1]]
(Build first: cargo build --release --workspace.) Standard library only.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GLO = os.path.join(ROOT, "target", "release", "glo")

CONFIGS = [
    ("heuristic", 2, 50),
    ("policies/glo_mappo_u2_v50.onnx", 2, 50),
    ("heuristic", 5, 400),
]


def percentile(xs, q):
    xs = sorted(xs)
    k = min(len(xs) - 1, max(0, int(round(q * (len(xs) - 1)))))
    return xs[k]


class Hosts:
    """Network namespaces on one bridge: host 0 for the sim and the association node, host
    1 + N for gateway N; removed on exit."""

    def __init__(self, uavs, delay_ms=0.0, loss_pct=0.0, block=77):
        self.tag = f"gb{os.getpid() % 100000}"
        self.bridge = f"{self.tag}br"
        self.namespaces, self.addresses = [], []
        self.uavs, self.delay_ms, self.loss_pct, self.block = uavs, delay_ms, loss_pct, block

    def host(self, i):
        return f"{self.tag}h0" if i == 0 else f"{self.tag}g{i - 1}"

    @staticmethod
    def ip(*args):
        r = subprocess.run(["ip", *args], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"ip {' '.join(args)}: {r.stderr.strip()}")

    def __enter__(self):
        try:
            self.ip("link", "add", self.bridge, "type", "bridge")
            self.ip("link", "set", self.bridge, "multicast", "off")
            self.ip("link", "set", self.bridge, "up")
            for i in range(self.uavs + 1):
                ns, outer, inner = self.host(i), f"{self.tag}v{i}", f"{self.tag}i{i}"
                addr = f"10.213.{self.block}.{i + 1}"
                self.ip("netns", "add", ns)
                self.namespaces.append(ns)
                self.ip("link", "add", outer, "type", "veth", "peer", "name", inner)
                self.ip("link", "set", outer, "master", self.bridge)
                self.ip("link", "set", outer, "multicast", "off")
                self.ip("link", "set", outer, "up")
                self.ip("link", "set", inner, "netns", ns)
                self.ip("-n", ns, "link", "set", "lo", "up")
                self.ip("-n", ns, "addr", "add", f"{addr}/24", "dev", inner)
                self.ip("-n", ns, "link", "set", inner, "multicast", "off")
                self.ip("-n", ns, "link", "set", inner, "up")
                if self.delay_ms or self.loss_pct:
                    netem = ["tc", "-n", ns, "qdisc", "add", "dev", inner, "root", "netem",
                             "delay", f"{self.delay_ms}ms", "loss", f"{self.loss_pct}%"]
                    r = subprocess.run(netem, capture_output=True, text=True)
                    if r.returncode != 0:
                        raise SystemExit(f"{' '.join(netem)}: {r.stderr.strip()} "
                                         "(this kernel has no sch_netem: --delay-ms and --loss-pct cannot run here)")
                self.addresses.append(addr)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc):
        for ns in self.namespaces:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", self.bridge], capture_output=True)

    def suite(self, path):
        """launch_scripts/suite_hosts.toml with this run's namespaces (see `glo mission --suite`)."""
        with open(os.path.join(ROOT, "launch_scripts", "suite_hosts.toml")) as f:
            text = f.read()
        with open(path, "w") as f:
            f.write(text.replace('"glo-h0"', f'"{self.host(0)}"').replace('"glo-g{uav}"', f'"{self.tag}g{{uav}}"'))

    def env(self):
        return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS=";".join(self.addresses))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--missions", type=int, default=3, help="missions per configuration")
    ap.add_argument("--domain-id", type=int, default=90, help="DDS domain of the runs")
    ap.add_argument("--config", action="append", default=[], metavar="POLICY:U:V",
                    help="a configuration to run instead of the default ones (repeatable), e.g. "
                         "heuristic:20:5000")
    ap.add_argument("--hosts", action="store_true",
                    help="run every gateway in a network namespace of its own (see above)")
    ap.add_argument("--delay-ms", type=float, default=0.0,
                    help="with --hosts: netem delay added on every host's link, ms (needs sch_netem)")
    ap.add_argument("--loss-pct", type=float, default=0.0,
                    help="with --hosts: netem loss on every host's link, percent (needs sch_netem)")
    args = ap.parse_args()
    if (args.delay_ms or args.loss_pct) and not args.hosts:
        ap.error("--delay-ms and --loss-pct need --hosts")
    configs = CONFIGS
    if args.config:
        configs = []
        for c in args.config:
            policy, u, v = c.rsplit(":", 2)
            configs.append((policy, int(u), int(v)))
    if not os.path.isfile(GLO):
        sys.exit(f"{GLO} not found: cargo build --release --workspace")
    print(f"| policy | U | V | {'hosts | delay (ms) | loss (%) | ' if args.hosts else ''}steps | median (ms) | p99 (ms) | max (ms) | step 0, mean (ms) | start, mean (s) |")
    print("|---|---|---|" + ("---|---|---|" if args.hosts else "") + "---|---|---|---|---|---|")
    for policy, u, v in configs:
        lat, first, start = [], [], []
        for k in range(args.missions):
            with tempfile.TemporaryDirectory() as d:
                out = os.path.join(d, "lat.json")
                cmd = [GLO, "mission", "--json", "--policy", policy, "--uavs", str(u), "--eds", str(v),
                       "--seed", str(7 + k), "--domain-id", str(args.domain_id), "--latency-out", out]
                env = None
                hosts = None
                if args.hosts:
                    hosts = Hosts(u, args.delay_ms, args.loss_pct).__enter__()
                    suite = os.path.join(d, "suite.toml")
                    hosts.suite(suite)
                    cmd += ["--network", "--suite", suite]
                    env = hosts.env()
                launched = time.time()
                try:
                    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   env=env)
                finally:
                    if hosts:
                        hosts.__exit__()
                rec = json.load(open(out))
                steps = rec["step_us"]
                start.append(rec["step0_done_unix_s"] - launched)
                first.append(steps[0] / 1000)
                lat += steps[1:]
        ms = [x / 1000 for x in lat]
        name = os.path.basename(policy)
        cols = f"{u + 1} | {args.delay_ms:g} | {args.loss_pct:g} | " if args.hosts else ""
        print(f"| {name} | {u} | {v} | {cols}{len(ms)} | {statistics.median(ms):.3f} | {percentile(ms, 0.99):.3f} | {max(ms):.3f} | {statistics.mean(first):.1f} | {statistics.mean(start):.2f} |")


if __name__ == "__main__":
    main()
