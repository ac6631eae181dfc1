"""glo_env.epymarl: the EPyMARL environment (``--env-config=glo``), driven with the calls of
EPyMARL's episode and parallel runners (src/runners/*.py at cbc38c0) without EPyMARL installed,
and checked against glo_env directly."""

import multiprocessing
import pickle
from functools import partial

import numpy as np
import pytest

import glo_env
from glo_env.epymarl import INFO_KEYS, LAYOUT_SEED_BASE, PARALLEL_RUNNER_ENVS, GloEpymarlEnv, glo_fn, scenario_sets

T = 20
SETS = [f"time.steps={T}"]
# What EPyMARL passes: env_args (glo.yaml, overridden on the command line), then common_reward
# and reward_scalarisation from the run's config; main.py sets env_args.seed to the run's seed.
ENV_ARGS = dict(key="glo", scenario=None, preset="mission", uavs=2, eds=50, sets=SETS, time_limit=None, layout_seed=3,
                layouts=0, layout_stride=None, end_at_t="terminal", seed=11)


def make(**kw):
    args = {**ENV_ARGS, "common_reward": True, "reward_scalarisation": "sum", **kw}
    return glo_fn(**args)


def direct(layout, sets=SETS):
    """glo_env's own view of one layout: a VecEnv (info, final_* figures) and a ParallelEnv with
    flat actions (the terminal observation, which a VecEnv replaces by its auto-reset)."""
    all_sets = scenario_sets(2, 50, "mission", sets)
    return glo_env.VecEnv(1, seed=layout, sets=all_sets), glo_env.ParallelEnv(seed=layout, flat_actions=True, sets=all_sets)


def run_episode(env, rng, common_reward=True):
    """EPyMARL's EpisodeRunner.run: the data it stores each step, the return it sums, the info of
    the episode's last step; returns (batch of stored arrays, return, last info, actions, steps)."""
    env.reset()
    batch = {"state": [], "avail_actions": [], "obs": [], "reward": [], "terminated": []}
    episode_return = 0 if common_reward else np.zeros(env.n_agents)
    terminated, t, actions, env_info = False, 0, [], {}
    while not terminated:
        batch["state"].append(np.array([env.get_state()]))
        batch["avail_actions"].append(np.array([env.get_avail_actions()]))
        batch["obs"].append(np.array([env.get_obs()]))
        a = rng.integers(0, env.get_total_actions(), size=env.n_agents)
        actions.append(a)
        _, reward, terminated, truncated, env_info = env.step(a)
        terminated = terminated or truncated
        episode_return += reward
        batch["terminated"].append(terminated != env_info.get("episode_limit", False))
        batch["reward"].append(np.array([(reward,)] if common_reward else [tuple(reward)], dtype=np.float32))
        t += 1
        assert t <= env.episode_limit, "the episode ran past episode_limit"
    # the runner's last_data: the state after the last step
    batch["state"].append(np.array([env.get_state()]))
    batch["obs"].append(np.array([env.get_obs()]))
    return batch, episode_return, env_info, np.array(actions), t


def test_env_info_sizes_are_glo_envs():
    env = make()
    vec, _ = direct(env.layout(0))
    info = env.get_env_info()
    assert info == {"state_shape": vec.state_dim, "obs_shape": vec.obs_dim, "n_actions": vec.flat_action_len,
                    "n_agents": vec.n_agents, "episode_limit": T}
    # the real global state, not gymma's concatenated observations
    assert info["state_shape"] == 209 and info["state_shape"] != 2 * info["obs_shape"]
    assert info["n_actions"] == 3060 and env.get_obs_size() == vec.obs_dim and env.get_state_size() == vec.state_dim
    assert GloEpymarlEnv(sets=[]).get_env_info()["episode_limit"] == 400


@pytest.mark.parametrize("common_reward", [True, False])
def test_episode_runner_replay_matches_glo_env(rng, common_reward):
    env = make(common_reward=common_reward)
    batch, ret, info, actions, steps = run_episode(env, rng, common_reward)
    layout = env.layout_of_episode
    assert layout == LAYOUT_SEED_BASE * 3 + 0
    vec, pz = direct(layout)
    obs, state = vec.reset()
    pz_obs, _ = pz.reset()
    np.testing.assert_array_equal(batch["obs"][0][0], obs[0])
    np.testing.assert_array_equal(batch["state"][0][0], state[0])
    rewards = []
    for t in range(T):
        obs, state, reward, done, vinfo = vec.step(actions[t][None])
        pz_obs, pz_rew, pz_term, pz_trunc, _ = pz.step({f"uav_{u}": actions[t][u] for u in range(2)})
        rewards.append(reward[0])
        # the wrapper's observation and state after step t are glo_env's (the terminal ones at T)
        np.testing.assert_array_equal(batch["obs"][t + 1][0], np.stack([pz_obs[f"uav_{u}"] for u in range(2)]))
        np.testing.assert_array_equal(batch["state"][t + 1][0], pz.state())
        want = reward[0].sum() if common_reward else reward[0]
        np.testing.assert_allclose(batch["reward"][t][0].reshape(-1), np.atleast_1d(want), rtol=1e-6)
        assert done[0] == (t == T - 1)
    # the episode ends exactly at T, as a termination (EPyMARL stores terminated = 1 there only)
    assert steps == T
    assert batch["terminated"] == [False] * (T - 1) + [True]
    # the info of the last step: every episode figure, glo_env's final_* values, as floats
    assert set(info) == set(INFO_KEYS)
    for name, key, _doc in glo_env.EPISODE_METRICS:
        assert isinstance(info[name], float)
        assert info[name] == pytest.approx(float(vinfo[key][0]), rel=1e-12), name
    assert np.sum(ret) == pytest.approx(info["reward_sum"], rel=1e-5)
    # shapes EPyMARL's EpisodeBatch takes: [1, U, D], [1, S], [1, U, A] of ones
    assert batch["obs"][0].shape == (1, 2, env.obs_dim) and batch["obs"][0].dtype == np.float32
    assert batch["state"][0].shape == (1, env.state_dim) and batch["state"][0].dtype == np.float32
    for avail in batch["avail_actions"]:
        assert avail.shape == (1, 2, 3060) and (avail == 1).all()
    assert batch["reward"][0].shape == ((1, 1) if common_reward else (1, 2))


def test_only_the_last_step_carries_figures(rng):
    env = make()
    env.reset()
    for t in range(T):
        _, _, terminated, truncated, info = env.step(rng.integers(0, 3060, size=2))
        if t < T - 1:
            assert info == {} and not terminated and not truncated
    assert terminated and not truncated and "episode_limit" not in info
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0, 0])


def test_time_limit_end_gives_gymmas_truncation(rng):
    env = make(end_at_t="time_limit")
    batch, _, info, _, steps = run_episode(env, rng)
    assert steps == T and info["episode_limit"] is True
    # EPyMARL: terminated != episode_limit, so the end is stored as not terminated (bootstrapped)
    assert batch["terminated"] == [False] * T


def test_mean_scalarisation(rng):
    a, b = make(), make(reward_scalarisation="mean")
    a.reset(), b.reset()
    act = rng.integers(0, 3060, size=2)
    assert b.step(act)[1] == pytest.approx(a.step(act)[1] / 2)
    with pytest.raises(ValueError, match="reward_scalarisation"):
        make(reward_scalarisation="max")


def test_time_limit_must_equal_t():
    assert make(time_limit=T).episode_limit == T
    with pytest.raises(ValueError, match=r"time_limit=100 but the scenario's episode length T is 20"):
        make(time_limit=100)


def test_bad_env_args_are_refused():
    with pytest.raises(ValueError, match="unknown keys"):
        make(pretrained_wrapper=None)
    with pytest.raises(ValueError, match="end_at_t"):
        make(end_at_t="never")
    with pytest.raises(ValueError, match="list of KEY=VALUE"):
        make(sets="time.steps=20")
    with pytest.raises(ValueError, match="return_to_home"):
        make(sets=SETS + ["mobility.return_to_home=true"])
    with pytest.raises(ValueError):
        env = make()
        env.reset()
        env.step([0, 3060])


def test_layouts_are_glo_trains_not_epymarls_seed():
    """Episode k flies glo-train's k-th layout (update u, environment i: k = u E + i), whatever
    EPyMARL's seed; fixed layouts cycle like glo-train's --layouts."""
    from glo_train.envs import Episodes
    from glo_train.learners import learner

    for layouts in (0, 3):
        cfg = learner("mappo").Config(seed=3, num_envs=4, layouts=layouts, sets=SETS)
        eps = Episodes(cfg)
        ours = [s for u in range(3) for s in eps.layout_seeds(u)]
        for seed in (0, 11, 12345):
            env = make(layouts=layouts, seed=seed)
            assert env.layout_stride == 1  # the episode runner's single environment (main process)
            assert [env.layout(k) for k in range(12)] == ours
        # the same scenario as glo-train's
        assert env.scenario.toml == glo_env.make_scenario(seed=env.layout(0), sets=eps.sets).toml
    env = make(layouts=[5, 9])
    got = []
    for _ in range(3):
        env.reset()
        got.append(env.layout_of_episode)
    assert got == [5, 9, 5]
    env.reset(seed=42)  # an explicit scenario seed flies that layout and leaves the stream alone
    assert env.layout_of_episode == 42 and env.episode == 3


def test_parallel_runner_workers_fly_glo_trains_batches():
    """EPyMARL's parallel runner gives worker i the seed seed + i; with layout_stride = B the B
    workers' j-th episodes fly glo-train's update j of B environments (as a set)."""
    from glo_train.envs import Episodes
    from glo_train.learners import learner

    B = 5
    eps = Episodes(learner("mappo").Config(seed=3, num_envs=B, sets=SETS))
    for seed0 in (0, 8):
        workers = [make(seed=seed0 + i, layout_stride=B) for i in range(B)]
        for j in range(3):
            assert sorted(w.layout(j) for w in workers) == eps.layout_seeds(j)


def _child_stride(conn, env_fn):
    env = env_fn()
    conn.send((env.layout_stride, env.get_env_info()))
    conn.close()


def test_parallel_runner_process_defaults():
    """The parallel runner builds each env in a worker process from a pickled partial
    (CloudpickleWrapper); there the default stride is EPyMARL's batch_size_run, 10."""
    fn = partial(glo_fn, **{**ENV_ARGS, "common_reward": False, "reward_scalarisation": "sum"})
    fn = pickle.loads(pickle.dumps(fn))
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_child_stride, args=(child, fn))
    p.start()
    stride, info = parent.recv()
    p.join(timeout=30)
    assert stride == PARALLEL_RUNNER_ENVS and info["episode_limit"] == T


def test_stats_aggregate_like_epymarl(rng):
    """The runners sum the last step's info over episodes and log KEY_mean = sum / n_episodes:
    with the figures only at the end, that is the mean of the episode figures."""
    env = make()
    finals, cur_stats = [], {}
    for _ in range(3):
        _, _, info, _, _ = run_episode(env, rng)
        finals.append(info)
        cur_stats.update({k: cur_stats.get(k, 0) + info.get(k, 0) for k in set(cur_stats) | set(info)})
        cur_stats["n_episodes"] = 1 + cur_stats.get("n_episodes", 0)
    for k in INFO_KEYS:
        assert cur_stats[k] / cur_stats["n_episodes"] == pytest.approx(np.mean([f[k] for f in finals]))
    assert env.get_stats() == {}
    env.close()
