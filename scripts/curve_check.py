"""Issue 24, item 5: does the learning curve of ``glo-train mappo`` at the new defaults overlap or
beat the curve of the defaults before issue 24, at every evaluation point?

    python scripts/curve_check.py [--dir results/bench/curves]

Reads DIR/before_sSEED/progress.csv and DIR/after_sSEED/progress.csv (each written by
``glo-train mappo --steps 2e6 --seed SEED --eval-every 200000``, the "before" runs with the code of
the commit before issue 24), takes the greedy evaluations (eval_* columns, 5 held-out layouts
1001-1005) at each evaluation point, and writes DIR/AFTER_curves.csv, DIR/AFTER_curves.png (mean and 95 %
band over seeds of EE, EDs served and UAVs home against env steps) and DIR/AFTER_curves.md: per point
and figure, both means with their 95 % half-widths, and whether "after" overlaps or beats
"before" (its interval reaches the other's, or its mean is higher)."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

FIGS = [("eval_ee_mbit_per_j", "EE eq. 22 (Mbit/J)"), ("eval_associated_mean", "EDs served"), ("eval_arrived", "UAVs at the CS at T")]
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776}


def points(run: Path) -> dict[int, dict[str, float]]:
    """{env steps: {figure: value}} of a run's evaluation rows."""
    out = {}
    for r in csv.DictReader(open(run / "progress.csv")):
        if r.get("eval_arrived", "") != "":
            out[int(r["env_steps"])] = {k: float(r[k]) for k, _ in FIGS}
    return out


def ci(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    if len(x) < 2:
        return float(x.mean()), 0.0
    return float(x.mean()), float(T975.get(len(x) - 1, 1.96) * x.std(ddof=1) / math.sqrt(len(x)))


def by_grid(runs: list[dict[int, dict]], grid: list[int]) -> dict[int, list[dict]]:
    """Each run's evaluation nearest to each grid point (runs evaluate at their own update ends)."""
    out = {}
    for g in grid:
        out[g] = [r[min(r, key=lambda s: abs(s - g))] for r in runs if r]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default="results/bench/curves", help="the curve runs' directory (default results/bench/curves)")
    ap.add_argument("--after", default="after", help="prefix of the runs compared with before_s* (default after: AFTER_sSEED); the outputs are named AFTER_curves.*")
    a = ap.parse_args(argv)
    d = Path(a.dir)
    prefix = a.after
    sides = {side: [points(p) for p in sorted(d.glob(f"{side}_s*")) if (p / "progress.csv").exists()] for side in ("before", prefix)}
    if not all(sides.values()):
        print(f"need before_s* and after_s* runs in {d}", file=sys.stderr)
        return 2
    grid = list(range(200_000, 2_000_001, 200_000))
    grids = {s if s == "before" else "after": by_grid(runs, grid) for s, runs in sides.items()}
    sides = {"before": sides["before"], "after": sides[prefix]}
    rows, verdicts = [], []
    for g in grid:
        for k, label in FIGS:
            (mb, hb), (ma, ha) = (ci([p[k] for p in grids[s][g]]) for s in ("before", "after"))
            ok = ma >= mb or (ma + ha) >= (mb - hb)
            verdicts.append(ok)
            rows.append({"env_steps": g, "figure": k, "before_mean": mb, "before_ci95": hb, "after_mean": ma, "after_ci95": ha,
                         "seeds_before": len(grids["before"][g]), "seeds_after": len(grids["after"][g]), "overlaps_or_beats": ok})
    with open(d / f"{prefix}_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(FIGS), figsize=(5 * len(FIGS), 4))
    for ax, (k, label) in zip(axes, FIGS):
        for side, color in (("before", "tab:gray"), ("after", "tab:blue")):
            m = np.array([ci([p[k] for p in grids[side][g]])[0] for g in grid])
            h = np.array([ci([p[k] for p in grids[side][g]])[1] for g in grid])
            ax.plot(grid, m, color=color, label=f"{side} ({len(sides[side])} seeds)")
            ax.fill_between(grid, m - h, m + h, color=color, alpha=0.2)
        ax.set_xlabel("env steps")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"glo-train mappo: defaults before issue 24 vs {prefix} (greedy eval, 5 held-out layouts, mean and 95 % band)")
    fig.tight_layout()
    fig.savefig(d / f"{prefix}_curves.png", dpi=110)
    md = [f"Command: `python scripts/curve_check.py --dir {a.dir} --after {prefix}`", "",
          "| env steps | figure | before | after | overlaps or beats |", "|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['env_steps']:,} | {r['figure'][5:]} | {r['before_mean']:.3f} ± {r['before_ci95']:.3f} | "
                  f"{r['after_mean']:.3f} ± {r['after_ci95']:.3f} | {'yes' if r['overlaps_or_beats'] else 'NO'} |")
    md += ["", f"Holds at every point: {'yes' if all(verdicts) else 'no'} ({sum(verdicts)} of {len(verdicts)})"]
    (d / f"{prefix}_curves.md").write_text("\n".join(md) + "\n")
    print(d / f"{prefix}_curves.md")
    return 0 if all(verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
