"""Training curves of a run (progress.csv) as one PNG."""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _read(run: str | Path) -> list[dict]:
    with open(Path(run) / "progress.jsonl") as f:
        return [json.loads(line) for line in f if line.strip()]


def _series(rows: list[dict], key: str):
    pts = [(r["env_steps"], r[key]) for r in rows if key in r and r[key] is not None and not math.isnan(r[key])]
    return list(zip(*pts)) if pts else ([], [])


PANELS = [
    ("episode_return", "team return (sum of r[t])"),
    ("ee_mbit_per_j", "EE eq. 22, time avg (Mbit/J)"),
    ("ee_global_mbit_per_j", "EE global (Mbit/J)"),
    ("associated_mean", "EDs served (mean)"),
    ("arrived", "UAVs at the CS at T"),
    ("collisions", "collision steps (UAV-steps)"),
    ("value_loss", "critic loss (normalised)"),
    ("entropy", "policy entropy (sum of 4 heads, nats)"),
    ("approx_kl", "approx. KL per update"),
]


def plot_run(run: str | Path | list, out: str | Path) -> None:
    """Training curves of one run, or of several (one per training seed) on the same axes:
    sampled training episodes as lines, greedy evaluations on held-out seeds as dots."""
    runs = run if isinstance(run, list) else [run]
    fig, axes = plt.subplots(3, 3, figsize=(13, 9.5))
    for i, r in enumerate(runs):
        rows = _read(r)
        name = Path(r).name
        for ax, (key, title) in zip(axes.flat, PANELS):
            line, = ax.plot(*_series(rows, key), lw=1.0, alpha=0.8, label=f"{name}: training (sampled)")
            ek = f"eval_{key.replace('episode_return', 'reward_sum')}"
            ex, ey = _series(rows, ek)
            if ex:
                ax.plot(ex, ey, "o--", ms=3, lw=0.8, color=line.get_color(), label=f"{name}: greedy, held-out seeds")
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("environment steps")
            ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=6 if len(runs) > 1 else 8)
    fig.suptitle("GLo-MAPPO training: " + ", ".join(Path(r).name for r in runs))
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
