"""Checkpoints: a learner's modules, optimisers and RNG states with what export needs."""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from .config import git_commit


def save(path: Path, learner: str, cfg, envs, update: int, env_steps: int, wall: float, np_rng: np.random.Generator,
         history: list, **state) -> None:
    """Writes ``path``: the learner's name, its config, ``state`` (state dicts by name), the
    progress counters, both RNG states, the evaluations so far and the interface sizes."""
    torch.save(
        {
            "learner": learner,
            "config": asdict(cfg),
            **state,
            "update": update,
            "env_steps": env_steps,
            "wall_s": wall,
            "torch_rng": torch.get_rng_state(),
            "np_rng": np_rng.bit_generator.state,
            "evaluations": history,
            "commit": git_commit(),
            "torch_version": torch.__version__,
            "obs_dim": envs.obs_dim,
            "state_dim": envs.state_dim,
            "nvec": envs.nvec,
            "n_agents": envs.u,
        },
        path,
    )


def load(path: str | os.PathLike) -> dict:
    """A checkpoint; one written before learners were named is GLo-MAPPO's."""
    ck = torch.load(path, weights_only=False)
    ck.setdefault("learner", "mappo")
    return ck


def restore_rng(ck: dict, np_rng: np.random.Generator) -> None:
    """Restores torch's and numpy's RNG states from a checkpoint."""
    torch.set_rng_state(ck["torch_rng"])
    np_rng.bit_generator.state = ck["np_rng"]
