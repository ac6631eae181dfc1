"""What a sweep costs before it runs: each run's CPU-seconds from measured speeds, for
``glo-experiments ... --plan``.

The model, and where each number comes from:
- training: ``total_steps`` over the learner's total env steps/s at the run's V, one torch thread
  (a sweep runs one run a CPU). The speeds are ``glo-train bench`` results (``bench.json`` files
  under ``results/bench/``, each measured at one (U, V)); between two measured V the time a step
  is interpolated linearly in V, beyond them extrapolated from the nearest two (the network
  input and the gain matrix grow linearly with V). A learner never benched has no estimate.
- after training: export and flying the held-out layouts with ``glo episode``, ``FLY_S`` a
  layout, and ``START_S`` to start the run (Python, torch and Ray's worker), measured from the
  medium budget's finished runs (``wall_s - train_wall_s`` over their layouts, rounded up).
- a baseline run only flies its layouts.
"""

from __future__ import annotations

import json
from pathlib import Path

from .runs import BASELINES, REPO, RunSpec

FLY_S = 1.0  # export + `glo episode` per held-out layout (medium runs: 0.2-1.0 s)
START_S = 5.0  # process, torch and Ray worker start of a run
BENCH_DIR = REPO / "results" / "bench"


def bench_dirs(spec: str | None = None) -> list[Path]:
    """The benchmark directories of an estimate: the comma-separated ``spec``, or every
    directory under results/bench/ with a bench.json except the ``before_*`` ones (the code before
    issue 24, kept for comparison)."""
    if spec:
        return [Path(x) for x in spec.split(",") if x]
    return sorted(p.parent for p in BENCH_DIR.glob("*/bench.json") if not p.parent.name.startswith("before"))


def load_speeds(dirs: list[Path], threads: int = 1) -> dict[str, list[tuple[int, int, float]]]:
    """{learner: [(U, V, total env steps/s), ...]} from DIR/bench.json of each of ``dirs``,
    the rows measured with ``threads`` torch threads."""
    out: dict[str, list[tuple[int, int, float]]] = {}
    for d in dirs:
        data = json.loads((Path(d) / "bench.json").read_text())
        u, v = data["meta"]["uavs"], data["meta"]["eds"]
        for r in data["rows"]:
            if r["learner"] != "ceiling" and r.get("threads", 1) == threads:
                out.setdefault(r["learner"], []).append((u, v, float(r["total_steps_per_s"])))
    return out


def seconds_per_step(points: list[tuple[int, int, float]], uavs: int, eds: int) -> float | None:
    """Seconds an env step at (U, V) from measured (U, V, steps/s) points of the same U
    (linear in V between or beyond the nearest two; the one point when only one is measured)."""
    pts = sorted({v: 1.0 / s for u, v, s in points if u == uavs}.items())
    if not pts:
        return None
    if len(pts) == 1:
        return pts[0][1]
    lo = [p for p in pts if p[0] <= eds]
    hi = [p for p in pts if p[0] > eds]
    a, b = (lo[-1], hi[0]) if lo and hi else ((pts[-2], pts[-1]) if lo else (pts[0], pts[1]))
    return max(a[1] + (b[1] - a[1]) * (eds - a[0]) / (b[0] - a[0]), min(a[1], b[1]) * 0.5)


def run_seconds(spec: RunSpec, speeds: dict) -> float | None:
    """A run's CPU-seconds (None: its learner has not been benched at its U)."""
    c = spec.config
    fly = FLY_S * len(spec.test_seeds)
    if spec.learner in BASELINES:
        return fly
    sps = seconds_per_step(speeds.get(spec.learner, []), c.get("uavs", 2), c.get("eds", 50))
    if sps is None:
        return None
    return START_S + c.get("total_steps", 2_000_000) * sps + fly
