"""scripts/epymarl_check.sh --short: glo-train and EPyMARL (mappo, qmix; seed 1; 3,200 steps of
a 40-step scenario) into a report; runs only where EPYMARL_DIR points at an EPyMARL checkout
(commit cbc38c0; .ci/run sets it where a snapshot exists), about 2 minutes on 2 cores."""

import csv
import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(not os.environ.get("EPYMARL_DIR"), reason="EPYMARL_DIR is not set (an EPyMARL checkout at cbc38c0)")

T, STEPS = 40, 3200
# points of each curve: glo-train logs each update of E whole episodes (mappo E = 16, qmix
# E = 8); EPyMARL each run of its parallel runner (10 episodes) and each episode of its episode
# runner (qmix)
POINTS = {("ours", "mappo"): STEPS // (16 * T), ("ours", "qmix"): STEPS // (8 * T),
          ("epymarl", "mappo"): STEPS // (10 * T), ("epymarl", "qmix"): STEPS // T}


@pytest.fixture(scope="module")
def short_check(tmp_path_factory):
    base = tmp_path_factory.mktemp("epymarl_check")
    work, out = base / "work", base / "out"
    p = subprocess.run(["bash", "scripts/epymarl_check.sh", "--short", "--work", str(work), "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-4000:]
    return work, out


def test_short_check_writes_the_report(short_check):
    work, out = short_check
    for name in ("curves.csv", "table.csv", "table.md", "mappo.png", "qmix.png"):
        assert (out / name).stat().st_size > 0, name
    table = list(csv.DictReader(open(out / "table.csv")))
    assert sorted((r["side"], r["alg"]) for r in table) == sorted(POINTS)
    for r in table:
        assert int(r["env_steps"]) == STEPS
        assert float(r["steps_per_s"]) > 0 and float(r["final_return"]) == float(r["final_return"])  # not NaN
    md = (out / "table.md").read_text()
    assert "| mappo | EPyMARL |" in md and "| qmix | glo-train |" in md


def test_both_curves_cover_the_budget(short_check):
    work, out = short_check
    rows = list(csv.DictReader(open(out / "curves.csv")))
    for (side, alg), n in POINTS.items():
        steps = [int(r["env_steps"]) for r in rows if r["side"] == side and r["alg"] == alg]
        assert len(steps) == n, (side, alg, steps)
        assert steps == sorted(steps) and steps[-1] == STEPS, (side, alg, steps)


def test_epymarl_ran_the_glo_env_as_configured(short_check):
    work, _ = short_check
    for alg, common in (("mappo", False), ("qmix", True)):
        run = work / "runs" / "epymarl" / f"{alg}_s1"
        cfg = json.loads((run / "config.json").read_text())
        assert cfg["env"] == "glo" and cfg["env_args"]["sets"] == [f"time.steps={T}"]
        assert cfg["env_args"]["layout_seed"] == 1 and cfg["env_args"]["time_limit"] is None
        assert cfg["common_reward"] is common and cfg["t_max"] == STEPS - 1
        if alg == "qmix":
            assert cfg["buffer_size"] == 64 and cfg["env_args"]["layout_stride"] == 1
        m = json.loads((run / "metrics.json").read_text())
        assert m["ep_length_mean"]["values"][-1] == T
        # the episode figures of the info dict are the episode's: reward_sum is the logged return
        ret = m["return_mean" if common else "total_return_mean"]["values"]
        assert ret == pytest.approx(m["reward_sum_mean"]["values"], rel=1e-4, abs=1e-2)
