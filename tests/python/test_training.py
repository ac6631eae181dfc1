"""Short GLo-MAPPO runs on a tiny scenario show a learning signal, and export a policy.

Under the `paper` preset (eq. 28's weights) the return rises and the critic loss falls; under the
`mission` preset the UAVs learn to reach the CS, which eq. 28 does not teach.

Not a timed test: it asserts what the learner does with a fixed seed (single-threaded torch,
seeded numpy and environment streams, so the run is reproducible)."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from glo_train.cli import main as glo_train  # noqa: E402
from glo_train.export import load_card, sha256  # noqa: E402
from glo_train.mappo import Config, load_policy, train  # noqa: E402

# 200 m x 200 m, CS in the corner, 20 steps of 0.5 s: the UAVs can reach the CS within the episode.
TINY = [
    "area.x_max_m=200",
    "area.y_max_m=200",
    "uav.cs=[180.0, 180.0]",
    "time.steps=20",
    "time.t_total_s=10.0",
]


def tiny_config(**kw):
    base = dict(eds=10, sets=TINY, preset="paper", total_steps=8000, num_envs=16, layouts=2, rollout=20, eval_every=10**9,
                eval_seeds=[1001, 1002], progress=False, checkpoint_every=10**6)
    base.update(kw)
    return Config(**base)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mappo")
    result = train(tiny_config(), out)
    rows = [json.loads(line) for line in open(out / "progress.jsonl")]
    return out, rows, result


def test_the_return_rises_and_the_critic_loss_falls(run):
    _, rows, _ = run
    assert len(rows) == 8000 // (16 * 20)
    first, last = rows[:5], rows[-5:]
    ret0 = np.mean([r["episode_return"] for r in first])
    ret1 = np.mean([r["episode_return"] for r in last])
    assert ret1 > ret0 + 0.5 * abs(ret0), (ret0, ret1)
    v0 = np.mean([r["value_loss"] for r in first])
    v1 = np.mean([r["value_loss"] for r in last])
    assert v1 < 0.5 * v0, (v0, v1)
    # Episodes of the fixed length T = 20 end together: every update after the first few sees them.
    assert all(r["episodes"] > 0 for r in rows[1:])


def test_progress_logs_and_the_final_evaluation(run):
    out, rows, result = run
    assert (out / "checkpoint.pt").exists()
    header = open(out / "progress.csv").readline().strip().split(",")
    for k in ["env_steps", "wall_s", "episode_return", "ee_mbit_per_j", "ed_tx_power_w", "associated_mean",
              "collisions", "arrived", "policy_loss", "value_loss", "entropy", "eval_ee_mbit_per_j"]:
        assert k in header, k
    assert result["evaluations"] and result["evaluations"][-1]["env_steps"] == rows[-1]["env_steps"]


def test_resume_continues_from_the_checkpoint(run, tmp_path):
    out, rows, _ = run
    cfg = tiny_config(total_steps=8000 + 2 * 16 * 20)
    import shutil

    shutil.copytree(out, tmp_path / "run", dirs_exist_ok=True)
    train(cfg, tmp_path / "run", resume=str(tmp_path / "run" / "checkpoint.pt"))
    more = [json.loads(line) for line in open(tmp_path / "run" / "progress.jsonl")]
    assert [r["update"] for r in more[len(rows):]] == [len(rows) + 1, len(rows) + 2]
    assert more[-1]["env_steps"] == 8000 + 2 * 16 * 20


def test_export_writes_onnx_and_a_model_card(run, tmp_path):
    out, _, _ = run
    onnx_path = tmp_path / "tiny.onnx"
    assert glo_train(["export", str(out / "checkpoint.pt"), "--out", str(onnx_path)]) == 0
    card = load_card(tmp_path / "tiny.json")
    assert card["onnx"]["sha256"] == sha256(onnx_path)
    assert card["n_agents"] == 2 and card["recurrent"] == {"hidden": 128}  # card version 2
    assert card["actions"]["nvec"] == [17, 6, 6, 5]
    assert card["actions"]["sf"] == [7, 8, 9, 10, 11, 12]
    # the paper preset's observation: eq. 25 plus the mission clock, layout version 1
    assert card["observation"]["dim"] == 5 + 4 * 16 + 3 + 1 and card["observation"]["version"] == 1
    assert card["training"]["preset"] == "paper"
    assert card["scenario"]["area"]["x_max_m"] == 200.0 and card["scenario"]["ed"]["count"] == 10
    assert card["training"]["seed"] == 7 and card["training"]["env_steps"] == 8000
    assert set(card["evaluation"]["per_seed"]) == {"1001", "1002"}
    # Not the exporter's own one-step check on random inputs (it refuses above 1e-5): the file
    # flies whole episodes on a layout it never saw as the PyTorch actors do.
    check_onnx_flies_like_the_actors(onnx_path, load_policy(out / "checkpoint.pt")[0], card)


# Logits of order 0.01-10 in float32: a faithful export differs by rounding (~1e-6 after 20 GRU
# steps); a wrong gate, weight or agent routing differs by orders of magnitude more.
LOGIT_RTOL, LOGIT_ATOL = 1e-4, 1e-4


def check_onnx_flies_like_the_actors(onnx_path, actors, card, seed=4242, num_envs=3):
    """Flies `num_envs` whole episodes of scenario seed `seed` (not a training or evaluation
    layout) with the PyTorch actors' greedy actions, feeding the same observations to the ONNX
    file through onnxruntime with its own recurrent state: every step's logits agree within
    LOGIT_RTOL/ATOL and the greedy actions are the same (up to near-ties). The same file asked
    with the UAVs swapped must disagree, so the comparison can tell actors apart."""
    ort = pytest.importorskip("onnxruntime")
    import glo_env

    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    sets = ["uav.count=2", "ed.count=10", *glo_env.preset_overrides("paper"), *TINY]
    envs = glo_env.VecEnv(num_envs, seed=seed, sets=sets)
    assert envs.obs_dim == card["observation"]["dim"]
    E, U, D, H = num_envs, envs.n_agents, envs.obs_dim, actors.hidden
    agent = np.tile(np.arange(U, dtype=np.int64), E)
    obs, _ = envs.reset()
    h_torch = torch.zeros(E, U, H)
    h_onnx = np.zeros((E * U, H), dtype=np.float32)
    swapped_differs = False
    for t in range(envs.episode_length):
        with torch.no_grad():
            logits, h_torch = actors(torch.from_numpy(obs).unsqueeze(0), h_torch)
        ref = [l.squeeze(0).reshape(E * U, -1).numpy() for l in logits]
        flat_obs, h_in = obs.reshape(E * U, D), h_onnx
        *got, h_onnx = sess.run(None, {"obs": flat_obs, "h": h_in, "agent": agent})
        for k, (r, g) in enumerate(zip(ref, got)):
            np.testing.assert_allclose(g, r, rtol=LOGIT_RTOL, atol=LOGIT_ATOL, err_msg=f"step {t}, head {k}")
            top2 = np.sort(r, axis=1)[:, -2:]
            clear = top2[:, 1] - top2[:, 0] > 2 * (LOGIT_ATOL + LOGIT_RTOL * np.abs(top2[:, 1]))
            assert (g.argmax(1) == r.argmax(1))[clear].all(), (t, k)
        other = sess.run(None, {"obs": flat_obs, "h": h_in, "agent": agent[::-1].copy()})[:-1]
        swapped_differs |= any(not np.allclose(o, r, rtol=LOGIT_RTOL, atol=LOGIT_ATOL) for o, r in zip(other, ref))
        a = torch.stack([l.squeeze(0).argmax(-1) for l in logits], -1).numpy()
        obs, _, _, done, _ = envs.step(a)
    assert done.all(), "an episode did not end at T"
    assert swapped_differs, "the file answers the same whichever UAV asks: the check could not tell"


def test_the_mission_preset_teaches_the_uavs_to_reach_the_cs(tmp_path):
    """Measured: 0 UAVs at the CS at T over the first 5 updates, 0.64 over the last 5 (of 2), while
    the paper preset's run above stays at 0 (measured, not asserted)."""
    train(tiny_config(preset="mission"), tmp_path)
    rows = [json.loads(line) for line in open(tmp_path / "progress.jsonl")]
    first = np.mean([r["arrived"] for r in rows[:5]])
    last = np.mean([r["arrived"] for r in rows[-5:]])
    assert first == 0.0 and last > 0.3, (first, last)
