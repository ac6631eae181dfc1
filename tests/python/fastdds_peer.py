"""The Fast DDS peer of the interoperability tests (tests/fastdds/peer.cpp, `glo_fastdds_peer`): an
independent Fast DDS 2.9 participant that talks to the node suite as a ROS 2 peer on rmw_fastrtps,
ROS 2's default middleware, would. This module builds it with CMake into target/fastdds and runs it.

    exe = fastdds_peer.build()            # or peer_or_skip() in a test: skips where packages lack
    with fastdds_peer.Peer(exe, ["read", "--domain", 170, "--topic", "rt/uav0/pose"], tmp_path) as peer:
        ...                               # start the suite
        peer.wait_for(lambda e: e["event"] == "sample", timeout=20)
    peer.samples("rt/uav0/pose")          # every line it printed is one JSON object

The peer's stdout and stderr go to files (never a pipe that could fill up); it is stopped by its
PID (SIGINT, on which it deletes its entities and announces its departure, then SIGKILL).
Only the standard library (pytest is imported by `peer_or_skip` alone)."""

import fcntl
import json
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCE_DIR = ROOT / "tests" / "fastdds"
BUILD_DIR = ROOT / "target" / "fastdds"
EXECUTABLE = BUILD_DIR / "glo_fastdds_peer"
DEBIAN_PACKAGES = "libfastrtps-dev libfastcdr-dev fastddsgen cmake"

# Environment variables through which Fast DDS would take another configuration (XML profiles, a
# discovery server): the peer must run with the set-up its command line gives and nothing else.
FASTDDS_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "ROS_DISCOVERY_SERVER",
               "FASTDDS_ENVIRONMENT_FILE", "FASTDDS_STATISTICS", "ROS_DOMAIN_ID", "CYCLONEDDS_URI")


class Unavailable(RuntimeError):
    """The peer cannot be built on this machine; the message says which packages to install."""


def missing_packages() -> list[str]:
    """The Debian packages among DEBIAN_PACKAGES that this machine lacks (checked by what they install)."""
    missing = []
    if shutil.which("cmake") is None:
        missing.append("cmake")
    if shutil.which("fastddsgen") is None:
        missing.append("fastddsgen")
    include = [Path("/usr/include"), Path("/usr/local/include")]
    if not any((d / "fastdds" / "dds" / "domain" / "DomainParticipant.hpp").exists() for d in include):
        missing.append("libfastrtps-dev")
    if not any((d / "fastcdr" / "Cdr.h").exists() for d in include):
        missing.append("libfastcdr-dev")
    return missing


def skip_reason() -> str | None:
    """Why the peer cannot be built here, or None."""
    missing = missing_packages()
    if not missing:
        return None
    return (f"the Fast DDS peer needs {', '.join(missing)} "
            f"(Debian: apt-get install {DEBIAN_PACKAGES})")


def build(jobs: int = 2, timeout: float = 1200.0) -> Path:
    """Configures and builds tests/fastdds into target/fastdds (CMake rebuilds only what changed,
    the generated type support included when a .msg file changes) and returns the executable.
    Raises Unavailable where packages are missing, RuntimeError with CMake's output if it fails.
    Concurrent callers (two pytest runs) take turns on a lock file."""
    reason = skip_reason()
    if reason is not None:
        raise Unavailable(reason)
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR.parent / "fastdds.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        steps = [["cmake", "--build", BUILD_DIR, f"-j{jobs}"]]
        if not (BUILD_DIR / "CMakeCache.txt").exists():
            steps.insert(0, ["cmake", "-S", SOURCE_DIR, "-B", BUILD_DIR, "-DCMAKE_BUILD_TYPE=Release"])
        for cmd in steps:
            r = subprocess.run([str(c) for c in cmd], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
            if r.returncode != 0:
                raise RuntimeError(f"`{' '.join(map(str, cmd))}` failed ({r.returncode}):\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}")
    if not EXECUTABLE.exists():
        raise RuntimeError(f"the build left no {EXECUTABLE}")
    return EXECUTABLE


_built: Path | None = None


def peer_or_skip() -> Path:
    """build() once per test session; skips the calling test where packages are missing."""
    global _built
    if _built is None:
        import pytest

        try:
            _built = build()
        except Unavailable as e:
            pytest.skip(str(e))
    return _built


def peer_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in FASTDDS_ENV}
    env["SKIP_DEFAULT_XML"] = "1"  # no DEFAULT_FASTRTPS_PROFILES.xml from the working directory
    return env


class Peer:
    """One running glo_fastdds_peer: `args` are its subcommand and options (no --ready-file, which
    is added); its stdout and stderr go to `log_dir/name.out` and `.err`."""

    def __init__(self, exe: Path, args, log_dir: Path, name: str = "fastdds", ready_timeout: float = 20.0):
        self.name = name
        self.out_path = Path(log_dir) / f"{name}.out"
        self.err_path = Path(log_dir) / f"{name}.err"
        ready = Path(log_dir) / f"{name}.ready"
        ready.unlink(missing_ok=True)
        self._events: list[dict] = []
        self._offset = 0
        cmd = [str(exe), *[str(a) for a in args], "--ready-file", str(ready)]
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.proc = subprocess.Popen(cmd, cwd=log_dir, stdout=out, stderr=err, env=peer_env(),
                                         stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + ready_timeout
        while not ready.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {self.proc.returncode} before it was ready:\n{self.stderr()}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"{name} was not ready within {ready_timeout} s:\n{self.stderr()}")
            time.sleep(0.01)

    def __enter__(self) -> "Peer":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def running(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (the peer deletes its entities and exits), then SIGKILL if it lingers; its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        return self.proc.returncode

    def wait(self, timeout: float) -> int:
        """Waits for the peer to exit by itself (--duration); stops it if it does not in time."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace") if self.err_path.exists() else ""

    def events(self, event: str | None = None) -> list[dict]:
        """Every JSON line the peer has printed so far (complete lines only), or those of one event."""
        with open(self.out_path, "rb") as f:
            f.seek(self._offset)
            chunk = f.read()
        end = chunk.rfind(b"\n") + 1
        for line in chunk[:end].splitlines():
            if line.strip():
                self._events.append(json.loads(line))
        self._offset += end
        return [e for e in self._events if event is None or e["event"] == event]

    def samples(self, topic: str | None = None) -> list[dict]:
        """The samples read (`read`), on one topic or all."""
        return [e for e in self.events("sample") if topic is None or e["topic"] == topic]

    def summary(self) -> dict | None:
        """What the peer printed at exit (counts of discovery events, samples per topic)."""
        s = self.events("summary")
        return s[-1] if s else None

    def wait_for(self, pred: Callable[[dict], bool], timeout: float, procs=()) -> dict | None:
        """The first event (printed before or within `timeout` seconds) that satisfies `pred`;
        None on timeout. Fails if the peer or one of `procs` (Popen objects) exits meanwhile."""
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            events = self.events()
            for e in events[seen:]:
                if pred(e):
                    return e
            seen = len(events)
            assert self.running(), f"{self.name} exited with {self.proc.returncode}:\n{self.stderr()[-2000:]}"
            for p in procs:
                assert p.poll() is None, f"{getattr(p, 'name', p.args)} exited with {p.returncode}"
            if time.monotonic() > deadline:
                return None
            time.sleep(0.01)


@contextmanager
def peers(log_dir: Path, exe: Path | None = None) -> Iterator[Callable[..., Peer]]:
    """For a fixture: yields `start(*args, name=...)`, which starts a Peer; all are stopped at exit.

        @pytest.fixture
        def fastdds(tmp_path):
            with fastdds_peer.peers(tmp_path) as start:
                yield start
    """
    exe = exe or peer_or_skip()
    started: list[Peer] = []

    def start(*args, name: str | None = None, ready_timeout: float = 20.0) -> Peer:
        started.append(Peer(exe, args, log_dir, name or f"fastdds{len(started)}", ready_timeout))
        return started[-1]

    try:
        yield start
    finally:
        for p in started:
            p.stop()
