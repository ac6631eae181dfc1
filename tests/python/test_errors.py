"""Bad input becomes a ValueError naming what is wrong, never a panic or a silent clamp."""

import numpy as np
import pytest

import glo_env


@pytest.fixture
def env():
    e = glo_env.VecEnv(2)
    e.reset()
    return e


def test_wrong_action_shape(env):
    with pytest.raises(ValueError, match=r"actions: expected shape"):
        env.step(np.zeros((3, 2, 4), dtype=np.int64))


def test_float_actions_are_refused_not_truncated(env):
    with pytest.raises(ValueError, match=r"actions: expected an integer array"):
        env.step(np.full((2, 2, 4), 1.5))


@pytest.mark.parametrize("component,col,bad", [("direction", 0, 17), ("speed", 1, 6), ("sf", 2, 6), ("tp", 3, 5)])
def test_out_of_range_action_names_the_component(env, component, col, bad):
    a = np.zeros((2, 2, 4), dtype=np.int64)
    a[1, 1, col] = bad
    with pytest.raises(ValueError, match=rf"UAV 1: {component} index {bad} is out of range"):
        env.step(a)


def test_negative_and_too_large_flat_actions(env):
    with pytest.raises(ValueError, match=r"flat action of UAV 0: index 3060 is out of range 0..3060"):
        env.step(np.array([[3060, 0], [0, 0]]))
    with pytest.raises(ValueError, match=r"action of UAV 1: flat index -1 is negative"):
        env.step(np.array([[0, -1], [0, 0]]))
    a = np.zeros((2, 2, 4), dtype=np.int64)
    a[0, 0, 1] = -2
    with pytest.raises(ValueError, match=r"action of UAV 0: speed index -2 is negative"):
        env.step(a)


def test_refused_step_leaves_the_batch_untouched(env):
    before = env._core.observe()
    a = np.zeros((2, 2, 4), dtype=np.int64)
    a[1, 0, 0] = 99
    with pytest.raises(ValueError):
        env.step(a)
    after = env._core.observe()
    np.testing.assert_array_equal(before[0], after[0])
    assert env._core.t == [0, 0]


def test_bad_config_keys_and_values():
    with pytest.raises(ValueError, match=r"unknown scenario key `uav.fooo`"):
        glo_env.VecEnv(1, uav__fooo=3)
    with pytest.raises(ValueError, match=r"uav.count"):
        glo_env.VecEnv(1, uavs=0)
    with pytest.raises(ValueError, match=r"num_envs"):
        glo_env.VecEnv(0)
    with pytest.raises(ValueError, match=r"scenario file"):
        glo_env.VecEnv(1, scenario="/nonexistent/scenario.toml")


def test_parallel_env_errors():
    p = glo_env.ParallelEnv(time__steps=2)
    p.reset()
    with pytest.raises(ValueError, match=r"no action for \['uav_1'\]"):
        p.step({"uav_0": np.zeros(4, dtype=np.int64)})
    with pytest.raises(ValueError, match=r"actions\['uav_0'\]: expected 4 integer indices"):
        p.step({"uav_0": np.zeros(3, dtype=np.int64), "uav_1": np.zeros(4, dtype=np.int64)})
    z = {a: np.zeros(4, dtype=np.int64) for a in p.agents}
    p.step(z)
    p.step(z)
    with pytest.raises(ValueError, match=r"episode is over"):
        p.step(z)


def test_model_primitive_errors():
    m = glo_env.model
    with pytest.raises(ValueError, match=r"uav_xy: expected shape"):
        m.path_loss_db(np.zeros((2, 3)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"gain of UAV 0 to ED 1 is not a finite positive number"):
        m.associate(np.array([[1e-9, np.nan]]), [[0.0, 0.0]], [[0.0, 0.0], [1.0, 1.0]])
    g = m.gain_matrix([[0.0, 0.0]], [[10.0, 0.0]])
    with pytest.raises(ValueError, match=r"sf\[0\] = 6 is not one of"):
        m.link_metrics(g, [0], [6], [2.0])
    with pytest.raises(ValueError, match=r"tp_dbm\[0\] = 3 is not one of"):
        m.link_metrics(g, [0], [7], [3.0])
    with pytest.raises(ValueError, match=r"assoc\[0\] = 1: must be -1 or a UAV index"):
        m.link_metrics(g, [1], [7], [2.0])
    with pytest.raises(ValueError, match=r"assoc: expected 1 entries"):
        m.link_metrics(g, [0, 0], [7], [2.0])
