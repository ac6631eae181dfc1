"""The environment as a PettingZoo ParallelEnv, with ``state()`` for centralised critics."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv as _PzParallelEnv

from . import _core
from .scenario import make_scenario


class ParallelEnv(_PzParallelEnv):
    """Agents ``uav_0 .. uav_{U-1}``; actions MultiDiscrete ``[17, 6, 6, 5]`` (direction, speed,
    SF, TP indices), or Discrete(3060) with ``flat_actions=True``. Episodes end by the time limit
    T: every agent is truncated at the last step (never terminated). ``reset(seed=s)`` rebuilds
    the scenario with seed s (it fixes the ED layout and every random stream); ``reset()`` without
    a seed starts the next episode of the same scenario."""

    metadata = {"name": "glo_uav_lora_v0", "render_modes": []}

    def __init__(self, scenario=None, seed: int | None = None, flat_actions: bool = False, render_mode=None, **overrides: Any):
        if render_mode is not None:
            raise ValueError(f"render_mode: this environment does not render (got {render_mode!r})")
        self.render_mode = None
        self._overrides = overrides
        self._base = scenario
        self.flat_actions = flat_actions
        self._build(seed)

    def _build(self, seed: int | None) -> None:
        self.scenario = make_scenario(self._base, seed=seed, **self._overrides)
        self._env = _core.Env(self.scenario, 0)
        n = self.scenario.n_agents
        self.possible_agents = [f"uav_{u}" for u in range(n)]
        self.agents: list[str] = []
        obs_space = spaces.Box(-np.inf, np.inf, shape=(self.scenario.obs_dim,), dtype=np.float32)
        if self.flat_actions:
            act_space = spaces.Discrete(self.scenario.flat_action_len)
        else:
            act_space = spaces.MultiDiscrete(np.asarray(self.scenario.action_nvec, dtype=np.int64))
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(self.scenario.state_dim,), dtype=np.float32)
        self._state = np.zeros(self.scenario.state_dim, dtype=np.float32)

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None and int(seed) != self.scenario.seed:
            self._build(int(seed))
        episode = None if options is None else options.get("episode")
        obs, state = self._env.reset(episode)
        self._state = state
        self.agents = list(self.possible_agents)
        return {a: obs[u] for u, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict):
        if not self.agents:
            raise ValueError("step: the episode is over, call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for {missing}")
        if self.flat_actions:
            flat = np.array([int(np.asarray(actions[a]).item()) for a in self.agents], dtype=np.int64)
            obs, state, reward, done, info = self._env.step(flat, True)
        else:
            rows = []
            for a in self.agents:
                x = np.asarray(actions[a])
                if x.shape != (4,) or x.dtype.kind not in "iu":
                    raise ValueError(f"actions[{a!r}]: expected 4 integer indices, got {x!r}")
                rows.append(x)
            obs, state, reward, done, info = self._env.step(np.concatenate(rows).astype(np.int64), False)
        self._state = state
        agents = self.agents
        per_agent = {
            a: {k: (v[u] if isinstance(v, np.ndarray) else v) for k, v in info.items()} for u, a in enumerate(agents)
        }
        observations = {a: obs[u] for u, a in enumerate(agents)}
        rewards = {a: float(reward[u]) for u, a in enumerate(agents)}
        terminations = {a: False for a in agents}
        truncations = {a: bool(done) for a in agents}
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, per_agent

    def state(self) -> np.ndarray:
        return self._state

    def close(self) -> None:
        pass
