"""The ``glo-experiments`` command: the paper's figures by one command each.

    glo-experiments fig5|fig6|fig7|fig9|fig10|fig11|objective|all [--budget smoke|medium|paper]
                    [--seeds N] [--address RAY_ADDRESS] [--jobs N] [--out results/BUDGET]

Every run a figure needs is keyed by its full spec; finished runs (``runs/NAME/result.json``) are
never run again, so a killed sweep started again finishes only the missing runs. Runs are Ray
tasks of one CPU each: on this machine (``--jobs`` CPUs), or on a Ray cluster (``--address``;
every node needs this repository, built, at the same path). Each figure is written as
``OUT/FIG/FIG.csv`` and ``OUT/FIG/FIG.png``, and ``OUT/summary.md`` tables the held-out results.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from .budgets import BUDGETS, budget
from .figures import FIGURES, TOP3, all_specs, draw, table
from .runs import REPO, run_all


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glo-experiments", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("figures", nargs="+", choices=[*FIGURES, "all"], help="figures to regenerate (all: every one)")
    ap.add_argument("--budget", default="smoke", choices=list(BUDGETS),
                    help="smoke: a CI pipeline check in minutes; medium: this machine, ~2 h a figure; paper: 2e6 steps x 5 seeds (default smoke)")
    ap.add_argument("--seeds", type=int, help="training seeds per configuration (default: the budget's)")
    ap.add_argument("--address", help="Ray cluster address (e.g. ray://head:10001 or auto); default: a local Ray with --jobs CPUs")
    ap.add_argument("--jobs", type=int, default=2, help="CPUs of the local Ray, one run each (default 2)")
    ap.add_argument("--top3", default=",".join(TOP3), help=f"Fig. 11's three baselines beside GLo-MAPPO (default {','.join(TOP3)})")
    ap.add_argument("--out", help="results directory (default results/BUDGET)")
    ap.add_argument("--retry-failed", action="store_true", help="run again the runs whose result is a failure (e.g. after a fix)")
    ap.add_argument("--draw-only", action="store_true",
                    help="run nothing: draw the figures from the runs finished so far (the others are counted as not run yet)")
    ap.add_argument("--plan", action="store_true",
                    help="print how many runs each figure needs, how many are finished and the CPU-hours left (from glo-train bench's measured speeds, experiments/cost.py), run nothing")
    ap.add_argument("--bench", help="comma-separated glo-train bench result directories the --plan estimate uses (default: results/bench/*/ but before_*)")
    a = ap.parse_args(argv)
    b = budget(a.budget, a.seeds)
    root = Path(a.out) if a.out else REPO / "results" / a.budget
    names = list(FIGURES) if "all" in a.figures else list(dict.fromkeys(a.figures))
    layouts = {f: FIGURES[f](b, top3=a.top3.split(",")) for f in names}
    specs = [s for f in names for s in all_specs(layouts[f])]
    if a.plan:
        from .cost import bench_dirs, load_speeds, run_seconds

        speeds = load_speeds(bench_dirs(a.bench))
        seen: dict[str, float | None] = {}
        total_left = total_all = 0.0
        unknown: set[str] = set()
        for f in names:
            ss = {s.name(): s for s in all_specs(layouts[f])}
            done = {n for n in ss if (root / "runs" / n / "result.json").exists()}
            left = all_ = 0.0
            for n, s in ss.items():
                sec = run_seconds(s, speeds)
                if sec is None:
                    unknown.add(s.learner)
                    continue
                all_ += sec
                if n not in done:
                    left += sec
                if n not in seen:
                    seen[n] = sec
                    total_all += sec
                    total_left += 0.0 if n in done else sec
            print(f"{f}: {len(ss)} runs, {len(done)} finished, {left / 3600:.1f} CPU-hours left of {all_ / 3600:.1f}")
        print(f"all: {len(seen)} distinct runs, {total_left / 3600:.1f} CPU-hours left of {total_all / 3600:.1f} "
              f"(one CPU a run; speeds from glo-train bench, experiments/cost.py)")
        if unknown:
            print(f"not estimated (never benched at their U): {', '.join(sorted(unknown))}")
        return 0
    # SIGTERM stops the sweep like Ctrl-C: Ray is shut down and its workers stopped; the finished
    # runs stay finished.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        if a.draw_only:
            results = {s.name(): json.loads(f.read_text()) for s in specs if (f := root / "runs" / s.name() / "result.json").exists()}
        else:
            results = run_all(specs, root, a.address, a.jobs, retry_failed=a.retry_failed)
    except KeyboardInterrupt:
        print("interrupted: finished runs are kept; the same command resumes the sweep", file=sys.stderr)
        return 130
    for f in names:
        for p in draw(f, layouts[f], results, root, b):
            print(p)
        command = f"glo-experiments {f} --budget {a.budget}" + (f" --seeds {a.seeds}" if a.seeds else "")
        (root / f / f"{f}.md").write_text("\n".join([f"Command: `{command}`", "", *table(f, layouts[f], results)]) + "\n")
    # The summary gathers every figure drawn so far under this results directory.
    head = [f"# Held-out results ({b.note})", "",
            "Each cell: mean ± 95 % half-width over training seeds (over held-out layouts for heuristic and random).", "",
            "| figure | policy | case | EE eq. 22 (Mbit/J) | EE global (Mbit/J) | EDs served | UAVs at CS at T | D_safe events | over |",
            "|---|---|---|---|---|---|---|---|---|"]
    body, commands = [], []
    for f in FIGURES:
        md = root / f / f"{f}.md"
        if md.exists():
            lines = md.read_text().splitlines()
            commands.append(lines[0])
            body += [x for x in lines[1:] if x.startswith("|")]
    summary = root / "summary.md"
    summary.write_text("\n".join(head + body + ["", *commands]) + "\n")
    print(summary)
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
