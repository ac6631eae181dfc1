"""The batched environment: many episodes of one scenario stepped together."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core
from .scenario import make_scenario


def as_actions(actions: Any, shapes: dict[tuple[int, ...], str], name: str = "actions") -> tuple[np.ndarray, str]:
    """Checks an action array's dtype and shape; returns it as contiguous int64 and its kind."""
    a = np.asarray(actions)
    if a.dtype.kind not in "iu":
        raise ValueError(f"{name}: expected an integer array, got dtype {a.dtype}")
    kind = shapes.get(tuple(a.shape))
    if kind is None:
        want = " or ".join(str(s) for s in shapes)
        raise ValueError(f"{name}: expected shape {want}, got {tuple(a.shape)}")
    return np.ascontiguousarray(a, dtype=np.int64).reshape(-1), kind


class VecEnv:
    """``num_envs`` environments of one scenario (glo-model's BatchEnv).

    ``reset() -> (obs[n, U, obs_dim], state[n, state_dim])``;
    ``step(actions) -> (obs, state, reward[n, U], done[n], info)`` with MultiDiscrete actions
    ``[n, U, 4]`` (direction, speed, SF, TP indices) or flat Discrete ``[n, U]``.
    An environment whose episode ends is reset at once: its row of ``obs`` and ``state`` is
    then the first observation of its next episode, and ``info["final_*"][i]`` hold the ended
    episode's figures (one per entry of ``glo_env.EPISODE_METRICS``; ``info["episodes_done"]``
    counts the episodes each environment has finished). ``info`` carries the step's figures as
    arrays: ``ee_sys``, ``ee_global``, ``team_reward`` [n]; ``rate_bps``, ``ed_power_w``,
    ``ed_tx_power_w``, ``associated``, ``decoded``, ``p_prop_w``, ``collision``, ``d_cs_m``
    [n, U].

    Environment i follows the random streams of environment index i, so ``VecEnv`` env 0 and a
    ``ParallelEnv`` with the same scenario give the same episodes for the same actions.
    ``threads > 1`` steps the environments on that many threads of their own (the same results
    bit for bit; worth it when the learner leaves cores idle).

    Layouts per episode (for training on many ED layouts in one batch): with ``layout_base=B``
    episode k of environment i flies scenario seed ``B + k * num_envs + i``; with
    ``layout_seeds=[s0, s1, ...]`` it flies ``seeds[(k * num_envs + i) % len(seeds)]``. Each such
    episode is exactly episode 0 of ``VecEnv(1, seed=that seed)`` (what ``glo episode --seed S``
    flies), so a batch of any size replays single-layout episodes bit for bit.

    ``step_into(actions, obs, state, reward, done)`` is the allocation-free path: it writes the
    step into preallocated arrays (e.g. numpy views of a rollout buffer's row t + 1) and returns
    the finished episodes' figures only on a step that ended one.
    """

    def __init__(self, num_envs: int, scenario=None, seed: int | None = None, threads: int = 1,
                 layout_base: int | None = None, layout_seeds=None, **overrides: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs: must be at least 1, got {num_envs}")
        self.scenario = make_scenario(scenario, seed=seed, **overrides)
        seeds = None if layout_seeds is None else [int(x) for x in layout_seeds]
        if seeds is not None and not seeds:
            raise ValueError("layout_seeds: give at least one scenario seed")
        sets = overrides.get("sets") or []
        if (layout_base is not None or seeds is not None) and any(k.split("=", 1)[0].strip() == "seed" for k in sets):
            raise ValueError("sets: a seed= override would be replaced by the layout seeds; give layout_base or layout_seeds only")
        self._core = _core.BatchEnv(self.scenario, int(num_envs), int(threads),
                                    None if layout_base is None else int(layout_base), seeds)
        self.num_envs = int(num_envs)
        self.n_agents = self.scenario.n_agents
        self.obs_dim = self.scenario.obs_dim
        self.state_dim = self.scenario.state_dim
        self.action_nvec = np.asarray(self.scenario.action_nvec, dtype=np.int64)
        self.flat_action_len = self.scenario.flat_action_len
        self.episode_length = self.scenario.steps
        self._shapes = {
            (self.num_envs, self.n_agents, 4): "multi",
            (self.num_envs, self.n_agents): "flat",
        }

    def reset(self, episode: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Restarts every environment at its episode ``episode`` (0: the first; with a layout
        schedule, that episode's layout)."""
        return self._core.reset(int(episode))

    def layout_seed(self, env: int, episode: int) -> int | None:
        """The scenario seed of episode ``episode`` of environment ``env`` (None without a
        layout schedule)."""
        return self._core.layout_seed(int(env), int(episode))

    def observe_into(self, obs: np.ndarray, state: np.ndarray) -> None:
        """Writes the current obs [n, U, obs_dim] and state [n, state_dim] into float32 arrays."""
        self._core.observe_into(obs, state)

    def step_into(self, actions: np.ndarray, obs: np.ndarray, state: np.ndarray, reward: np.ndarray, done: np.ndarray):
        """Steps with MultiDiscrete actions [n, U, 4] (int64) and writes the next obs, state,
        reward [n, U] (float32) and done [n] (bool) into the given C-contiguous arrays; returns
        None, or the ``final_*`` figures and ``episodes_done`` [n] when an episode ended."""
        a, kind = as_actions(actions, {(self.num_envs, self.n_agents, 4): "multi"})
        return self._core.step_into(a, obs, state, reward, done)

    def step(self, actions: Any):
        a, kind = as_actions(actions, self._shapes)
        if kind == "multi":
            return self._core.step_multi(a)
        return self._core.step_flat(a)

    def sample_actions(self, rng: np.random.Generator, flat: bool = False) -> np.ndarray:
        """Uniformly random actions of the right shape."""
        if flat:
            return rng.integers(0, self.flat_action_len, size=(self.num_envs, self.n_agents))
        return rng.integers(0, self.action_nvec, size=(self.num_envs, self.n_agents, 4))

    @property
    def positions(self) -> np.ndarray:
        return np.asarray(self._core.positions)

    @property
    def association(self) -> np.ndarray:
        return np.asarray(self._core.association)
