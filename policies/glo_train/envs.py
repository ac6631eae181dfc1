"""The batch of training environments: ``num_envs`` glo_env environments stepped by one Rust call
(``glo_env.VecEnv`` with a layout schedule), each flying one whole episode per update on the
layouts of ``Config.layouts``; and the scenario overrides of a config."""

from __future__ import annotations

import tomllib

import numpy as np

import glo_env

LAYOUT_SEED_BASE = 1_000_000  # fresh training layouts: LAYOUT_SEED_BASE * seed + k


def scenario_sets(cfg) -> list[str]:
    """The scenario overrides of a training config: U, V, the preset's keys, then the extra keys."""
    preset = getattr(cfg, "preset", "none") or "none"
    keys = [] if preset == "none" else glo_env.preset_overrides(preset)
    return [f"uav.count={cfg.uavs}", f"ed.count={cfg.eds}", *keys, *cfg.sets]


class Episodes:
    """``num_envs`` environments that each fly one whole episode per update, on the layouts of
    ``Config.layouts``, stepped together by one ``glo_env.VecEnv`` (one Rust call a step, the GIL
    released, results written into the caller's arrays). With ``layouts = 0`` every environment
    flies a fresh ED layout every episode (scenario seeds LAYOUT_SEED_BASE x seed + k, disjoint
    from the evaluation and test seeds); ``layouts = K`` cycles the fixed seeds seed .. seed + K - 1.
    Update u's episode in environment i flies the layout of ``layout_seeds(u)[i]``, exactly as
    ``glo_env.VecEnv(1, seed=that seed)`` (and ``glo episode --seed``) flies it.

    The return-to-home failsafe (``mobility.return_to_home``) is refused: it would replace the
    sampled move, and a learner must be credited with the move that was flown."""

    def __init__(self, cfg, threads: int = 1):
        self.cfg, self.sets = cfg, scenario_sets(cfg)
        c = cfg
        sched = ({"layout_seeds": [c.seed + k for k in range(c.layouts)]} if c.layouts > 0
                 else {"layout_base": LAYOUT_SEED_BASE * c.seed})
        self.vec = glo_env.VecEnv(cfg.num_envs, threads=threads, sets=self.sets, **sched)
        if tomllib.loads(self.vec.scenario.toml)["mobility"]["return_to_home"]:
            raise ValueError("mobility.return_to_home is on: the failsafe replaces the sampled move, so it is refused in training")
        v = self.vec
        self.n, self.u, self.obs_dim, self.state_dim = cfg.num_envs, v.n_agents, v.obs_dim, v.state_dim
        self.nvec = [int(x) for x in v.action_nvec]
        self.steps = v.episode_length
        self.scenario = v.scenario
        # The first observation of the next update's episodes (the batch resets itself at T).
        self.obs = np.zeros((self.n, self.u, self.obs_dim), np.float32)
        self.state = np.zeros((self.n, self.state_dim), np.float32)
        self.done = np.zeros(self.n, bool)
        self.round = None  # the update whose episodes the batch is at

    def layout_seeds(self, update: int) -> list[int]:
        """The scenario seed of each environment's episode in update ``update``."""
        return [self.vec.layout_seed(i, update) for i in range(self.n)]

    def layout_description(self):
        """How the training layouts are chosen, for the model card."""
        c = self.cfg
        return [c.seed + k for k in range(c.layouts)] if c.layouts else f"fresh per episode: scenario seeds {LAYOUT_SEED_BASE * c.seed} + k"

    def start(self, update: int, obs: np.ndarray, state: np.ndarray) -> None:
        """Writes the first obs [E, U, D] and state [E, S] of update ``update``'s episodes into
        ``obs`` and ``state`` (restarting the batch there unless it already is: after update
        u - 1's last step every environment has begun update u's episode)."""
        if self.round != update:
            self.vec.reset(update)
            self.vec.observe_into(self.obs, self.state)
        obs[...] = self.obs
        state[...] = self.state
        self.round = update

    def step(self, actions: np.ndarray, obs: np.ndarray, state: np.ndarray, reward: np.ndarray):
        """One step of every environment with actions [E, U, 4] (int64): writes the next obs,
        state (None: into the batch's own carry, for the step that ends the episodes) and reward
        [E, U]; returns (done [E] bool, the ended episodes' figures or None)."""
        if obs is None:
            obs, state = self.obs, self.state
        finals = self.vec.step_into(actions, obs, state, reward, self.done)
        if finals is not None:
            self.round += 1
        return self.done, finals

    def reset(self, update: int):
        """Restarts at update ``update``'s episodes; returns (obs [E, U, D], state [E, S])."""
        obs, state = np.empty_like(self.obs), np.empty_like(self.state)
        self.round = None
        self.start(update, obs, state)
        return obs, state
