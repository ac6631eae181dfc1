"""Greedy evaluation of the actors on held-out scenario seeds (each seed is an ED layout)."""

from __future__ import annotations

import numpy as np
import torch

import glo_env

from .actor import Actors


def scenario_sets(cfg) -> list[str]:
    """The scenario overrides of a training config: U, V, the preset's keys, then the extra keys."""
    preset = getattr(cfg, "preset", "none") or "none"
    keys = [] if preset == "none" else glo_env.preset_overrides(preset)
    return [f"uav.count={cfg.uavs}", f"ed.count={cfg.eds}", *keys, *cfg.sets]


def greedy(logits: list[torch.Tensor]) -> torch.Tensor:
    """Argmax of each head (ties: lowest index), stacked as [..., 4] action indices."""
    return torch.stack([l.argmax(-1) for l in logits], -1)


FIELDS = {
    "ee_mbit_per_j": "final_ee_mbit_per_j",
    "ee_global_mbit_per_j": "final_ee_global_mbit_per_j",
    "reward_sum": "final_reward_sum",
    "associated_mean": "final_associated_mean",
    "ed_tx_power_w": "final_ed_tx_power_w",
    "collisions": "final_collisions",
    "arrived": "final_arrived",
}


@torch.no_grad()
def evaluate(actors: Actors, cfg, seeds: list[int]) -> dict:
    """One greedy episode per seed (glo_env env 0, episode 0: what `glo episode --seed S` flies);
    returns {"per_seed": {seed: figures}, "mean": figures}."""
    envs = [glo_env.VecEnv(1, seed=s, sets=scenario_sets(cfg)) for s in seeds]
    obs = np.concatenate([e.reset()[0] for e in envs])  # [S, U, D]
    S, U = obs.shape[0], obs.shape[1]
    h = torch.zeros(S, U, actors.hidden)
    done = np.zeros(S, dtype=bool)
    per_seed = {}
    while not done.all():
        logits, h = actors(torch.from_numpy(obs).unsqueeze(0), h)
        a = greedy([l.squeeze(0) for l in logits]).numpy()
        outs = [e.step(a[i : i + 1]) for i, e in enumerate(envs)]
        obs = np.concatenate([o[0] for o in outs])
        for i, o in enumerate(outs):
            if o[3][0] and not done[i]:
                done[i] = True
                per_seed[seeds[i]] = {k: float(o[4][v][0]) for k, v in FIELDS.items()}
    mean = {k: float(np.mean([r[k] for r in per_seed.values()])) for k in FIELDS}
    return {"per_seed": per_seed, "mean": mean}
