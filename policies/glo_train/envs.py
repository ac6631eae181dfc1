"""The batch of training environments: ``num_envs`` glo_env environments that each fly one whole
episode per update, on the layouts of ``Config.layouts``; and the scenario overrides of a config."""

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
    ``Config.layouts`` (one ``glo_env.VecEnv`` of one environment per layout seed). With
    ``layouts = 0`` every environment flies a fresh ED layout every episode (scenario seeds
    LAYOUT_SEED_BASE x seed + k, disjoint from the evaluation and test seeds); ``layouts = K``
    cycles the fixed seeds seed .. seed + K - 1.

    The return-to-home failsafe (``mobility.return_to_home``) is refused: it would replace the
    sampled move, and a learner must be credited with the move that was flown."""

    def __init__(self, cfg):
        self.cfg, self.sets = cfg, scenario_sets(cfg)
        probe = glo_env.VecEnv(1, seed=cfg.seed, sets=self.sets)
        if tomllib.loads(probe.scenario.toml)["mobility"]["return_to_home"]:
            raise ValueError("mobility.return_to_home is on: the failsafe replaces the sampled move, so it is refused in training")
        self.n, self.u, self.obs_dim, self.state_dim = cfg.num_envs, probe.n_agents, probe.obs_dim, probe.state_dim
        self.nvec = [int(x) for x in probe.action_nvec]
        self.steps = probe.episode_length
        self.scenario = probe.scenario
        self.vecs: list = []

    def layout_seeds(self, update: int) -> list[int]:
        """The scenario seed of each environment's episode in update ``update``."""
        c = self.cfg
        if c.layouts > 0:
            return [c.seed + (update * c.num_envs + i) % c.layouts for i in range(c.num_envs)]
        return [LAYOUT_SEED_BASE * c.seed + update * c.num_envs + i for i in range(c.num_envs)]

    def layout_description(self):
        """How the training layouts are chosen, for the model card."""
        c = self.cfg
        return [c.seed + k for k in range(c.layouts)] if c.layouts else f"fresh per episode: scenario seeds {LAYOUT_SEED_BASE * c.seed} + k"

    def reset(self, update: int):
        """Starts update ``update``'s episodes; returns (obs [E, U, D], state [E, S])."""
        self.vecs = [glo_env.VecEnv(1, seed=s, sets=self.sets) for s in self.layout_seeds(update)]
        outs = [v.reset() for v in self.vecs]
        return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])

    def step(self, actions: np.ndarray):
        """One step of every environment with actions [E, U, 4]; returns (obs, state, reward
        [E, U], done [E], info of [E] arrays)."""
        outs = [v.step(actions[k : k + 1]) for k, v in enumerate(self.vecs)]
        obs, state, reward, done = (np.concatenate([o[i] for o in outs]) for i in range(4))
        info = {key: np.concatenate([o[4][key] for o in outs]) for key in outs[0][4]}
        return obs, state, reward, done, info
