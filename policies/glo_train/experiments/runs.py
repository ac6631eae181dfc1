"""One experiment run: train a learner with one config, export it (ONNX + model card) and fly it
with ``glo episode`` on the held-out layouts, or fly a built-in baseline (heuristic, random).

A run is keyed by the hash of its full spec (learner, every config value, scenario, test seeds),
and lives in ``ROOT/runs/NAME-KEY/``; ``result.json`` is written last, atomically, so a run with a
result is finished and is never run again, and a run without one is started afresh."""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
BASELINES = ("heuristic", "random")


@dataclass(frozen=True)
class RunSpec:
    learner: str  # a registered learner, or "heuristic" / "random"
    config: dict = field(default_factory=dict)  # learner Config overrides (uavs, eds, seed, preset, sets, total_steps, ...)
    test_seeds: tuple = ()

    def to_json(self) -> dict:
        """The spec as JSON (the config with every default filled in for a learner)."""
        return {"learner": self.learner, "config": self.full_config(), "test_seeds": list(self.test_seeds)}

    def full_config(self) -> dict:
        """Every Config value of the run (a baseline's scenario keys as given)."""
        if self.learner in BASELINES:
            return dict(self.config)
        from ..learners import learner

        return dataclasses.asdict(learner(self.learner).Config(**self.config))

    def key(self) -> str:
        """The hash of the full spec: equal specs are the same run."""
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:16]

    def name(self) -> str:
        """The run's directory name."""
        return f"{self.learner}-{self.key()}"


def glo_bin() -> str:
    """The `glo` binary (GLO_BIN, or the repository's release build)."""
    return os.environ.get("GLO_BIN", str(REPO / "target" / "release" / "glo"))


def scenario_args(config: dict) -> list[str]:
    """`glo episode` flags of a baseline run's scenario: U, V, preset, extra keys."""
    args = ["--uavs", str(config.get("uavs", 2)), "--eds", str(config.get("eds", 50))]
    preset = config.get("preset", "mission")
    if preset and preset != "none":
        args += ["--preset", preset]
    for kv in config.get("sets", []):
        args += ["--set", kv]
    return args


def fly(policy: str, seeds, extra: list[str]) -> dict:
    """`glo episode --json` of ``policy`` on each seed: {seed: summary}."""
    out = {}
    for s in seeds:
        cmd = [glo_bin(), "episode", "--policy", policy, "--seed", str(s), "--json", *extra]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
        out[str(s)] = json.loads(r.stdout)
    return out


def summarise(per_seed: dict) -> dict:
    """The mean of every numeric figure over the layouts, and how many had every UAV home."""
    rows = list(per_seed.values())
    keys = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and k not in ("seed",)]
    mean = {k: sum(r[k] for r in rows) / len(rows) for k in keys}
    mean["all_home"] = sum(r["arrived"] == r["uavs"] for r in rows) / len(rows)
    return mean


def execute(spec: RunSpec, root: Path) -> dict:
    """Runs ``spec`` under ``root/runs`` unless it has finished; returns its result. A lock file
    beside the run directory keeps two sweeps from running the same run at once."""
    run_dir = Path(root) / "runs" / spec.name()
    done = run_dir / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(run_dir.parent / f".{spec.name()}.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(f"{spec.name()} is being run by another sweep") from None
        if done.exists():  # finished by another sweep while this one waited
            return json.loads(done.read_text())
        return _execute_locked(spec, run_dir, done)


def resumable(spec: RunSpec, run_dir: Path) -> dict | None:
    """The checkpoint an interrupted run of ``spec`` left in ``run_dir``, when it is this spec's
    (same learner, same config) and readable; None otherwise (the run then starts afresh)."""
    ck_path, spec_path = run_dir / "checkpoint.pt", run_dir / "spec.json"
    if spec.learner in BASELINES or not ck_path.exists() or not spec_path.exists():
        return None
    try:
        if json.loads(spec_path.read_text()) != json.loads(json.dumps(spec.to_json())):
            return None
        from .. import checkpoint

        ck = checkpoint.load(ck_path)
    except Exception:  # noqa: BLE001 - a torn or foreign checkpoint: start afresh
        return None
    if ck.get("learner") != spec.learner or not isinstance(ck.get("update"), int):
        return None
    return ck


def truncate_progress(run_dir: Path, update: int) -> None:
    """Drops the progress rows after ``update`` (written after the last checkpoint), so that a
    resumed run's logs hold every update once."""
    jl = run_dir / "progress.jsonl"
    if jl.exists():
        rows = [line for line in jl.read_text().splitlines() if line.strip()]
        keep = [line for line in rows if json.loads(line).get("update", 0) <= update]
        jl.write_text("".join(line + "\n" for line in keep))
    cs = run_dir / "progress.csv"
    if cs.exists():
        lines = cs.read_text().splitlines()
        head, body = lines[:1], lines[1:]
        keep = [line for line in body if int(line.split(",", 1)[0]) <= update]
        cs.write_text("".join(line + "\n" for line in head + keep))


def _execute_locked(spec: RunSpec, run_dir: Path, done: Path) -> dict:
    """Runs ``spec`` in ``run_dir`` (the caller holds its lock); writes ``done`` last. An
    interrupted learner run continues from its last checkpoint; anything else starts afresh."""
    ck = resumable(spec, run_dir)
    if ck is not None:
        truncate_progress(run_dir, ck["update"])
        return _run(spec, run_dir, done, resume_at=(ck["update"], ck["env_steps"]))
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    return _run(spec, run_dir, done, resume_at=None)


def _run(spec: RunSpec, run_dir: Path, done: Path, resume_at: tuple[int, int] | None) -> dict:
    """Runs ``spec`` in the prepared ``run_dir``; ``resume_at`` (update, env steps) continues
    from its checkpoint. Writes ``done`` last."""
    (run_dir / "spec.json").write_text(json.dumps(spec.to_json(), indent=1) + "\n")
    t0 = time.time()
    result = {"spec": spec.to_json(), "name": spec.name(), "status": "ok"}
    try:
        if spec.learner in BASELINES:
            per_seed = fly(spec.learner, spec.test_seeds, scenario_args(spec.config))
        else:
            if resume_at is not None:
                result["resumed_at"] = {"update": resume_at[0], "env_steps": resume_at[1]}
            per_seed = _train_export_fly(spec, run_dir, result, resume=resume_at is not None)
        result["per_seed"] = per_seed
        result["mean"] = summarise(per_seed)
    except Exception as e:  # noqa: BLE001 - a run that fails the same way every time is a result
        # (e.g. lr 0.3 diverges): kept with its error, shown as failed in the figures, not re-run.
        result["status"] = "failed"
        result["error"] = f"{type(e).__name__}: {e}"[-4000:]
    result["wall_s"] = time.time() - t0
    tmp = run_dir / "result.json.tmp"
    tmp.write_text(json.dumps(result, indent=1) + "\n")
    tmp.replace(done)
    return result


def _train_export_fly(spec: RunSpec, run_dir: Path, result: dict, resume: bool = False) -> dict:
    """Trains (continuing from ``run_dir``'s checkpoint with ``resume``), exports and flies a
    learner run; returns the per-layout summaries."""
    from ..cli import export_checkpoint
    from ..learners import learner

    t0 = time.time()
    mod = learner(spec.learner)
    cfg = mod.Config(**{**spec.config, "progress": False})
    (run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2) + "\n")
    command = f"glo-experiments run {spec.name()} (learner {spec.learner}, config {run_dir / 'config.json'})"
    (run_dir / "command.txt").write_text(command + "\n")
    ck = str(run_dir / "checkpoint.pt") if resume else None
    mod.train(cfg, run_dir, resume=ck, learner=spec.learner, log=lambda *a: None)
    result["train_wall_s"] = time.time() - t0
    onnx = run_dir / f"{spec.name()}.onnx"
    export_checkpoint(run_dir / "checkpoint.pt", onnx, name=spec.name(), command=command, quiet=True)
    result["onnx"] = onnx.name
    return fly(str(onnx), spec.test_seeds, [])


def run_all(specs: list[RunSpec], root: Path, address: str | None, jobs: int, log=print, retry_failed: bool = False) -> dict[str, dict]:
    """Every spec's result, running the unfinished ones (and the failed ones with
    ``retry_failed``) as Ray tasks (one CPU each; on the local machine, or on the cluster at
    ``address``). Keys: the run names."""
    unique = {s.name(): s for s in specs}
    results, todo = {}, []
    for name, s in unique.items():
        f = Path(root) / "runs" / name / "result.json"
        r = json.loads(f.read_text()) if f.exists() else None
        if r is not None and not (retry_failed and r.get("status") == "failed"):
            results[name] = r
        else:
            if r is not None:
                f.unlink()
            todo.append(s)
    todo.sort(key=lambda s: s.learner not in BASELINES)  # the baselines first: seconds each, in every figure
    log(f"{len(unique)} runs: {len(results)} finished, {len(todo)} to run")
    if not todo:
        return results
    if not Path(glo_bin()).exists():
        raise FileNotFoundError(f"{glo_bin()} not found: build it (cargo build --release) or set GLO_BIN")
    import ray
    from tqdm import tqdm

    if address:
        ray.init(address=address, log_to_driver=False, runtime_env={"env_vars": {"PYTHONPATH": str(REPO / "policies")}})
    else:
        # address="local": a Ray of its own, even where another cluster on this machine is running
        ray.init(address="local", num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_execute_task)
        pending = {task.remote(s, str(root)): s for s in todo}
        bar = tqdm(total=len(todo), unit="run", dynamic_ncols=True)
        failures = []
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            s = pending.pop(ready[0])
            try:
                results[s.name()] = ray.get(ready[0])
            except Exception as e:  # noqa: BLE001 - reported with the run's name, the sweep goes on
                failures.append(f"{s.name()}: {e}")
            bar.update(1)
        bar.close()
        if failures:
            raise RuntimeError(f"{len(failures)} runs crashed (no result written; they run again next time):\n" + "\n".join(failures))
        bad = [f"{n}: {r['error']}" for n, r in results.items() if r.get("status") == "failed"]
        if bad:
            log(f"{len(bad)} runs failed (kept as results; --retry-failed runs them again):\n" + "\n".join(b[:300] for b in bad))
    finally:
        ray.shutdown()
    return results


def _execute_task(spec: RunSpec, root: str) -> dict:
    import torch

    torch.set_num_threads(1)
    sys.stdout.flush()
    return execute(spec, Path(root))
