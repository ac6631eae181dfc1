"""An exported policy gives PyTorch's outputs in every runtime that flies it: onnxruntime from
Python, and `glo policy run` with the ONNX Runtime (`ort`) and tract backends, at batch sizes 1
and 7, on 1,000 real observations and hidden states; `glo episode --policy X.onnx` refuses a card
that does not fit the scenario or a changed ONNX file, and flies the same mission on both
backends.

Model card version 2 (what `glo_train.export` writes): the GRU MAPPO actor's card is accepted by
`glo policy check`; a flat-head Q network over the 3,060 joint actions and a feed-forward actor
(`policy_nets.py`) run as in PyTorch, and `glo episode` flies, on both backends, exactly the
actions that Python decodes from onnxruntime on the same observations; a card that does not
match its ONNX file (state, heads, head sizes) is refused by name."""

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
from glo_train.export import export_onnx, greedy_actions, load_card, model_card, torch_reference, write_card  # noqa: E402
from glo_train.export import FACTORISED_ARGMAX, FLAT_ARGMAX, policy_card  # noqa: E402

import policy_nets  # noqa: E402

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


# --- model card version 2: the GRU actor's card, a flat Q network, a feed-forward actor ---------


def test_the_gru_actor_is_exported_with_a_version_2_card_that_glo_accepts(glo, policy):
    onnx, _ = policy
    card = load_card(onnx.with_suffix(".json"))
    assert card["format_version"] == 2 and "hidden" not in card
    assert card["heads"] == [{"name": k, "n": n} for k, n in zip(HEADS[:4], [17, 6, 6, 5])]
    assert card["decoding"] == FACTORISED_ARGMAX and card["recurrent"] == {"hidden": 128}
    v = json.loads(run_glo(glo, "policy", "check", onnx).stdout)
    assert v["format_version"] == 2 and v["decoding"] == "factorised_argmax"
    assert v["recurrent"] == {"hidden": 128} and v["heads"] == card["heads"]


@pytest.fixture(scope="session", params=["flat_q", "feedforward"])
def v2_policy(request, tmp_path_factory):
    """A randomly initialised flat Q network or feed-forward actor, exported with its card."""
    kind = request.param
    onnx = tmp_path_factory.mktemp(kind) / f"{kind}.onnx"
    module = policy_nets.export(kind, glo_env.make_scenario(), onnx, seed=3)
    return kind, onnx, module, load_card(onnx.with_suffix(".json"))


def v2_reference(module, obs, agent):
    with torch.no_grad():
        out = module(torch.from_numpy(obs), torch.from_numpy(agent))
    return [out.numpy()] if isinstance(out, torch.Tensor) else [o.numpy() for o in out]


def test_a_version_2_card_declares_heads_decoding_and_no_state(glo, v2_policy):
    kind, onnx, _, card = v2_policy
    assert card["format_version"] == 2 and card["recurrent"] is None
    if kind == "flat_q":
        assert card["heads"] == [{"name": "q", "n": 3060}] and card["decoding"] == FLAT_ARGMAX
    else:
        assert [h["n"] for h in card["heads"]] == [17, 6, 6, 5] and card["decoding"] == FACTORISED_ARGMAX
    assert set(card["onnx"]["inputs"]) == {"obs", "agent"} and "h_next" not in card["onnx"]["outputs"]
    v = json.loads(run_glo(glo, "policy", "check", onnx).stdout)
    assert v["ok"] and v["heads"] == card["heads"] and v["decoding"] == card["decoding"]
    assert v["recurrent"] is None and v["hidden"] is None


@pytest.mark.parametrize("batch", [1, 7])
@pytest.mark.parametrize("backend", ["ort", "tract"])
def test_a_flat_q_or_feed_forward_policy_runs_as_in_pytorch(glo, v2_policy, rows, tmp_path, backend, batch):
    kind, onnx, module, card = v2_policy
    o, _, a = rows
    ref = v2_reference(module, o, a)
    names = [h["name"] for h in card["heads"]]
    sess = ort.InferenceSession(str(onnx), providers=["CPUExecutionProvider"])
    got_py = sess.run(names, {"obs": o, "agent": a})
    inputs = tmp_path / "rows.json"
    inputs.write_text(json.dumps({"obs": o.tolist(), "agent": a.tolist()}))
    out = json.loads(run_glo(glo, "policy", "run", onnx, "--inputs", inputs, "--backend", backend, "--batch", batch).stdout)
    assert out["decoding"] == card["decoding"] and "h_next" not in out
    for name, g, p, r in zip(names, [out[k] for k in names], got_py, ref):
        for who, x in [(f"glo {backend}", g), ("onnxruntime-python", p)]:
            x = np.asarray(x, np.float32)
            assert x.shape == r.shape, (who, name, x.shape, r.shape)
            diff = float(np.abs(x - r).max())
            MEASURED[f"{kind} {who} b={batch} {name}"] = diff
            assert diff <= TOL, f"{kind} {who}: {name} differs from PyTorch by {diff:.3e}"
    want = greedy_actions(ref, card["decoding"], card["actions"]["nvec"])
    np.testing.assert_array_equal(np.asarray(out["greedy"]), want)
    assert len({tuple(x) for x in want}) > 10, "the rows ask for many different actions"


def fly_in_python(onnx, card, scenario):
    """The episode `glo episode` flies (scenario, environment 0, episode 0), stepped in Python:
    each step's observations through onnxruntime, the action decoded in Python. Returns per step
    the positions at its start and the actions [U, 4]."""
    sess = ort.InferenceSession(str(onnx), providers=["CPUExecutionProvider"])
    names = [h["name"] for h in card["heads"]]
    env = glo_env._core.Env(scenario, 0)
    obs, _ = env.reset(0)
    agent = np.arange(scenario.n_agents, dtype=np.int64)
    steps, done = [], False
    while not done:
        out = sess.run(names, {"obs": np.asarray(obs, np.float32), "agent": agent})
        actions = greedy_actions(out, card["decoding"], card["actions"]["nvec"])
        steps.append((np.asarray(env.positions), actions))
        obs, _, _, done, _ = env.step(actions.reshape(-1).astype(np.int64))
    return steps


@pytest.mark.parametrize("backend", ["ort", "tract"])
def test_an_episode_flies_the_actions_python_decodes_from_onnxruntime(glo, v2_policy, tmp_path, backend):
    kind, onnx, _, card = v2_policy
    sc = glo_env.make_scenario()
    trace = tmp_path / "trace.jsonl"
    run_glo(glo, "episode", "--policy", onnx, "--onnx-backend", backend, "--trace", trace, "--json")
    lines = [json.loads(x) for x in trace.read_text().splitlines()]
    header, flown = lines[0], lines[1:]
    assert header["scenario"]["seed"] == sc.seed
    expected = fly_in_python(onnx, card, sc)
    assert len(flown) == len(expected) == 400
    tables = sc.action_tables
    for step, (pos, actions) in zip(flown, expected):
        for u, uav in enumerate(step["uav"]):
            where = f"{kind} {backend} t={step['t']} UAV {u}"
            # Where it is reflects every earlier direction and speed; SF and TP are this step's.
            assert (uav["x"], uav["y"]) == tuple(pos[u]), where
            assert uav["sf"] == tables["sf"][actions[u, 2]], where
            assert uav["tp_dbm"] == tables["tp_dbm"][actions[u, 3]], where
    flat = {tuple(a) for _, acts in expected for a in acts}
    assert len(flat) > 5, f"{kind}: the policy flies {len(flat)} distinct actions; the check would be weak"
    moved = {tuple(p[0]) for p, _ in expected}
    assert len(moved) > 20, f"{kind}: UAV 0 visits {len(moved)} positions"


def mismatched(onnx, card, tmp_path, edit):
    """A copy of `onnx` with `card` edited by `edit` (left self-consistent) beside it."""
    dst = tmp_path / onnx.name
    shutil.copy(onnx, dst)
    card = json.loads(json.dumps(card))
    edit(card)
    write_card(card, dst.with_suffix(".json"))
    return dst


def add_state(card):
    card["recurrent"] = {"hidden": 128}
    card["onnx"]["inputs"]["h"] = ["batch", 128]
    card["onnx"]["outputs"]["h_next"] = ["batch", 128]


def as_factorised(card):
    card["heads"] = [{"name": k, "n": n} for k, n in zip(HEADS[:4], [17, 6, 6, 5])]
    card["decoding"] = FACTORISED_ARGMAX
    card["onnx"]["outputs"] = {h["name"]: ["batch", h["n"]] for h in card["heads"]}


@pytest.mark.parametrize("backend", ["ort", "tract"])
def test_a_card_that_does_not_match_its_onnx_file_is_refused_by_name(glo, v2_policy, tmp_path, backend):
    kind, onnx, _, card = v2_policy
    cases = [(add_state, ['inputs are ["obs", "agent"], expected ["obs", "h", "agent"]'])]
    if kind == "flat_q":
        cases.append((as_factorised, ['outputs are ["q"], expected ["direction", "speed", "sf", "tp"]']))
    for edit, needles in cases:
        path = mismatched(onnx, card, tmp_path, edit)
        for cmd in (["policy", "check", path, "--onnx-backend", backend],
                    ["episode", "--policy", path, "--onnx-backend", backend]):
            r = run_glo(glo, *cmd, check=False)
            assert r.returncode == 1 and r.stdout == "", r.stderr
            for n in [f"backend {backend}", "does not have the card's interface", *needles]:
                assert n in r.stderr, (cmd, r.stderr)
    if kind == "feedforward":
        # A card for four TPs beside a file with five TP logits: the head's size is named.
        sets = ["lora.tp_dbm=[2, 5, 8, 11]"]
        sc = glo_env.make_scenario(sets=sets)
        dst = tmp_path / "tp4.onnx"
        shutil.copy(onnx, dst)
        write_card(policy_card("tp4", dst, sc, heads=list(zip(HEADS[:4], sc.action_nvec)),
                               decoding=FACTORISED_ARGMAX, hidden=None), dst.with_suffix(".json"))
        r = run_glo(glo, "policy", "check", dst, "--set", sets[0], "--onnx-backend", backend, check=False)
        assert r.returncode == 1 and "output tp is" in r.stderr, r.stderr
        assert ("expected Float32 [-1, 4]" if backend == "ort" else "expected f32 [B, 4]") in r.stderr, r.stderr
