"""An exported policy gives PyTorch's outputs in every runtime that flies it: onnxruntime from
Python, and `glo policy run` with the ONNX Runtime (`ort`) and tract backends, at batch sizes 1
and 7, on 1,000 real observations and hidden states; `glo episode --policy X.onnx` refuses a card
that does not fit the scenario or a changed ONNX file, and flies the same mission on both
backends."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

import glo_env  # noqa: E402
from glo_train.actor import Actors  # noqa: E402
from glo_train.export import export_onnx, model_card, torch_reference, write_card  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GLO = ROOT / "target" / "release" / "glo"
HEADS = ["direction", "speed", "sf", "tp", "h_next"]
ROWS = 1000
TOL = 1e-5
# Filled by the parity tests, printed at the end of the session (pytest -s shows them).
MEASURED: dict[str, float] = {}


@pytest.fixture(scope="session")
def glo():
    """The release `glo`, rebuilt once per session so it is never stale. The same selection as
    `cargo test --workspace --all-targets --release` (scripts/test.sh), so that cargo's feature
    unification matches and nothing is recompiled after the Rust tests."""
    subprocess.run(["cargo", "build", "--release", "--workspace", "--all-targets", "--quiet"], cwd=ROOT, check=True)
    assert GLO.exists()
    yield GLO
    if MEASURED:
        print("\nmax abs difference to PyTorch:")
        for k, v in sorted(MEASURED.items()):
            print(f"  {k:<34} {v:.3e}")


def run_glo(glo, *args, check=True):
    r = subprocess.run([str(glo), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"glo {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r


@pytest.fixture(scope="session")
def policy(tmp_path_factory):
    """A randomly initialised policy (fixed seed) exported for the paper scenario, and its actors."""
    d = tmp_path_factory.mktemp("policy")
    sc = glo_env.make_scenario()
    torch.manual_seed(0)
    actors = Actors(sc.n_agents, sc.obs_dim, sc.action_nvec)
    onnx = d / "parity.onnx"
    export_onnx(actors, sc.obs_dim, onnx)
    write_card(model_card("parity", onnx, sc, actors, {"note": "random weights, torch seed 0"}), d / "parity.json")
    return onnx, actors


@pytest.fixture(scope="session")
def rows(policy):
    """1,000 rows (obs, h, agent) from rollouts of 8 environments with random actions, the hidden
    states those of the PyTorch actors along the way (zeroed when an episode ends), UAVs mixed."""
    _, actors = policy
    env = glo_env.VecEnv(8, seed=11, time__steps=40)
    rng = np.random.default_rng(5)
    obs, _ = env.reset()
    n, u, hidden = obs.shape[0], obs.shape[1], actors.hidden
    h = np.zeros((n, u, hidden), np.float32)
    rec_obs, rec_h, rec_agent = [], [], []
    with torch.no_grad():
        while sum(len(x) for x in rec_agent) < ROWS + 24:
            rec_obs.append(obs.reshape(n * u, -1).copy())
            rec_h.append(h.reshape(n * u, hidden).copy())
            rec_agent.append(np.tile(np.arange(u), n))
            _, h_next = actors(torch.from_numpy(obs)[None], torch.from_numpy(h))
            h = h_next.numpy().astype(np.float32)
            obs, _, _, done, _ = env.step(env.sample_actions(rng))
            h[done] = 0.0
    o = np.concatenate(rec_obs).astype(np.float32)
    hh = np.concatenate(rec_h).astype(np.float32)
    a = np.concatenate(rec_agent).astype(np.int64)
    perm = rng.permutation(len(a))[:ROWS]
    o, hh, a = o[perm], hh[perm], a[perm]
    assert o.shape == (ROWS, 102) and (np.abs(hh).max() > 0.1), "hidden states come from real rollouts"
    assert 0 < (a == 0).sum() < ROWS, "rows mix the UAVs"
    return o, hh, a


@pytest.fixture(scope="session")
def reference(policy, rows):
    _, actors = policy
    return torch_reference(actors, *rows)


@pytest.fixture(scope="session")
def inputs_file(rows, tmp_path_factory):
    o, hh, a = rows
    p = tmp_path_factory.mktemp("inputs") / "rows.json"
    p.write_text(json.dumps({"obs": o.tolist(), "h": hh.tolist(), "agent": a.tolist()}))
    return p


def greedy(outs):
    return np.stack([np.argmax(x, axis=1) for x in outs[:4]], axis=1)


def compare(name, got, reference):
    for head, g, r in zip(HEADS, got, reference):
        g = np.asarray(g, np.float32)
        assert g.shape == r.shape, (name, head, g.shape, r.shape)
        diff = float(np.abs(g - r).max())
        MEASURED[f"{name} {head}"] = diff
        assert diff <= TOL, f"{name}: {head} differs from PyTorch by {diff:.3e}"
    # numpy's argmax also takes the lowest index among ties, as the Rust decoding does.
    np.testing.assert_array_equal(greedy(got), greedy(reference), err_msg=f"{name}: greedy actions")


@pytest.mark.parametrize("batch", [1, 7])
def test_onnxruntime_from_python_matches_pytorch(policy, rows, reference, batch):
    onnx, _ = policy
    sess = ort.InferenceSession(str(onnx), providers=["CPUExecutionProvider"])
    o, hh, a = rows
    parts = [
        sess.run(HEADS, {"obs": o[i : i + batch], "h": hh[i : i + batch], "agent": a[i : i + batch]})
        for i in range(0, ROWS, batch)
    ]
    got = [np.concatenate([p[k] for p in parts]) for k in range(len(HEADS))]
    compare(f"onnxruntime-python b={batch}", got, reference)


@pytest.mark.parametrize("batch", [1, 7])
@pytest.mark.parametrize("backend", ["ort", "tract"])
def test_glo_policy_run_matches_pytorch(glo, policy, inputs_file, reference, backend, batch):
    onnx, _ = policy
    r = run_glo(glo, "policy", "run", onnx, "--inputs", inputs_file, "--backend", backend, "--batch", batch)
    out = json.loads(r.stdout)
    assert out["backend"] == backend and out["policy"] == "parity"
    got = [out[k] for k in HEADS]
    compare(f"glo {backend} b={batch}", got, reference)
    np.testing.assert_array_equal(np.asarray(out["greedy"]), greedy(reference))


def copy_policy(policy, dst: Path, name="p"):
    onnx, _ = policy
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(onnx, dst / f"{name}.onnx")
    card = json.loads(onnx.with_suffix(".json").read_text())
    return dst / f"{name}.onnx", card


def set_key(card, dotted, value):
    *path, last = dotted.split(".")
    d = card
    for k in path:
        d = d[k]
    d[last] = value


@pytest.mark.parametrize(
    "key, value",
    [
        ("observation.dim", 103),
        ("observation.version", 0),
        ("n_agents", 3),
        ("actions.tp_dbm", [2.0, 5.0, 8.0, 11.0, 14.5]),
        ("actions.direction_deg", [-60.0 + 7.5 * i + (1e-6 if i == 3 else 0.0) for i in range(17)]),
        ("actions.sf", [7, 8, 9, 10, 11, 13]),
    ],
)
def test_a_card_that_does_not_fit_the_scenario_is_refused(glo, policy, tmp_path, key, value):
    onnx, card = copy_policy(policy, tmp_path)
    set_key(card, key, value)
    if key == "observation.dim":
        card["onnx"]["inputs"]["obs"][1] = value  # keep the card self-consistent
    onnx.with_suffix(".json").write_text(json.dumps(card))
    r = run_glo(glo, "episode", "--policy", onnx, "--json", check=False)
    assert r.returncode != 0 and r.stdout == ""
    assert key in r.stderr and "does not fit the scenario" in r.stderr, r.stderr


def test_a_scenario_with_other_uavs_is_refused_with_both_fields_named(glo, policy):
    onnx, _ = policy
    r = run_glo(glo, "episode", "--policy", onnx, "--uavs", "3", check=False)
    assert r.returncode != 0
    assert "n_agents: card 2, scenario U = 3" in r.stderr, r.stderr
    assert "observation.dim: card 102, scenario 105" in r.stderr, r.stderr


def test_a_changed_onnx_file_is_refused(glo, policy, tmp_path):
    onnx, card = copy_policy(policy, tmp_path)
    onnx.with_suffix(".json").write_text(json.dumps(card))
    data = bytearray(onnx.read_bytes())
    data[len(data) // 2] ^= 0x01
    onnx.write_bytes(bytes(data))
    for cmd in (["episode", "--policy", onnx], ["policy", "check", onnx]):
        r = run_glo(glo, *cmd, check=False)
        assert r.returncode != 0 and "sha256" in r.stderr, r.stderr


def test_policy_check_reports_other_scenario_keys_without_refusing(glo, policy):
    onnx, _ = policy
    v = json.loads(run_glo(glo, "policy", "check", onnx).stdout)
    assert v["ok"] and v["policy"] == "parity" and v["scenario_differences"] == []
    v = json.loads(run_glo(glo, "policy", "check", onnx, "--seed", "41", "--eds", "60").stdout)
    assert v["scenario_differences"] == ["ed.count", "seed"]


def test_an_episode_flies_the_same_on_both_backends(glo, policy):
    onnx, _ = policy
    runs = {}
    for backend in ["ort", "tract"]:
        r = run_glo(glo, "episode", "--policy", onnx, "--onnx-backend", backend, "--json")
        runs[backend] = json.loads(r.stdout)
        log = re.sub(r"\x1b\[[0-9;]*m", "", r.stderr)
        assert f"policy loaded policy=parity backend={backend}" in log, log
    assert runs["ort"]["policy"] == "parity"
    assert runs["ort"]["steps"] == 400
    assert runs["ort"] == runs["tract"]
