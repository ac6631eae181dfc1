"""The figures: which runs each needs at a budget (``runs``), and how it is drawn from their
results (``draw``: CSV + PNG under ``ROOT/FIG/``, mean and 95 % bands over training seeds, the
heuristic and random in every figure, the budget on every plot)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import numpy as np

from .budgets import Budget
from .runs import BASELINES, RunSpec, glo_bin

LEARNERS = ["mappo", "ippo", "maa2c", "coma", "vdn", "qmix"]
TOP3 = ["ippo", "maa2c", "qmix"]  # Fig. 11's baselines beside GLo-MAPPO (override: --top3)
ABLATIONS = ["fixed-sf", "fixed-tp", "static", "all-fixed", "random-association", "fixed-association"]
# Two-sided 95 % quantiles of Student's t for 1..9 degrees of freedom (1.96 beyond).
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
METRICS = [("ee_mbit_per_j", "EE eq. 22 (Mbit/J)"), ("ee_global_mbit_per_j", "EE global (Mbit/J)"),
           ("ed_tx_power_w", "ED transmit power (W)"), ("associated_mean", "EDs served (mean)"),
           ("arrived", "UAVs at the CS at T"), ("collisions", "D_safe events (UAV-steps)"), ("reward_sum", "team return")]


def ablation_sets(name: str) -> list[str]:
    """The scenario keys of a named ablation (the model's ABLATIONS table, through glo_env)."""
    import glo_env

    return list(glo_env.ablation_overrides(name))


def spec(b: Budget, learner: str, seed: int | None, uavs: int = 2, eds: int = 50, sets=(), **config) -> RunSpec:
    """A run at budget ``b``: a learner trained with ``seed``, or a baseline (seed None)."""
    base = {"uavs": uavs, "eds": eds, "sets": [*b.scenario, *sets]}
    if learner in BASELINES:
        return RunSpec(learner, {**base, **config}, tuple(b.test_seeds()))
    import dataclasses

    from ..learners import learner as learner_module

    fields = {f.name for f in dataclasses.fields(learner_module(learner).Config)}
    budget = {k: v for k, v in b.overrides(learner).items() if k in fields}  # "*" keys a learner has
    return RunSpec(learner, {**base, "seed": seed, "total_steps": b.steps, **budget, **config}, tuple(b.test_seeds()))


def group(b: Budget, learner: str, **kw) -> list[RunSpec]:
    """One run per training seed (one run for a baseline)."""
    if learner in BASELINES:
        return [spec(b, learner, None, **kw)]
    return [spec(b, learner, s, **kw) for s in b.seeds]


# ---- which runs: {figure: {series label: [RunSpec, ...]}}, nested by x where the figure has an x axis


def fig5(b: Budget, **_):
    lr = {f"lr {v:g}": group(b, "mappo", lr=v, critic_lr=v) for v in (0.3, 3e-3, 3e-4, 3e-5)}
    clip = {f"clip {v:g}": group(b, "mappo", clip=v) for v in (0.2, 0.02, 0.002, 0.0002)}
    gamma = {f"gamma {v:g}": group(b, "mappo", gamma=v) for v in (0.9, 0.95, 0.99)}
    return {"panels": {"learning rate": lr, "clip": clip, "discount": gamma}, "baselines": {k: group(b, k) for k in BASELINES}}


def fig7(b: Budget, **_):
    curves = {name: group(b, name, eds=20) for name in LEARNERS}
    sweep = {name: {v: group(b, name, eds=v) for v in b.v_sweep} for name in [*LEARNERS, *BASELINES]}
    return {"curves": curves, "sweep": sweep, "baselines": {k: group(b, k, eds=20) for k in BASELINES}}


def fig9(b: Budget, **_):
    cases = {"none": []} | {a: ablation_sets(a) for a in ABLATIONS}
    return {"bars": {name: {case: group(b, name, sets=s) for case, s in cases.items()} for name in ["mappo", *BASELINES]}}


def fig10(b: Budget, **_):
    cases = {"perfect CSI": [], "noisy CSI (sigma^2 = 0.03)": ["observation.noisy_gains=true"]}
    return {"bars": {name: {case: group(b, name, sets=s) for case, s in cases.items()} for name in [*LEARNERS, *BASELINES]}}


def fig11(b: Budget, top3=TOP3, **_):
    return {"sweep": {name: {v: group(b, name, eds=v) for v in b.v_large} for name in ["mappo", *top3, *BASELINES]}}


def objective(b: Budget, **_):
    presets = ("paper", "mission")
    return {"bars": {name: {p: group(b, name, preset=p) for p in presets} for name in ["mappo", *BASELINES]}}


def fig6(b: Budget, **_):
    return {"policy": group(b, "mappo", eds=20)[:1]}


FIGURES = {"fig5": fig5, "fig6": fig6, "fig7": fig7, "fig9": fig9, "fig10": fig10, "fig11": fig11, "objective": objective}


def all_specs(layout) -> list[RunSpec]:
    """Every RunSpec in a figure's layout (nested dicts and lists)."""
    if isinstance(layout, RunSpec):
        return [layout]
    if isinstance(layout, dict):
        return [s for v in layout.values() for s in all_specs(v)]
    if isinstance(layout, list):
        return [s for v in layout for s in all_specs(v)]
    return []


# ---- statistics and drawing


def interval(x) -> tuple[float, float]:
    """Mean and the 95 % half-width (Student t over the values; 0 for one value; NaN for none)."""
    x = np.asarray(x, dtype=float)
    if len(x) == 0:
        return float("nan"), float("nan")
    if len(x) < 2:
        return float(x.mean()), 0.0
    return float(x.mean()), float(T975.get(len(x) - 1, 1.96) * x.std(ddof=1) / math.sqrt(len(x)))


def values(runs: list[RunSpec], results: dict, key: str) -> list[float]:
    """A figure of each finished run: per training seed for learners; per layout for a baseline.
    Failed runs (``status`` failed, e.g. a diverged learning rate) have none."""
    ok = [results[s.name()] for s in runs if s.name() in results and results[s.name()].get("status", "ok") == "ok"]
    if len(runs) == 1 and runs[0].learner in BASELINES:
        return [r[key] for r in ok[0]["per_seed"].values()] if ok else []
    return [r["mean"][key] for r in ok]


def failed(runs: list[RunSpec], results: dict) -> int:
    """How many of the runs failed."""
    return sum(s.name() in results and results[s.name()].get("status", "ok") != "ok" for s in runs)


def missing(runs: list[RunSpec], results: dict) -> int:
    """How many of the runs have not finished (``--draw-only`` on a sweep in progress)."""
    return sum(s.name() not in results for s in runs)


def curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, training episode return) of a run."""
    rows = list(csv.DictReader(open(run_dir / "progress.csv")))
    return np.array([float(r["env_steps"]) for r in rows]), np.array([float(r["episode_return"]) for r in rows])


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _curves(ax, series: dict, root: Path, baselines: dict, results: dict, writer, panel: str):
    for label, runs in series.items():
        cs = [curve(root / "runs" / s.name()) for s in runs if s.name() in results and (root / "runs" / s.name() / "progress.csv").exists()]
        if not cs:
            continue
        n = min(len(c[0]) for c in cs)
        x = cs[0][0][:n]
        y = np.stack([c[1][:n] for c in cs])
        m = y.mean(0)
        hw = np.array([interval(y[:, i])[1] for i in range(n)])
        ax.plot(x, m, label=label)
        ax.fill_between(x, m - hw, m + hw, alpha=0.2)
        for i in range(n):
            writer.writerow([panel, label, "episode_return", int(x[i]), m[i], hw[i], len(runs)])
    for k, runs in baselines.items():
        m, hw = interval(values(runs, results, "reward_sum"))
        ax.axhline(m, ls="--", color="k" if k == "heuristic" else "grey", label=f"{k} (held-out layouts)")
        writer.writerow([panel, k, "reward_sum", "", m, hw, len(values(runs, results, "reward_sum"))])
    ax.set_xlabel("environment steps")
    ax.set_ylabel("team return per episode")
    ax.legend(fontsize=7)


def _sweep(axes, sweep: dict, results: dict, writer, keys, xlabel):
    for ax, (key, label) in zip(axes, keys):
        for name, by_x in sweep.items():
            xs = sorted(by_x)
            st = [interval(values(by_x[x], results, key)) for x in xs]
            m, hw = np.array([s[0] for s in st]), np.array([s[1] for s in st])
            style = {"ls": "--", "color": "k"} if name == "heuristic" else {"ls": ":", "color": "grey"} if name == "random" else {}
            ax.errorbar(xs, m, yerr=hw, marker="o", capsize=3, label=name, **style)
            for x, (a, h) in zip(xs, st):
                writer.writerow([label, name, key, x, a, h, len(values(by_x[x], results, key))])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.legend(fontsize=7)


def _bars(axes, bars: dict, results: dict, writer, keys):
    names = list(bars)
    cases = list(next(iter(bars.values())))
    width = 0.8 / len(names)
    for ax, (key, label) in zip(axes, keys):
        for i, name in enumerate(names):
            st = [interval(values(bars[name][c], results, key)) for c in cases]
            ax.bar(np.arange(len(cases)) + i * width, [s[0] for s in st], width, yerr=[s[1] for s in st], capsize=2, label=name)
            for c, (a, h) in zip(cases, st):
                writer.writerow([label, name, key, c, a, h, len(values(bars[name][c], results, key))])
        ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, cases, rotation=20, fontsize=7)
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)


def draw(fig: str, layout: dict, results: dict, root: Path, b: Budget) -> list[Path]:
    """Draws one figure into ROOT/FIG/FIG.png and FIG.csv; returns the files written."""
    plt = _plt()
    out = Path(root) / fig
    out.mkdir(parents=True, exist_ok=True)
    csv_path, png = out / f"{fig}.csv", out / f"{fig}.png"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["panel", "series", "metric", "x", "mean", "ci95_half_width", "n"])
        if fig == "fig5":
            panels = layout["panels"]
            figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4))
            for ax, (title, series) in zip(axes, panels.items()):
                _curves(ax, series, root, layout["baselines"], results, w, title)
                ax.set_title(title)
        elif fig == "fig7":
            figure, axes = plt.subplots(1, 3, figsize=(16, 4.5))
            _curves(axes[0], layout["curves"], root, layout["baselines"], results, w, "returns, U=2 V=20")
            axes[0].set_title("(a) returns, U = 2, V = 20")
            _sweep(axes[1:], layout["sweep"], results, w, [METRICS[2], METRICS[1]], "V (EDs)")
            axes[1].set_title("(b) ED power vs V")
            axes[2].set_title("(c) EE vs V")
        elif fig == "fig11":
            figure, axes = plt.subplots(1, 3, figsize=(16, 4.5))
            _sweep(axes, layout["sweep"], results, w, [METRICS[1], METRICS[0], METRICS[3]], "V (EDs)")
        elif fig in ("fig9", "fig10", "objective"):
            keys = [METRICS[1], METRICS[0], METRICS[3], METRICS[4]]
            figure, axes = plt.subplots(1, 4, figsize=(18, 4.5))
            _bars(axes, layout["bars"], results, w, keys)
        elif fig == "fig6":
            figure = _fig6(plt, layout, results, root, out, w)
        figure.suptitle(f"{fig} — {b.note}", fontsize=9)
        figure.tight_layout()
        figure.savefig(png, dpi=110)
        plt.close(figure)
    return [csv_path, png]


def _fig6(plt, layout, results, root, out, writer):
    s = layout["policy"][0]
    r = results[s.name()]
    onnx = Path(root) / "runs" / s.name() / r["onnx"]
    seed = s.test_seeds[0]
    trace = out / "fig6_trace.jsonl"
    subprocess.run([glo_bin(), "episode", "--policy", str(onnx), "--seed", str(seed), "--trace", str(trace)],
                   check=True, capture_output=True, text=True)
    lines = [json.loads(x) for x in open(trace)]
    head, steps = lines[0], lines[1:]
    eds = np.array(head["eds"])
    U = len(steps[0]["uav"])
    figure = plt.figure(figsize=(16, 4.8))
    ax = figure.add_subplot(1, 3, 1)
    ax.scatter(eds[:, 0], eds[:, 1], s=8, c="tab:green", label="EDs")
    for u in range(U):
        xy = np.array([[st["uav"][u]["x"], st["uav"][u]["y"]] for st in steps])
        ax.plot(xy[:, 0], xy[:, 1], label=f"UAV {u}")
        for t, (x, y) in enumerate(xy):
            writer.writerow(["trajectory", f"uav{u}", "xy", t, x, y, 1])
    cs = head.get("cs") or head.get("scenario", {}).get("uav", {}).get("cs")
    if cs:
        ax.scatter([cs[0]], [cs[1]], marker="*", s=150, c="k", label="CS")
    ax.set_title(f"(a) trajectories, layout {seed}")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    ax3 = figure.add_subplot(1, 3, 2, projection="3d")
    mid = steps[len(steps) // 2]
    ax3.scatter(eds[:, 0], eds[:, 1], 0, s=6, c="tab:green")
    height = 150.0
    for u, st in enumerate(mid["uav"]):
        ax3.scatter([st["x"]], [st["y"]], [height], s=30)
        for e in st["associated"]:
            ax3.plot([st["x"], eds[e, 0]], [st["y"], eds[e, 1]], [height, 0], lw=0.5, c=f"C{u}")
    ax3.set_title(f"(b) links at t = {mid['t']}")
    ax = figure.add_subplot(1, 3, 3)
    for u in range(U):
        n = [len(st["uav"][u]["associated"]) for st in steps]
        ax.plot(range(len(n)), n, label=f"UAV {u}")
        for t, k in enumerate(n):
            writer.writerow(["connected", f"uav{u}", "associated", t, k, 0, 1])
    ax.set_xlabel("step")
    ax.set_ylabel("connected EDs")
    ax.set_title("(c) connected EDs")
    ax.legend(fontsize=7)
    return figure


def table(fig: str, layout: dict, results: dict) -> list[str]:
    """Markdown rows of a figure's held-out results: series, case, EE eq. 22, EE global, served,
    arrivals (mean +- 95 % over training seeds, or over layouts for a baseline)."""
    rows = []

    def add(name, case, runs):
        cells = []
        for key in ("ee_mbit_per_j", "ee_global_mbit_per_j", "associated_mean", "arrived", "collisions"):
            v = values(runs, results, key)
            m, h = interval(v)
            cells.append(f"{m:.2f} ± {h:.2f}")
        n = f"{len(v)} layouts" if runs[0].learner in BASELINES else f"{len(v)} seeds"
        if failed(runs, results):
            n += f", {failed(runs, results)} failed"
        if missing(runs, results):
            n += f", {missing(runs, results)} not run yet"
        rows.append(f"| {fig} | {name} | {case} | " + " | ".join(cells) + f" | {n} |")

    if "bars" in layout:
        for name, cases in layout["bars"].items():
            for case, runs in cases.items():
                add(name, case, runs)
    for key in ("sweep",):
        for name, by_x in layout.get(key, {}).items():
            for x, runs in by_x.items():
                add(name, f"V={x}", runs)
    if "curves" in layout:
        for name, runs in layout["curves"].items():
            add(name, "U=2 V=20", runs)
    if "panels" in layout:
        for panel in layout["panels"].values():
            for name, runs in panel.items():
                add("mappo", name, runs)
    for name, runs in layout.get("baselines", {}).items():
        add(name, "held-out layouts", runs)
    if "policy" in layout:
        add("mappo", "Fig. 6's policy (U=2 V=20, first seed)", layout["policy"])
    return rows
