"""scripts/bench_scale.py: its numpy step (written from the equations) against the Rust
environment step by step, and the benchmark's command line against a stand-in `glo bench-step`."""

import importlib.util
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import glo_env

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bench_scale", ROOT / "scripts" / "bench_scale.py")
bs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bs)

REL = 1e-9
STEPS = 60


def close(actual, expected, what):
    np.testing.assert_allclose(actual, expected, rtol=REL, atol=0, err_msg=what)


def dotted(table, key):
    for part in key.split("."):
        table = table[part]
    return table


def test_numpy_constants_are_the_rust_default_scenario():
    toml = tomllib.loads(glo_env.make_scenario().toml)
    for key, value in {**bs.DEFAULTS, **bs.READINGS}.items():
        assert dotted(toml, key) == value, key


def reference_association(c, gdb, h2):
    """Algorithm 1 as a plain double loop (the Rust loop, transcribed)."""
    n_u, n_v = gdb.shape
    load, out = [0] * n_u, []
    r2, alt2 = c["association.r_comm_m"] ** 2, c["uav.altitude_m"] ** 2
    for v in range(n_v):
        best, best_g = -1, -np.inf
        for u in range(n_u):
            if load[u] < c["association.quota"] and h2[u, v] + alt2 <= r2 and gdb[u, v] > best_g:
                best, best_g = u, gdb[u, v]
        if best >= 0:
            load[best] += 1
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("quota", [1, 3, 16])
def test_event_association_is_the_sequential_loop(rng, quota):
    """Ties (rounded gains), out-of-range EDs, quotas that bind early and late, all UAVs full."""
    c = {**bs.DEFAULTS, "association.quota": quota}
    for _ in range(20):
        n_u, n_v = int(rng.integers(1, 8)), int(rng.integers(0, 700))
        gdb = np.round(rng.uniform(-100, -75, (n_u, n_v)))
        h2 = rng.uniform(0, 600.0**2, (n_u, n_v))
        np.testing.assert_array_equal(bs.associate(c, gdb, h2), reference_association(c, gdb, h2))


def run_both(uavs, eds, seed=7, steps=STEPS, sets=(), **overrides):
    """Steps glo_env's Rust Env and NumpyStep with the same random actions, comparing each step."""
    sc = glo_env.make_scenario(seed=seed, uavs=uavs, eds=eds, sets=list(sets), **overrides)
    env = glo_env._core.Env(sc, 0)
    env.reset()
    ns = bs.NumpyStep(uavs, eds, seed, eds_xy=sc.ed_positions, starts_xy=sc.start_positions)
    tables = sc.action_tables
    close(np.degrees(ns.tables["directions"]), tables["direction_deg"], "direction table")
    close(ns.tables["speeds"], tables["speed_mps"], "speed table")
    np.testing.assert_array_equal(ns.pos, env.positions)
    np.testing.assert_array_equal(ns.assoc, env.association)
    # G[0] against the Rust primitive (the Env does not expose its gain matrix).
    close(bs.db_to_linear(ns.gains_db), glo_env.model.gain_matrix(ns.pos, ns.eds, scenario=sc), "G[0]")
    rng = np.random.default_rng(seed + 1000 * uavs + eds)
    seen = {"collision": 0, "slowed": 0, "decoded": 0, "full": 0, "unassociated": 0}
    for t in range(steps):
        a = ns.sample_actions(rng)
        out = ns.step(a)
        _, _, _, done, info = env.step(np.ascontiguousarray(a.reshape(-1), dtype=np.int64))
        at = f"step {t}"
        assert info["t"] == out["t"] == t and done == out["done"]
        for k in ("associated", "decoded", "collision"):
            np.testing.assert_array_equal(out[k], info[k], err_msg=f"{k}, {at}")
        for k in ("rate_bps", "ed_power_w", "ed_tx_power_w", "p_prop_w", "d_cs_m"):
            close(out[k], info[k], f"{k}, {at}")
        # zeta is not in the info: the Rust eq. 21 of the Rust figures.
        p = np.asarray(info["ed_power_w"])
        close(out["zeta"], np.divide(info["rate_bps"], p, out=np.zeros_like(p), where=p > 0), f"zeta, {at}")
        close([out["ee_sys"], out["ee_global"]], [info["ee_sys"], info["ee_global"]], f"EE, {at}")
        close(out["new_pos"], env.positions, f"positions, {at}")
        np.testing.assert_array_equal(out["next_assoc"], env.association, err_msg=f"association, {at}")
        seen["collision"] += int(out["collision"].sum())
        seen["slowed"] += int((out["speed_idx"] < ns.tables["clamp"][a[:, 1]]).sum())
        seen["decoded"] += int(out["decoded"].sum())
        seen["full"] += int((out["associated"] == bs.DEFAULTS["association.quota"]).sum())
        seen["unassociated"] += int((out["assoc"] < 0).sum())
    return seen


def test_numpy_step_matches_rust_3x60():
    seen = run_both(3, 60)
    assert seen["decoded"] > 0


def test_numpy_step_matches_rust_5x400():
    seen = run_both(5, 400)
    assert seen["decoded"] > 0 and seen["full"] > 0 and seen["unassociated"] > 0


def test_numpy_step_matches_rust_20x2000():
    """Many fill events per association (20 quotas), a few steps."""
    seen = run_both(20, 2000, steps=15)
    assert seen["full"] > 0 and seen["unassociated"] > 0


def test_numpy_step_matches_rust_when_uavs_crowd():
    """Starts on a 20 m ring around the CS (every heading is relative to it, so they keep
    crowding it): the D_safe slow-down, with the UAVs moved before at their new position, and
    the collision flags."""
    ring = [[900.0 + 20.0 * math.cos(k * math.pi / 3), 900.0 + 20.0 * math.sin(k * math.pi / 3)] for k in range(6)]
    seen = run_both(6, 60, steps=STEPS, uav__start=ring)
    assert seen["collision"] > 0 and seen["slowed"] > 0


def test_numpy_step_matches_rust_on_gain_ties():
    """EDs on the diagonal are equidistant from the two default starts: equal gains, lowest index."""
    eds = [[float(x), float(x)] for x in range(20, 420, 20)] + [[900.0, 100.0], [100.0, 900.0]]
    run_both(2, len(eds), steps=10, ed__positions=eds)


FAKE_GLO = """#!{python}
import json, sys
a = sys.argv[1:]
if a[0] != "bench-step":
    sys.exit(2)
v = lambda f: int(a[a.index(f) + 1])
print("a log line")
print(json.dumps({{"uavs": v("--uavs"), "eds": v("--eds"), "steps": v("--steps"),
                  "step_s": 1e-6 * v("--eds"), "obs_s": 1e-6, "state_s": 2e-6,
                  "full_gains_s": 5e-6}}))
"""


def test_bench_cli_with_a_stand_in_glo(tmp_path, capsys):
    glo = tmp_path / "glo"
    glo.write_text(FAKE_GLO.format(python=sys.executable))
    glo.chmod(0o755)
    out_json, out_csv = tmp_path / "b.json", tmp_path / "b.csv"
    rc = bs.main(["--sizes", "2x50,3x70", "--steps", "3", "--repeats", "2", "--glo", str(glo),
                  "--json", str(out_json), "--csv", str(out_csv)])
    assert rc == 0
    table = capsys.readouterr().out
    assert "| U | V | Rust step | numpy step | numpy / Rust | Rust step + rest of G |" in table
    assert "| 2 | 50 | 50 us |" in table and "| 3 | 70 | 70 us |" in table
    assert table.splitlines()[2].endswith("| 55 us |")
    rows = json.loads(out_json.read_text())
    assert [(r["uavs"], r["eds"]) for r in rows] == [(2, 50), (3, 70)]
    assert all(r["numpy_step_s"] > 0 and r["ratio"] == r["numpy_step_s"] / r["rust_step_s"] for r in rows)
    assert out_csv.read_text().splitlines()[0].startswith("uavs,eds,steps,numpy_step_s,rust_step_s")


def test_bench_cli_names_a_missing_glo_or_subcommand(tmp_path, capsys):
    assert bs.main(["--sizes", "2x10", "--steps", "1", "--glo", str(tmp_path / "nope")]) == 2
    assert "no glo binary at" in capsys.readouterr().err
    old = tmp_path / "old-glo"
    old.write_text("#!/bin/sh\necho \"error: unrecognized subcommand 'bench-step'\" >&2\nexit 2\n")
    old.chmod(0o755)
    assert bs.main(["--sizes", "2x10", "--steps", "1", "--glo", str(old)]) == 2
    assert "no bench-step subcommand" in capsys.readouterr().err
    assert bs.main(["--sizes", "2x10", "--steps", "2", "--no-rust"]) == 0
    assert "| 2 | 10 | n/a |" in capsys.readouterr().out


def test_bench_help_explains_every_flag():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_scale.py"), "--help"],
                       capture_output=True, text=True, check=True)
    for flag in ("--sizes", "--steps", "--repeats", "--seed", "--glo", "--no-rust", "--json", "--csv"):
        assert flag in r.stdout


def test_bench_cli_with_the_built_glo(capsys):
    """The real `glo bench-step`, where target/release/glo is built and has it."""
    if not bs.DEFAULT_GLO.is_file():
        pytest.skip(f"{bs.DEFAULT_GLO} is not built")
    r = subprocess.run([str(bs.DEFAULT_GLO), "bench-step", "--help"], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("this glo has no bench-step subcommand")
    assert bs.main(["--sizes", "2x30", "--steps", "5", "--repeats", "1"]) == 0
    row = capsys.readouterr().out.splitlines()[2]
    assert row.startswith("| 2 | 30 |") and "n/a" not in row
