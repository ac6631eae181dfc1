"""VecEnv, ParallelEnv and the Gymnasium registration over the Rust model."""

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import glo_env

SHORT = dict(time__steps=20)


def test_parallel_api_test_passes():
    parallel_api_test(glo_env.ParallelEnv(), num_cycles=1000)


def test_parallel_api_test_passes_with_flat_actions():
    parallel_api_test(glo_env.ParallelEnv(flat_actions=True, **SHORT), num_cycles=100)


def test_vec_env_attributes_and_shapes(rng):
    e = glo_env.VecEnv(3, uavs=3, eds=40)
    assert e.n_agents == 3
    assert list(e.action_nvec) == [17, 6, 6, 5]
    # eq. 25 layout: 5 + 4 * 16 + 3 * (U - 1) + clock, then v2: slack + CS vector + 5 x 5 ED map
    assert e.obs_dim == 5 + 64 + 6 + 1 + 1 + 3 + 25
    # state: 2U + 2V + U + UV + 3
    assert e.state_dim == 6 + 80 + 3 + 120 + 3
    obs, state = e.reset()
    assert obs.shape == (3, 3, e.obs_dim) and obs.dtype == np.float32
    assert state.shape == (3, e.state_dim)
    obs, state, reward, done, info = e.step(e.sample_actions(rng))
    assert reward.shape == (3, 3) and done.shape == (3,)
    for k in ["rate_bps", "ed_power_w", "associated", "decoded", "p_prop_w", "collision", "d_cs_m"]:
        assert info[k].shape == (3, 3), k
    for k in ["ee_sys", "ee_global", "team_reward"]:
        assert info[k].shape == (3,), k
    np.testing.assert_allclose(info["team_reward"], reward.sum(axis=1), rtol=1e-5)
    # quota 16 (Algorithm 1)
    assert (info["associated"] <= 16).all()


def test_auto_reset_keeps_the_final_figures(rng):
    e = glo_env.VecEnv(2, **SHORT)
    obs0, _ = e.reset()
    ee = []
    for t in range(20):
        obs, state, reward, done, info = e.step(e.sample_actions(rng))
        ee.append(info["ee_sys"])
        assert done.all() == (t == 19)
    # The ended episode's headline EE is the mean of its per-step eq. 22 terms.
    np.testing.assert_allclose(info["final_ee_mbit_per_j"], np.mean(ee, axis=0) / 1e6, rtol=1e-12)
    assert (info["episodes_done"] == 1).all()
    # After the reset the UAVs are back at their start positions: same as the first observation.
    np.testing.assert_array_equal(obs[:, :, :2], obs0[:, :, :2])


def test_flat_and_multidiscrete_actions_agree(rng):
    a = glo_env.VecEnv(2, **SHORT)
    b = glo_env.VecEnv(2, **SHORT)
    a.reset(), b.reset()
    nvec = a.action_nvec
    for _ in range(25):
        m = a.sample_actions(rng)
        flat = ((m[..., 0] * nvec[1] + m[..., 1]) * nvec[2] + m[..., 2]) * nvec[3] + m[..., 3]
        ra, rb = a.step(m), b.step(flat)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)


def _pz_actions(m):
    return {f"uav_{u}": m[u] for u in range(len(m))}


def test_vec_env_and_parallel_env_give_the_same_episodes(rng):
    v = glo_env.VecEnv(1, seed=41, **SHORT)
    p = glo_env.ParallelEnv(seed=41, **SHORT)
    vo, vs = v.reset()
    po, _ = p.reset()
    for episode in range(2):
        for t in range(20):
            np.testing.assert_array_equal(vo[0], np.stack([po[f"uav_{u}"] for u in range(2)]))
            np.testing.assert_array_equal(vs[0], p.state())
            m = v.sample_actions(rng)
            vo, vs, vr, vd, _ = v.step(m)
            po, pr, pterm, ptrunc, _ = p.step(_pz_actions(m[0]))
            np.testing.assert_array_equal(vr[0], [pr["uav_0"], pr["uav_1"]])
            assert bool(vd[0]) == all(ptrunc.values()) == (t == 19)
            assert not any(pterm.values())
        assert p.agents == []
        po, _ = p.reset()  # the next episode: VecEnv auto-reset to it already


def test_batch_and_single_env_report_every_episode_metric_alike(rng):
    """Both bindings build their `final_*` entries from glo-model's one list, EPISODE_METRICS:
    same keys, same values for the same actions, and the same episode count."""
    keys = [key for _name, key, _doc in glo_env.EPISODE_METRICS]
    assert [name for name, *_ in glo_env.EPISODE_METRICS][:2] == ["ee_mbit_per_j", "ee_global_mbit_per_j"]
    assert "final_ed_tx_power_w" in keys and len(set(keys)) == len(keys)
    v = glo_env.VecEnv(1, seed=41, **SHORT)
    single = glo_env._core.Env(v.scenario, 0)
    v.reset(), single.reset()
    for episode in range(2):
        for t in range(20):
            m = v.sample_actions(rng)
            _, _, _, vd, vinfo = v.step(m)
            _, _, _, sd, sinfo = single.step(np.ascontiguousarray(m[0].reshape(-1), dtype=np.int64))
            assert bool(vd[0]) == sd == (t == 19)
        assert set(keys) | {glo_env.EPISODES_DONE} <= set(sinfo)
        for k in keys:
            assert sinfo[k] == vinfo[k][0], k
        assert sinfo[glo_env.EPISODES_DONE] == vinfo[glo_env.EPISODES_DONE][0] == episode + 1
        single.reset()


def test_gym_registration_in_epymarl_form(rng):
    env = gym.make("glo_env:glo/UavLora-v0", time__steps=5)
    u = env.unwrapped.n_agents
    assert u == 2
    assert isinstance(env.observation_space, gym.spaces.Tuple)
    assert all(isinstance(s, gym.spaces.Discrete) and s.n == 3060 for s in env.action_space)
    obs, info = env.reset(seed=7)
    assert len(obs) == u and obs[0].shape == env.observation_space[0].shape
    assert env.unwrapped.state().shape == (glo_env.make_scenario().state_dim,)
    for t in range(5):
        obs, reward, terminated, truncated, info = env.step([int(x) for x in rng.integers(0, 3060, u)])
        assert len(reward) == u
        assert terminated is False
        assert truncated == info["episode_limit"] == (t == 4)


def test_gym_and_parallel_env_agree(rng):
    g = gym.make("glo/UavLora-v0", time__steps=10).unwrapped
    p = glo_env.ParallelEnv(flat_actions=True, time__steps=10)
    go, _ = g.reset()
    po, _ = p.reset()
    for _ in range(10):
        np.testing.assert_array_equal(np.stack(go), np.stack(list(po.values())))
        a = rng.integers(0, 3060, 2)
        go, gr, *_ = g.step(a)
        po, pr, *_ = p.step({"uav_0": a[0], "uav_1": a[1]})
        assert gr == [pr["uav_0"], pr["uav_1"]]


def test_same_seed_same_episode_other_seed_other_layout(rng):
    acts = [glo_env.VecEnv(1).sample_actions(rng) for _ in range(20)]
    runs = []
    for seed in (7, 7, 233):
        e = glo_env.VecEnv(1, seed=seed, **SHORT)
        e.reset()
        runs.append(np.stack([e.step(a)[2] for a in acts]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    assert glo_env.make_scenario(seed=7).ed_positions != glo_env.make_scenario(seed=233).ed_positions


def test_vec_env_on_two_threads_equals_one():
    """VecEnv(threads=2) steps its environments on two threads: the same arrays bit for bit,
    across episode ends; threads=0 is refused."""
    one = glo_env.VecEnv(3, uavs=2, eds=40, time__steps=9, time__t_total_s=4.5)
    two = glo_env.VecEnv(3, uavs=2, eds=40, time__steps=9, time__t_total_s=4.5, threads=2)
    assert two._core.threads == 2
    rng = np.random.default_rng(5)
    for _ in range(25):
        act = one.sample_actions(rng)
        a, b = one.step(act), two.step(act)
        for x, y in zip(a[:4], b[:4]):
            assert np.array_equal(x, y)
        assert np.array_equal(a[4]["ee_sys"], b[4]["ee_sys"])
    with pytest.raises(ValueError, match="threads"):
        glo_env.VecEnv(1, uavs=2, eds=40, threads=0)


LAYOUT_SETS = ["time.steps=12", "time.t_total_s=6.0", "ed.count=20"]


@pytest.mark.parametrize("schedule", [{"layout_base": 5000}, {"layout_seeds": [11, 12, 13]}])
def test_layout_batch_flies_exactly_the_single_layout_episodes(rng, schedule):
    """One VecEnv with a layout schedule, stepped through three rounds of episodes (auto-reset at
    T), equals one VecEnv(1, seed=S) per episode (what glo-train flew before, one per environment
    and layout): the same obs, state, reward, done and final figures, bit for bit."""
    n = 4
    batch = glo_env.VecEnv(n, sets=LAYOUT_SETS, **schedule)
    T = batch.episode_length
    obs, state = batch.reset()
    reward, done = np.zeros((n, 2), np.float32), np.zeros(n, bool)
    want_seeds = [5000 + k * n + i for k in range(3) for i in range(n)] if "layout_base" in schedule else [
        schedule["layout_seeds"][(k * n + i) % 3] for k in range(3) for i in range(n)]
    assert [batch.layout_seed(i, k) for k in range(3) for i in range(n)] == want_seeds
    for k in range(3):
        singles = [glo_env.VecEnv(1, seed=batch.layout_seed(i, k), sets=LAYOUT_SETS) for i in range(n)]
        ref = [s.reset() for s in singles]
        np.testing.assert_array_equal(obs, np.concatenate([r[0] for r in ref]))
        np.testing.assert_array_equal(state, np.concatenate([r[1] for r in ref]))
        for t in range(T):
            a = batch.sample_actions(rng)
            outs = [s.step(a[i : i + 1]) for i, s in enumerate(singles)]
            finals = batch.step_into(a, obs, state, reward, done)
            np.testing.assert_array_equal(reward, np.concatenate([o[2] for o in outs]))
            np.testing.assert_array_equal(done, np.concatenate([o[3] for o in outs]))
            if t < T - 1:
                assert finals is None
                np.testing.assert_array_equal(obs, np.concatenate([o[0] for o in outs]))
                np.testing.assert_array_equal(state, np.concatenate([o[1] for o in outs]))
            else:
                assert done.all()
                for _name, key, _doc in glo_env.EPISODE_METRICS:
                    np.testing.assert_array_equal(finals[key], np.concatenate([o[4][key] for o in outs]), err_msg=key)
                assert list(finals["episodes_done"]) == [k + 1] * n
    # reset(episode) starts every environment at that round's layouts
    obs2, _ = batch.reset(2)
    np.testing.assert_array_equal(obs2, np.concatenate([glo_env.VecEnv(1, seed=batch.layout_seed(i, 2), sets=LAYOUT_SETS).reset()[0] for i in range(n)]))


def test_layout_batch_refuses_bad_outputs_and_schedules():
    batch = glo_env.VecEnv(2, sets=LAYOUT_SETS, layout_base=1)
    a = np.zeros((2, 2, 4), np.int64)
    with pytest.raises(ValueError, match="obs has"):
        batch.step_into(a, np.zeros((1, 2, batch.obs_dim), np.float32), np.zeros((2, batch.state_dim), np.float32),
                        np.zeros((2, 2), np.float32), np.zeros(2, bool))
    with pytest.raises(TypeError):  # float64 where float32 is written
        batch.step_into(a, np.zeros((2, 2, batch.obs_dim)), np.zeros((2, batch.state_dim), np.float32),
                        np.zeros((2, 2), np.float32), np.zeros(2, bool))
    with pytest.raises(ValueError, match="at least one"):
        glo_env.VecEnv(2, sets=LAYOUT_SETS, layout_seeds=[])
    with pytest.raises(ValueError, match="not both"):
        glo_env.VecEnv(2, sets=LAYOUT_SETS, layout_seeds=[1], layout_base=3)
    with pytest.raises(ValueError, match="seed="):
        glo_env.VecEnv(2, sets=[*LAYOUT_SETS, "seed=4"], layout_base=3)
