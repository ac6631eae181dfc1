"""Starting and stopping the suite's processes beside an independent DDS peer, for the interop
tests (`test_dds_interop.py` with Cyclone DDS, `test_fastdds_interop.py` with Fast DDS): logs in
files (never a pipe that could fill up), SIGINT first, every process stopped by its PID."""

import os
import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release"
DT = 0.5  # the paper scenario's step (T = 400 steps of 0.5 s)


def node_env(**extra: str) -> dict[str, str]:
    """The environment of the suite's processes: no colour codes in their logs, no peer's DDS
    configuration, no inherited domain; plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID")}
    env["NO_COLOR"] = "1"
    env.update(extra)
    return env


def start(cmd, log_dir: Path, name: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """Starts one process with stdout and stderr in ``log_dir/name.out`` and ``.err``."""
    out = open(log_dir / f"{name}.out", "w")
    err = open(log_dir / f"{name}.err", "w")
    p = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, stdout=out, stderr=err, env=env or node_env())
    p.log_files = (out, err)
    p.name = name
    return p


def stop(p: subprocess.Popen) -> None:
    """SIGINT (the nodes shut down cleanly on it), then SIGKILL if it lingers; closes its logs."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)
    for f in p.log_files:
        f.close()


def log_of(log_dir: Path, name: str) -> str:
    """What ``name`` wrote to stderr."""
    return (log_dir / f"{name}.err").read_text()


def stamp_of(t: int) -> tuple[int, int]:
    """(sec, nanosec) of the sim time t dt, exactly (dt = 0.5 s)."""
    ns = t * 500_000_000
    return ns // 1_000_000_000, ns % 1_000_000_000


def step_of_stamp(sec: int, nanosec: int) -> int:
    """The step whose sim time is the stamp; fails on a stamp that is no step's."""
    ns = sec * 1_000_000_000 + nanosec
    assert ns % 500_000_000 == 0, f"stamp {sec}.{nanosec:09d} is no step's sim time"
    return ns // 500_000_000
