"""The learner package: its shared parts against hand-worked values, every learner registered with
a documented Config, GLo-MAPPO reproducing the first update of the code before the package split
and its own whole curve with portable CPU kernels, and
every learner training on a tiny scenario, exporting and being evaluated.

Not timed: budgets are a few updates; the assertions are on what the code computes."""

import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from glo_train.flat import flat_len, from_flat, joint_log_probs, to_flat  # noqa: E402
from glo_train.learners import REGISTRY, learner  # noqa: E402
from glo_train.returns import gae, nstep_returns  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
NVEC = [17, 6, 6, 5]


def test_flat_index_is_row_major_with_tp_fastest():
    # Worked by hand: ((d * 6 + s) * 6 + f) * 5 + p.
    a = torch.tensor([[0, 0, 0, 1], [0, 0, 1, 0], [1, 0, 0, 0], [16, 5, 5, 4], [3, 2, 4, 1]])
    assert to_flat(a, NVEC).tolist() == [1, 5, 180, 3059, ((3 * 6 + 2) * 6 + 4) * 5 + 1]
    assert flat_len(NVEC) == 3060
    every = torch.arange(3060)
    assert torch.equal(to_flat(from_flat(every, NVEC), NVEC), every)


def test_flat_order_is_the_models():
    glo_env = pytest.importorskip("glo_env")
    # glo_env steps flat actions in the model's order; the same action given both ways must fly
    # the same episode.
    a = torch.tensor([[[3, 5, 2, 4], [9, 1, 0, 2]]])
    f = to_flat(a, NVEC).numpy()
    e1, e2 = glo_env.VecEnv(1, seed=5), glo_env.VecEnv(1, seed=5)
    e1.reset(), e2.reset()
    o1 = e1.step(a.numpy())
    o2 = e2.step(f)  # [n, U] is read as flat indices
    assert np.array_equal(o1[0], o2[0]) and np.array_equal(o1[2], o2[2])


def test_joint_log_probs_are_the_product_of_the_heads():
    g = torch.Generator().manual_seed(0)
    logits = [torch.randn(3, n, generator=g) for n in NVEC]
    lp = joint_log_probs(logits)
    assert lp.shape == (3, 3060)
    assert torch.allclose(lp.exp().sum(-1), torch.ones(3), atol=1e-5)
    a = torch.tensor([[4, 1, 3, 2]])
    idx = int(to_flat(a, NVEC))
    want = sum(torch.log_softmax(l[1], -1)[int(a[0, k])] for k, l in enumerate(logits))
    assert abs(float(lp[1, idx]) - float(want)) < 1e-5


def test_gae_and_nstep_returns_against_hand_values():
    # One env, one agent, T = 3, gamma 0.5; the episode ends at t = 2.
    r = torch.tensor([1.0, 2.0, 4.0]).view(3, 1, 1)
    v = torch.tensor([0.5, 1.0, 2.0]).view(3, 1, 1)
    d = torch.tensor([0.0, 0.0, 1.0]).view(3, 1)
    adv, ret = gae(r, v, d, torch.zeros(1, 1), 0.5, 1.0)
    # lambda = 1: returns are the discounted sums 1 + 0.5 * 2 + 0.25 * 4 = 3, 2 + 2 = 4, 4.
    assert torch.allclose(ret.flatten(), torch.tensor([3.0, 4.0, 4.0]))
    assert torch.allclose(adv.flatten(), torch.tensor([2.5, 3.0, 2.0]))
    nv = torch.tensor([10.0, 20.0, 99.0]).view(3, 1, 1)  # V'(s_t+1); 99 follows the end, unused
    # n = 1: r_t + 0.5 V'(s_t+1): 1 + 5 = 6, 2 + 10 = 12, 4 (terminal).
    assert torch.allclose(nstep_returns(r, d, nv, 0.5, 1).flatten(), torch.tensor([6.0, 12.0, 4.0]))
    # n = 2: 1 + 0.5 * 2 + 0.25 * 20 = 7, 2 + 0.5 * 4 = 4 (stops at the end), 4.
    assert torch.allclose(nstep_returns(r, d, nv, 0.5, 2).flatten(), torch.tensor([7.0, 4.0, 4.0]))


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_learner_documents_every_hyperparameter(name):
    mod = learner(name)
    assert mod.ALGORITHM and mod.SUMMARY
    for f in dataclasses.fields(mod.Config):
        assert f.metadata.get("help"), f"{name}: Config.{f.name} has no help line"
    out = subprocess.run([sys.executable, "-m", "glo_train.cli", name, "--help"], capture_output=True, text=True, check=True).stdout
    for f in dataclasses.fields(mod.Config):
        flag = "--steps" if f.name == "total_steps" else "--set" if f.name == "sets" else "--" + f.name.replace("_", "-")
        assert flag in out, f"{name} --help lacks {flag}"


def test_the_registry_names_the_papers_baselines():
    assert {"mappo", "ippo", "maa2c", "coma", "vdn", "qmix"} <= set(REGISTRY)


TIMING = {"wall_s", "steps_per_s", "rollout_s", "update_s"}


def assert_same_rows(ref, got, rows, rtol=1e-5):
    """The first `rows` rows of two progress.csv files agree to rtol (timing columns apart)."""
    assert list(got[0]) == list(ref[0])
    for i, (a, b) in enumerate(zip(ref[:rows], got[:rows])):
        for k in a:
            if k in TIMING or a[k] == "":
                assert (a[k] == "") == (b[k] == ""), (i, k)
                continue
            assert np.isclose(float(a[k]), float(b[k]), rtol=rtol, atol=1e-8), (i, k, a[k], b[k])


# The references were written with the PPO settings of their time (the defaults before issue 24).
REFERENCE_PPO = {"num_envs": 4, "ppo_epochs": 5, "num_minibatches": 4}


def test_mappo_reproduces_the_first_update_from_before_the_package_split(tmp_path):
    # data/mappo_reference_progress.csv was written by `glo-train mappo --steps 12800
    # --num-envs 4 --seed 3` at commit 6253aae, when GLo-MAPPO was one train() in mappo.py, on
    # another machine. Its first row (the first rollout and the first update's losses, which
    # depend on every hyperparameter) agrees here to about 1e-6. The later rows cannot be
    # compared across machines: PyTorch picks its CPU kernels by instruction set (AVX2 here,
    # ATEN_CPU_CAPABILITY), which changes the last bits of a loss, and training amplifies that
    # (a 1e-6 difference at update 1 is 2 % in the episode return by update 4, measured on
    # 2026-12-19). The whole curve is pinned by the next test, with portable kernels.
    from glo_train.learners.mappo import Config, train

    train(Config(total_steps=12800, seed=3, progress=False, **REFERENCE_PPO), tmp_path)
    ref = list(csv.DictReader(open(DATA / "mappo_reference_progress.csv")))
    got = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert len(got) == len(ref) == 8
    assert_same_rows(ref, got, rows=1)


# PyTorch's portable CPU kernels (no AVX2/AVX-512 paths), MKL's reproducible mode and one
# thread: the same bits on any x86-64 machine.
PORTABLE = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
TRAIN_12800 = (
    "import sys; from pathlib import Path; from glo_train.learners.mappo import Config, train; "
    f"train(Config(total_steps=12800, seed=3, progress=False, **{REFERENCE_PPO!r}), Path(sys.argv[1]))"
)


def test_mappo_reproduces_its_whole_curve_with_portable_kernels(tmp_path):
    # data/mappo_portable_progress.csv was written on 2026-12-22 by TRAIN_12800 under PORTABLE,
    # i.e. by this test, with issue 24's rollout (the batched Rust step, the critic evaluated on
    # the whole rollout in one call); two runs gave the same file. Against the file of 2026-12-19
    # (code of 94cecdc, the critic called once a step) the first row differs by about 1e-8
    # relative: the last bits of the batched critic's matrix products, which training amplifies.
    import os

    env = dict(os.environ, **PORTABLE)
    r = subprocess.run([sys.executable, "-c", TRAIN_12800, str(tmp_path)], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ref = list(csv.DictReader(open(DATA / "mappo_portable_progress.csv")))
    got = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert len(got) == len(ref) == 8
    assert_same_rows(ref, got, rows=8)


GLO = ROOT / "target" / "release" / "glo"
# 200 m x 200 m, CS in the corner, 20 steps of 0.5 s (as in test_training.py).
TINY = ["area.x_max_m=200", "area.y_max_m=200", "uav.cs=[180.0, 180.0]", "time.steps=20", "time.t_total_s=10.0"]


@pytest.mark.skipif(not GLO.exists(), reason="needs the release build of glo (cargo build --release)")
@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_learner_trains_exports_and_flies_as_it_was_evaluated(name, tmp_path):
    # Train a few updates on a tiny scenario, export, then fly the ONNX file with `glo episode`
    # (Rust runtime, both backends): every held-out seed's figures must equal the card's own
    # evaluation of the PyTorch policy in glo_env, so the exported policy flies as trained.
    from glo_train.cli import export_checkpoint

    mod = learner(name)
    fields = {f.name for f in dataclasses.fields(mod.Config)}
    kw = dict(eds=10, sets=TINY, total_steps=4 * 20 * 3, num_envs=4, layouts=2, eval_every=10**9,
              eval_seeds=[1001, 1002], progress=False, checkpoint_every=10**6, seed=5)
    if "chunk_len" in fields:
        kw["chunk_len"] = 10
    if "batch_size" in fields:
        kw.update(batch_size=4, buffer_size=8)
    cfg = mod.Config(**kw)
    run = tmp_path / "run"
    r = mod.train(cfg, run, learner=name)
    assert r["last"]["env_steps"] == 240
    onnx = tmp_path / f"{name}.onnx"
    out = export_checkpoint(run / "checkpoint.pt", onnx)
    card = json.loads(onnx.with_suffix(".json").read_text())
    assert card["training"]["learner"] == name and card["training"]["algorithm"] == mod.ALGORITHM
    flat = name in ("vdn", "qmix")
    assert card["decoding"] == ("flat_argmax" if flat else "factorised_argmax")
    assert (card["recurrent"] is None) == flat
    for backend in ("ort", "tract"):
        for seed in cfg.eval_seeds:
            got = subprocess.run([str(GLO), "episode", "--policy", str(onnx), "--seed", str(seed), "--json",
                                  "--onnx-backend", backend], capture_output=True, text=True)
            assert got.returncode == 0, got.stderr[-2000:]
            g = json.loads(got.stdout)
            want = card["evaluation"]["per_seed"][str(seed)]
            for k in ("ee_mbit_per_j", "ee_global_mbit_per_j", "reward_sum", "associated_mean", "arrived", "collisions"):
                assert np.isclose(g[k], want[k], rtol=1e-6, atol=1e-9), (name, backend, seed, k, g[k], want[k])
    assert out["eval"] == card["evaluation"]["mean"]
    if name in ("coma", "qmix"):
        # Over DDS: the gateway nodes fly the exported policy (GRU with factorised heads, or a
        # feed-forward flat-Q network) and the mission equals the episode.
        seed = cfg.eval_seeds[0]
        # The evaluation is of the policy itself: the mission's return guard (on by default) off.
        m = subprocess.run([str(GLO), "mission", "--policy", str(onnx), "--seed", str(seed), "--json", "--guard", "off"],
                           capture_output=True, text=True, timeout=300)
        assert m.returncode == 0, m.stderr[-3000:]
        got, want = json.loads(m.stdout), card["evaluation"]["per_seed"][str(seed)]
        for k in ("ee_mbit_per_j", "ee_global_mbit_per_j", "reward_sum", "associated_mean", "arrived"):
            assert np.isclose(got[k], want[k], rtol=1e-6, atol=1e-9), (name, k, got[k], want[k])


def test_bench_times_each_learner_and_the_ceiling(tmp_path):
    """`glo-train bench` on a short scenario: one row per learner plus the ceiling, and each
    learner's total speed is the harmonic combination of its rollout and update speeds
    (1/total = 1/rollout + 1/update: the same env steps over both phases)."""
    from glo_train.cli import main

    sets = ["--set", "time.steps=40", "--set", "time.t_total_s=20.0"]
    assert main(["bench", "--learner", "mappo,qmix", "--eds", "20", *sets, "--updates", "2", "--no-progress", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "bench.json").read_text())
    rows = {r["learner"]: r for r in data["rows"]}
    assert list(rows) == ["ceiling", "mappo", "qmix"] and data["meta"]["eds"] == 20
    assert rows["ceiling"]["total_steps_per_s"] > 0 and rows["ceiling"]["num_envs"] == 128
    for name in ("mappo", "qmix"):
        r = rows[name]
        assert r["updates"] == 2 and r["env_steps"] == 2 * r["num_envs"] * 40
        want = 1.0 / (1.0 / r["rollout_steps_per_s"] + 1.0 / r["update_steps_per_s"])
        assert abs(r["total_steps_per_s"] - want) <= 0.01 * want + 1, (name, r)
    assert (tmp_path / "bench.md").read_text().count("\n| ") == 4  # header row + 3 rows
    with pytest.raises(SystemExit):
        main(["bench", "--learner", "nosuch", "--out", str(tmp_path)])
