"""glo_env as a first-class EPyMARL environment: ``--env-config=glo``.

EPyMARL (uoe-agents/epymarl, commit cbc38c0) builds an environment from its registry
(``src/envs/__init__.py``: ``REGISTRY[name](**env_args, common_reward=..., reward_scalarisation=...)``)
and drives it through the ``MultiAgentEnv`` interface (``src/envs/multiagentenv.py``): its episode
runner calls ``reset()``, then ``get_state()``, ``get_avail_actions()``, ``get_obs()`` and
``step(actions)`` until the episode ends, and ``get_env_info()`` once; its parallel runner does the
same in one process per environment and also calls ``get_stats()`` and ``close()``. This module
implements that interface directly on the Rust model (no Gymnasium ``TimeLimit`` or gymma in
between), so that, unlike ``env_args.key="glo_env:glo/UavLora-v0"`` through gymma:

- ``get_state()`` is glo-model's global state (``state_dim`` = 209 at U = 2, V = 50), not the
  concatenated observations, and ``get_state_size()`` says so;
- ``episode_limit`` is the scenario's T (``time.steps``); a ``time_limit`` given in ``env_args`` must
  equal T, otherwise the environment refuses to start (EPyMARL's gymma default of 100 would cut
  the 400-step mission);
- the ED layout is not EPyMARL's seed: ``layout_seed`` and ``layouts`` choose the layouts exactly as
  ``glo-train`` does (``layouts: 0``: a fresh layout every episode, scenario seeds
  1,000,000 x layout_seed + k; ``layouts: K``: the fixed seeds layout_seed .. layout_seed + K - 1;
  ``layouts: [s, ...]``: those scenario seeds), where k counts the episodes over all the
  environments EPyMARL runs (see ``layout_stride``);
- actions are Discrete(3060) flat indices (glo-model's order, TP fastest), all always available;
- the reward is each agent's R_u (eq. 28) or, with ``common_reward``, their sum (eq. 29's team
  reward) or mean, as ``reward_scalarisation`` asks;
- the step that ends an episode carries the episode's figures (``glo_env.EPISODE_METRICS``:
  ``ee_mbit_per_j``, ``ee_global_mbit_per_j``, ``reward_sum``, ``associated_mean``,
  ``ed_tx_power_w``, ``collisions``, ``arrived``) as floats in its info dict, and no other step
  carries any figure: EPyMARL sums the info of the episode-ending step over episodes and logs
  ``KEY_mean`` (``test_KEY_mean`` for test episodes), so these are episode figures, not the
  last step's.

The end of the episode at T is the end of the task (the mission is T steps long: the terminal
penalty is paid at T and every observation carries the remaining time (T - t) / T), so by default
(``end_at_t: terminal``) the last step returns ``terminated=True, truncated=False`` and no
``episode_limit`` flag, and EPyMARL does not bootstrap past it, like ``glo-train``'s learners
(their done flag stops every return at T). ``end_at_t: time_limit`` gives gymma's convention
instead (``truncated=True`` and ``info["episode_limit"] = True``: EPyMARL then treats the end as
a time-limit cut and bootstraps from the value of the final state).

Registration (what ``scripts/epymarl_check.sh`` adds to a copy of EPyMARL's
``src/envs/__init__.py``; ``policies/epymarl/glo.yaml`` is the env config)::

    def glo_fn(**kwargs) -> MultiAgentEnv:
        from glo_env.epymarl import GloEpymarlEnv
        return GloEpymarlEnv(**kwargs)
    REGISTRY["glo"] = glo_fn

    python src/main.py --config=mappo --env-config=glo with env_args.layout_seed=1 seed=1

Nothing here imports EPyMARL: EPyMARL never checks the class of an environment, so the class
implements the interface's methods itself (``tests/python/test_epymarl_env.py`` replays the
runners' calls without EPyMARL).
"""

from __future__ import annotations

import multiprocessing
import tomllib
from typing import Any, Sequence

import numpy as np

from . import _core
from ._core import EPISODE_METRICS, preset_overrides
from .scenario import make_scenario

#: Fresh layouts: scenario seed LAYOUT_SEED_BASE x layout_seed + k (glo_train.envs' rule).
LAYOUT_SEED_BASE = 1_000_000
#: The environments EPyMARL's parallel runner runs by default (``batch_size_run`` of every
#: EPyMARL config that uses the parallel runner: mappo, ippo, maa2c, coma and their _ns variants).
PARALLEL_RUNNER_ENVS = 10
END_AT_T = ("terminal", "time_limit")
#: The episode figures of the info dict of an episode's last step: EPISODE_METRICS' names.
INFO_KEYS = tuple(name for name, _key, _doc in EPISODE_METRICS)
ENV_ARGS = ("key", "scenario", "preset", "uavs", "eds", "sets", "time_limit", "layout_seed", "layouts",
            "layout_stride", "end_at_t", "seed", "common_reward", "reward_scalarisation")


def scenario_sets(uavs: int, eds: int, preset: str | None, sets: Sequence[str]) -> list[str]:
    """The scenario overrides: U, V, the preset's keys, then the extra keys (glo_train's order)."""
    preset = preset or "none"
    keys = [] if preset == "none" else preset_overrides(preset)
    return [f"uav.count={int(uavs)}", f"ed.count={int(eds)}", *keys, *[str(s) for s in sets]]


class GloEpymarlEnv:
    """EPyMARL's MultiAgentEnv over one glo-model environment, one ED layout per episode.

    Arguments (``env_args`` of ``policies/epymarl/glo.yaml``, plus what EPyMARL adds):

    - ``key``: a label only (EPyMARL names its results folder ``results/sacred/ALG/KEY``);
    - ``scenario``: a scenario TOML file, or None for glo-model's defaults;
    - ``preset``: ``mission`` (glo-train's default), ``paper`` or ``none``; ``uavs``, ``eds``: U, V;
    - ``sets``: extra scenario overrides ``KEY=VALUE``, applied after the preset (glo-train's
      ``--set``), e.g. ``["time.steps=40"]``;
    - ``time_limit``: None, or the scenario's T (anything else is refused);
    - ``layout_seed``, ``layouts``: the training layouts, as glo-train's ``--seed`` and
      ``--layouts`` (0 = fresh every episode; K = K fixed seeds from layout_seed; or a list of
      scenario seeds);
    - ``layout_stride``: how many environments share the layout stream: episode j of the
      environment whose EPyMARL seed is ``seed`` flies layout number ``j * stride + seed % stride``,
      so the ``batch_size_run`` environments of EPyMARL's parallel runner (seeds seed .. seed + B
      - 1) fly disjoint layouts, together the same layouts per batch as glo-train's update of B
      environments. None: 1 in the main process (EPyMARL's episode runner: one environment),
      PARALLEL_RUNNER_ENVS (10) in a worker process (its parallel runner);
    - ``end_at_t``: ``terminal`` (default) or ``time_limit`` (see the module's doc);
    - ``seed``: EPyMARL's seed (its run seed + the environment's index); only its residue
      modulo ``layout_stride`` is used, never as the layout;
    - ``common_reward``, ``reward_scalarisation``: EPyMARL's reward set-up (``sum`` or ``mean``).
    """

    def __init__(self, key: str = "glo", scenario=None, preset: str | None = "mission", uavs: int = 2, eds: int = 50,
                 sets: Sequence[str] | None = None, time_limit: int | None = None, layout_seed: int = 7,
                 layouts: int | Sequence[int] = 0, layout_stride: int | None = None, end_at_t: str = "terminal",
                 seed: int | None = None, common_reward: bool = True, reward_scalarisation: str = "sum", **unknown: Any):
        if unknown:
            raise ValueError(f"env_args: unknown keys {sorted(unknown)}; the glo environment takes {', '.join(ENV_ARGS)}")
        if end_at_t not in END_AT_T:
            raise ValueError(f"env_args.end_at_t: expected one of {END_AT_T}, got {end_at_t!r}")
        if common_reward and reward_scalarisation not in ("sum", "mean"):
            raise ValueError(f"reward_scalarisation: expected 'sum' or 'mean', got {reward_scalarisation!r}")
        if isinstance(sets, str):
            raise ValueError(f"env_args.sets: expected a list of KEY=VALUE strings, got the string {sets!r}")
        self.key = key
        self._base = scenario
        self.sets = scenario_sets(uavs, eds, preset, sets or [])
        self.layout_seed = int(layout_seed)
        if isinstance(layouts, (list, tuple)):
            if not layouts:
                raise ValueError("env_args.layouts: an empty list; give 0 (fresh layouts), K, or scenario seeds")
            self.layouts: int | list[int] = [int(s) for s in layouts]
        else:
            if int(layouts) < 0:
                raise ValueError(f"env_args.layouts: must be 0, a positive count or a list of seeds, got {layouts}")
            self.layouts = int(layouts)
        if layout_stride is None:
            layout_stride = PARALLEL_RUNNER_ENVS if multiprocessing.parent_process() is not None else 1
        if int(layout_stride) < 1:
            raise ValueError(f"env_args.layout_stride: must be at least 1, got {layout_stride}")
        self.layout_stride = int(layout_stride)
        self._seed = 0 if seed is None else int(seed)
        self.end_at_t = end_at_t
        self.common_reward = bool(common_reward)
        self.reward_scalarisation = reward_scalarisation

        probe = self._scenario(self.layout(0))
        if tomllib.loads(probe.toml)["mobility"]["return_to_home"]:
            raise ValueError("mobility.return_to_home is on: the failsafe replaces the sampled move, so it is refused in training")
        self.n_agents = int(probe.n_agents)
        self.obs_dim = int(probe.obs_dim)
        self.state_dim = int(probe.state_dim)
        self.n_actions = int(probe.flat_action_len)
        self.episode_limit = int(probe.steps)
        if time_limit is not None and int(time_limit) != self.episode_limit:
            raise ValueError(
                f"env_args.time_limit={time_limit} but the scenario's episode length T is {self.episode_limit}: a GLo episode "
                f"is the whole mission of T steps (the terminal penalty is paid at T), so time_limit must be T or null; "
                f"change T with env_args.sets=['time.steps=N']")
        self.scenario = probe
        self.episode = 0  # episodes started by reset() without a seed
        self.layout_of_episode: int | None = None
        self._env = None
        self._obs = np.zeros((self.n_agents, self.obs_dim), dtype=np.float32)
        self._state = np.zeros(self.state_dim, dtype=np.float32)
        self._avail = np.ones((self.n_agents, self.n_actions), dtype=np.int32)
        self._done = True

    # --- layouts -------------------------------------------------------------------------------

    def _scenario(self, layout: int):
        return make_scenario(self._base, seed=layout, sets=self.sets)

    def layout(self, episode: int) -> int:
        """The scenario seed (ED layout and every random stream) of this environment's episode
        ``episode`` (counting the episodes started by ``reset()`` without a seed)."""
        k = int(episode) * self.layout_stride + self._seed % self.layout_stride
        if isinstance(self.layouts, list):
            return self.layouts[k % len(self.layouts)]
        if self.layouts > 0:
            return self.layout_seed + k % self.layouts
        return LAYOUT_SEED_BASE * self.layout_seed + k

    # --- MultiAgentEnv -------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Starts the next episode on its layout (``seed``: fly scenario seed ``seed`` instead,
        without advancing the layout stream); returns (observations, info)."""
        if seed is None:
            layout = self.layout(self.episode)
            self.episode += 1
        else:
            layout = int(seed)
        self._env = _core.Env(self._scenario(layout), 0)
        self._obs, self._state = self._env.reset(0)  # episode 0 of the layout: what glo-train flies
        self.layout_of_episode = layout
        self._done = False
        return self.get_obs(), {}

    def step(self, actions):
        """One step with one flat action index per agent; returns (observations, reward,
        terminated, truncated, info)."""
        if self._done:
            raise RuntimeError("step: the episode is over, call reset() first")
        a = np.asarray([int(x) for x in actions], dtype=np.int64)
        if a.shape != (self.n_agents,):
            raise ValueError(f"actions: expected {self.n_agents} flat indices, got {a.shape[0]}")
        if (a < 0).any() or (a >= self.n_actions).any():
            raise ValueError(f"actions: flat indices must be in 0..{self.n_actions - 1}, got {a.tolist()}")
        self._obs, self._state, reward, done, core_info = self._env.step(a, True)
        rewards = [float(r) for r in reward]
        if self.common_reward:
            total = float(np.sum(np.asarray(reward, dtype=np.float64)))
            rewards = total if self.reward_scalarisation == "sum" else total / self.n_agents
        info: dict = {}
        terminated = truncated = False
        if done:
            self._done = True
            info = {name: float(core_info[key]) for name, key, _doc in EPISODE_METRICS}
            if self.end_at_t == "terminal":
                terminated = True
            else:
                truncated = True
                info["episode_limit"] = True
        return self.get_obs(), rewards, terminated, truncated, info

    def get_obs(self) -> list[np.ndarray]:
        """Every agent's observation o_u (eq. 25), float32 [obs_dim] each."""
        return [self._obs[u].copy() for u in range(self.n_agents)]

    def get_obs_agent(self, agent_id: int) -> np.ndarray:
        return self._obs[int(agent_id)].copy()

    def get_obs_size(self) -> int:
        return self.obs_dim

    def get_state(self) -> np.ndarray:
        """glo-model's global state, float32 [state_dim]."""
        return np.array(self._state, dtype=np.float32, copy=True)

    def get_state_size(self) -> int:
        return self.state_dim

    def get_avail_actions(self) -> list[np.ndarray]:
        """Every flat action is always available: ones [n_actions] per agent."""
        return [self._avail[u] for u in range(self.n_agents)]

    def get_avail_agent_actions(self, agent_id: int) -> np.ndarray:
        return self._avail[int(agent_id)]

    def get_total_actions(self) -> int:
        return self.n_actions

    def get_env_info(self) -> dict:
        return {
            "state_shape": self.get_state_size(),
            "obs_shape": self.get_obs_size(),
            "n_actions": self.get_total_actions(),
            "n_agents": self.n_agents,
            "episode_limit": self.episode_limit,
        }

    def get_stats(self) -> dict:
        return {}

    def seed(self, seed: int | None = None) -> int:
        """Sets EPyMARL's seed of this environment (only its residue modulo layout_stride is used)."""
        if seed is not None:
            self._seed = int(seed)
        return self._seed

    def render(self) -> None:
        """No renderer (``glo episode --trace`` and ``glo plot`` draw episodes)."""

    def save_replay(self) -> None:
        pass

    def close(self) -> None:
        self._env = None
        self._done = True


def glo_fn(**kwargs) -> GloEpymarlEnv:
    """EPyMARL's registry entry: ``REGISTRY["glo"] = glo_fn``."""
    return GloEpymarlEnv(**kwargs)


__all__ = ["GloEpymarlEnv", "glo_fn", "scenario_sets", "INFO_KEYS", "LAYOUT_SEED_BASE", "PARALLEL_RUNNER_ENVS"]
