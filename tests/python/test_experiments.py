"""glo-experiments: runs keyed by their full spec, every figure regenerated at the smoke budget
through Ray, and a killed sweep finishing only its missing runs.

The smoke budget is a pipeline check (40-step episodes, one update per run): these tests assert
what the pipeline does (files, keys, resumption, figures equal to their runs' results), not how
well anything learns."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

from glo_train.experiments.budgets import budget  # noqa: E402
from glo_train.experiments.figures import FIGURES, all_specs, interval  # noqa: E402
from glo_train.experiments.runs import RunSpec  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GLO = ROOT / "target" / "release" / "glo"
CLI = [sys.executable, "-m", "glo_train.experiments.cli"]


def test_a_run_is_keyed_by_its_full_spec():
    a = RunSpec("mappo", {"seed": 7, "eds": 20}, (2001,))
    # Spelling out a default is the same run; changing any value is another.
    assert a.key() == RunSpec("mappo", {"seed": 7, "eds": 20, "lr": 1e-3}, (2001,)).key()
    assert a.key() != RunSpec("mappo", {"seed": 7, "eds": 20, "lr": 3e-4}, (2001,)).key()
    assert a.key() != RunSpec("mappo", {"seed": 7, "eds": 20}, (2002,)).key()
    assert a.key() != RunSpec("ippo", {"seed": 7, "eds": 20}, (2001,)).key()


def test_every_figure_has_the_heuristic_and_random_and_its_seeds():
    b = budget("medium")
    for name, make in FIGURES.items():
        specs = all_specs(make(b))
        learners = {s.learner for s in specs}
        if name != "fig6":
            assert {"heuristic", "random"} <= learners, name
        for s in specs:
            if s.learner not in ("heuristic", "random"):
                assert s.config["total_steps"] == b.steps and s.config["seed"] in b.seeds
            assert list(s.test_seeds) == list(range(2001, 2011))


def test_interval_is_the_student_t_half_width():
    m, h = interval([1.0, 2.0, 3.0])
    # mean 2, sample std 1, t(0.975, 2) = 4.303: 4.303 / sqrt(3) = 2.484.
    assert m == 2.0 and abs(h - 2.4843) < 1e-3


def sweep_processes(marker: str) -> list[int]:
    """PIDs of live processes whose environment carries ``GLO_TEST_SWEEP=marker``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if f"GLO_TEST_SWEEP={marker}".encode() in (d / "environ").read_bytes().split(b"\0"):
                state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    pids.append(int(d.name))
        except OSError:
            continue
    return pids


@pytest.mark.skipif(not GLO.exists(), reason="needs the release build of glo (cargo build --release)")
def test_smoke_figures_regenerate_and_a_killed_sweep_finishes_only_the_missing_runs(tmp_path):
    marker = f"glo-sweep-{os.getpid()}-{time.time_ns()}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "GLO_TEST_SWEEP": marker}
    out = tmp_path / "smoke"
    # Start the Fig. 9 sweep and kill it once its first runs have finished.
    p = subprocess.Popen([*CLI, "fig9", "--budget", "smoke", "--out", str(out)], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 600
    try:
        while time.time() < deadline and len(list(out.glob("runs/*/result.json"))) < 3:
            time.sleep(0.5)
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    # Ray's workers are not all in the sweep's process group; they notice the dead raylet and
    # exit. Wait until no process of that sweep is left (they carry its marker), so the finished
    # runs are counted once nothing can finish another one; a straggler fails the test.
    deadline = time.time() + 60
    while sweep_processes(marker) and time.time() < deadline:
        time.sleep(0.5)
    assert not sweep_processes(marker), f"processes of the killed sweep left: {sweep_processes(marker)}"
    first = {f.parent.name: f.stat().st_mtime_ns for f in out.glob("runs/*/result.json")}
    assert len(first) >= 3
    total = len({s.name() for s in all_specs(FIGURES["fig9"](budget("smoke")))})
    assert len(first) < total, "the sweep finished before it was killed; nothing to resume"
    r = subprocess.run([*CLI, "fig9", "--budget", "smoke", "--out", str(out)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    log = r.stdout + r.stderr
    assert f"{total} runs: {len(first)} finished, {total - len(first)} to run" in log
    for name, mtime in first.items():
        assert (out / "runs" / name / "result.json").stat().st_mtime_ns == mtime, f"{name} was run again"
    assert len(list(out.glob("runs/*/result.json"))) == total
    # The figure's CSV is its runs' results: the heuristic's EE under no ablation, re-derived.
    rows = list(csv.DictReader(open(out / "fig9" / "fig9.csv")))
    heur = [s for s in all_specs(FIGURES["fig9"](budget("smoke"))) if s.learner == "heuristic" and not s.config["sets"][2:]]
    res = json.loads((out / "runs" / heur[0].name() / "result.json").read_text())
    want = sum(v["ee_global_mbit_per_j"] for v in res["per_seed"].values()) / len(res["per_seed"])
    got = [r for r in rows if r["series"] == "heuristic" and r["x"] == "none" and r["metric"] == "ee_global_mbit_per_j"]
    assert len(got) == 1 and abs(float(got[0]["mean"]) - want) < 1e-9
    assert (out / "fig9" / "fig9.png").stat().st_size > 10_000
    # A second start runs nothing.
    r2 = subprocess.run([*CLI, "fig9", "--budget", "smoke", "--out", str(out)], cwd=ROOT, env=env,
                        capture_output=True, text=True, timeout=300)
    assert f"{total} runs: {total} finished, 0 to run" in r2.stdout + r2.stderr
    deadline = time.time() + 30
    while sweep_processes(marker) and time.time() < deadline:
        time.sleep(0.5)
    assert not sweep_processes(marker), "a finished sweep left processes behind"


@pytest.mark.skipif(not GLO.exists(), reason="needs the release build of glo (cargo build --release)")
def test_every_figure_regenerates_at_the_smoke_budget(tmp_path):
    r = subprocess.run([*CLI, "all", "--budget", "smoke", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for name in FIGURES:
        assert (tmp_path / name / f"{name}.png").stat().st_size > 10_000, name
        assert len(list(csv.DictReader(open(tmp_path / name / f"{name}.csv")))) > 0, name
    summary = (tmp_path / "summary.md").read_text()
    for learner in ("mappo", "ippo", "maa2c", "coma", "vdn", "qmix", "heuristic", "random"):
        assert f"| {learner} |" in summary, learner


def _bench(d: Path, eds: int, rows: list[dict]) -> None:
    d.mkdir(parents=True)
    (d / "bench.json").write_text(json.dumps({"meta": {"uavs": 2, "eds": eds}, "rows": rows}))


def test_the_plan_costs_runs_from_measured_speeds(tmp_path):
    """--plan's model (experiments/cost.py): training at the learner's measured steps/s,
    interpolated linearly in V per step, plus start-up and one fly per held-out layout."""
    from glo_train.experiments import cost

    _bench(tmp_path / "v50", 50, [{"learner": "mappo", "threads": 1, "total_steps_per_s": 10_000},
                                  {"learner": "mappo", "threads": 2, "total_steps_per_s": 99_999},
                                  {"learner": "ceiling", "threads": 1, "total_steps_per_s": 1}])
    _bench(tmp_path / "v400", 400, [{"learner": "mappo", "threads": 1, "total_steps_per_s": 2_500}])
    _bench(tmp_path / "before", 50, [{"learner": "mappo", "threads": 1, "total_steps_per_s": 1}])
    speeds = cost.load_speeds(cost.bench_dirs(f"{tmp_path / 'v50'},{tmp_path / 'v400'}"))
    assert sorted(speeds["mappo"]) == [(2, 50, 10_000.0), (2, 400, 2_500.0)]
    assert cost.load_speeds([tmp_path / "before"]) == {"mappo": [(2, 50, 1.0)]}
    # 1e-4 s a step at V = 50, 4e-4 at V = 400: 2.5e-4 at V = 225 (linear), 7e-4 at V = 750.
    assert cost.seconds_per_step(speeds["mappo"], 2, 225) == pytest.approx(2.5e-4)
    assert cost.seconds_per_step(speeds["mappo"], 2, 750) == pytest.approx(7e-4)
    assert cost.seconds_per_step(speeds["mappo"], 3, 50) is None
    seeds = tuple(range(2001, 2021))
    run = RunSpec("mappo", {"uavs": 2, "eds": 225, "total_steps": 2_000_000}, seeds)
    assert cost.run_seconds(run, speeds) == pytest.approx(cost.START_S + 2e6 * 2.5e-4 + 20 * cost.FLY_S)
    assert cost.run_seconds(RunSpec("heuristic", {"eds": 50}, seeds), speeds) == pytest.approx(20 * cost.FLY_S)
    assert cost.run_seconds(RunSpec("qmix", {"eds": 50}, seeds), speeds) is None


class Killed(BaseException):
    """Stands for a SIGKILL: not an Exception, so the run is not recorded as failed."""


@pytest.mark.skipif(not GLO.exists(), reason="needs the release build of glo (cargo build --release)")
def test_an_interrupted_run_continues_from_its_checkpoint_and_ends_as_an_uninterrupted_one(tmp_path, monkeypatch):
    from glo_train import checkpoint
    from glo_train.experiments import runs

    cfg = {**budget("smoke").overrides("mappo"), "seed": 7, "total_steps": 4 * 160, "checkpoint_every": 1,
           "sets": ["time.steps=40", "time.t_total_s=20.0"]}
    spec = RunSpec("mappo", cfg, (2001,))
    whole = runs.execute(spec, tmp_path / "whole")
    assert whole["status"] == "ok" and "resumed_at" not in whole
    # The same run, killed right after its second checkpoint was written.
    save, saved = checkpoint.save, []

    def save_then_die(path, learner, cfg_, envs, update, *a, **k):
        save(path, learner, cfg_, envs, update, *a, **k)
        saved.append(update)
        if update == 2:
            raise Killed

    monkeypatch.setattr(checkpoint, "save", save_then_die)
    with pytest.raises(Killed):
        runs.execute(spec, tmp_path / "cut")
    monkeypatch.setattr(checkpoint, "save", save)
    run_dir = tmp_path / "cut" / "runs" / spec.name()
    assert saved == [1, 2] and not (run_dir / "result.json").exists()
    # An update logged after the last checkpoint is dropped on resumption, not logged twice.
    with open(run_dir / "progress.jsonl", "a") as f:
        f.write(json.dumps({"update": 3, "stale": True}) + "\n")
    again = runs.execute(spec, tmp_path / "cut")
    assert again["status"] == "ok", again.get("error")
    assert again["resumed_at"] == {"update": 2, "env_steps": 2 * 160}
    rows = [json.loads(line) for line in (run_dir / "progress.jsonl").read_text().splitlines()]
    assert [r["update"] for r in rows] == [1, 2, 3, 4] and not any(r.get("stale") for r in rows)
    csv_updates = [int(r["update"]) for r in csv.DictReader(open(run_dir / "progress.csv"))]
    assert csv_updates == [1, 2, 3, 4]
    # Same weights, RNG and layouts from the checkpoint on: the flown result is the whole run's.
    assert again["per_seed"] == whole["per_seed"]
