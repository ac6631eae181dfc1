"""A Gymnasium registration in the form EPyMARL's ``gymma`` wrapper takes.

    python src/main.py --config=mappo --env-config=gymma with \
        env_args.key="glo_env:glo/UavLora-v0" env_args.time_limit=400

(``glo_env:`` makes Gymnasium import this package, which registers the id.) Observations are a
tuple of per-agent boxes, actions a tuple of per-agent Discrete flat indices (3060), rewards a list
of per-agent rewards, ``n_agents`` and ``state()`` on the unwrapped env. The time-limit end is
marked ``truncated=True`` with ``info["episode_limit"] = True`` (EPyMARL otherwise treats it as
termination).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core
from .scenario import make_scenario

ENV_ID = "glo/UavLora-v0"


class UavLoraEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, scenario=None, seed: int | None = None, **overrides: Any):
        self._base = scenario
        self._overrides = overrides
        self._build(seed)

    def _build(self, seed: int | None) -> None:
        self.scenario = make_scenario(self._base, seed=seed, **self._overrides)
        self._env = _core.Env(self.scenario, 0)
        self.n_agents = self.scenario.n_agents
        box = spaces.Box(-np.inf, np.inf, shape=(self.scenario.obs_dim,), dtype=np.float32)
        self.observation_space = spaces.Tuple([box] * self.n_agents)
        self.action_space = spaces.Tuple([spaces.Discrete(self.scenario.flat_action_len)] * self.n_agents)
        self._state = np.zeros(self.scenario.state_dim, dtype=np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None and int(seed) != self.scenario.seed:
            self._build(int(seed))
        obs, self._state = self._env.reset(None if options is None else options.get("episode"))
        return tuple(obs), {}

    def step(self, actions):
        a = np.asarray([int(x) for x in actions], dtype=np.int64)
        if a.shape != (self.n_agents,):
            raise ValueError(f"actions: expected {self.n_agents} flat indices, got {len(a)}")
        obs, self._state, reward, done, info = self._env.step(a, True)
        info = dict(info)
        info["episode_limit"] = bool(done)
        return tuple(obs), [float(r) for r in reward], False, bool(done), info

    def state(self) -> np.ndarray:
        return self._state

    def get_state(self) -> np.ndarray:
        return self._state


def register_envs() -> None:
    """Registers ``glo/UavLora-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        # EPyMARL's form returns per-agent reward lists, which the single-agent checker warns about.
        gym.register(id=ENV_ID, entry_point="glo_env.gym_env:UavLoraEnv", disable_env_checker=True)
