"""What every learner's training loop shares: seeding and the environment batch, resuming from a
checkpoint, the per-update row (the episode figures of ``runner.FIELDS`` first, then the
learner's own statistics, then the timings), the greedy evaluations, logging and checkpoints."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from . import checkpoint
from .envs import Episodes
from .logger import ProgressLog, postfix
from .runner import FIELDS, evaluate


def setup(cfg, out) -> tuple[Path, np.random.Generator, Episodes, int]:
    """Creates ``out``, seeds torch and numpy from ``cfg.seed``, sets the torch threads and opens
    the environment batch; returns (out, numpy generator, envs, T) after checking that rollouts
    are whole episodes."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    np_rng = np.random.default_rng(cfg.seed)
    envs = Episodes(cfg, threads=cfg.threads)  # torch and the Rust step take turns on the same threads
    T = cfg.rollout or envs.steps
    if T != envs.steps:
        raise ValueError(f"rollout ({cfg.rollout}) must be 0 or the episode length T = {envs.steps}: rollouts are whole episodes")
    return out, np_rng, envs, T


def buffer_spec(envs: Episodes, **extra) -> dict:
    """The rollout fields every learner stores (obs, state, factorised actions, per-agent
    rewards, done) plus ``extra`` (name -> (shape, dtype))."""
    U = envs.u
    return {
        "obs": ((U, envs.obs_dim), torch.float32),
        "state": ((envs.state_dim,), torch.float32),
        "act": ((U, 4), torch.long),
        **extra,
        "rew": ((U,), torch.float32),
        "done": ((), torch.float32),
    }


class Progress:
    """The counters, logs, evaluations and checkpoints of one training run."""

    def __init__(self, cfg, out: Path, envs: Episodes, steps_per_update: int, n_updates: int, learner: str,
                 np_rng: np.random.Generator, resume: str | None, modules: dict, log=print):
        self.cfg, self.out, self.envs, self.learner, self.np_rng = cfg, out, envs, learner, np_rng
        self.steps_per_update, self.n_updates = steps_per_update, n_updates
        self.start_update, self.env_steps, wall0, self.history = 0, 0, 0.0, []
        self.extra: dict = {}
        if resume:
            ck = checkpoint.load(resume)
            for key, mod in modules.items():
                mod.load_state_dict(ck[key])
            self.start_update, self.env_steps, wall0 = ck["update"], ck["env_steps"], ck["wall_s"]
            self.history = ck.get("evaluations", [])
            self.extra = ck
            checkpoint.restore_rng(ck, np_rng)
            log(f"resumed from {resume} at update {self.start_update} ({self.env_steps} env steps)")
        self.logger = ProgressLog(out, FIELDS, n_updates * steps_per_update, self.env_steps, cfg.progress)
        self.t0 = time.time() - wall0
        self.next_eval = (self.env_steps // cfg.eval_every + 1) * cfg.eval_every
        self.last_row: dict = {}
        self.wall = 0.0

    def row(self, update: int, final: dict, rew: torch.Tensor) -> dict:
        """The start of an update's row: counters, wall time, the episode figures, the mean step
        reward; the learner appends its statistics, then ``finish``."""
        self.wall = time.time() - self.t0
        E = self.envs.n
        return {
            "update": update + 1,
            "env_steps": self.env_steps,
            "wall_s": round(self.wall, 3),
            "steps_per_s": round(self.env_steps / max(self.wall, 1e-9), 1),
            "episodes": E,
            "episode_return": final["reward_sum"],
            **{k: final[k] for k in FIELDS if k != "reward_sum"},
            "step_reward_mean": float(rew.mean()),
        }

    def finish(self, update: int, row: dict, t_rollout: float, t_update: float, policy, state: dict) -> dict:
        """Adds the timings, evaluates ``policy`` greedily when due, logs the row and saves the
        checkpoint (``state``: name -> state dict or value) when due."""
        row["rollout_s"] = round(t_update - t_rollout, 3)
        row["update_s"] = round(time.time() - t_update, 3)
        cfg = self.cfg
        if self.env_steps >= self.next_eval or update + 1 == self.n_updates:
            ev = evaluate(policy, cfg, cfg.eval_seeds)
            row.update({f"eval_{k}": v for k, v in ev["mean"].items()})
            self.history.append({"env_steps": self.env_steps, **ev["mean"]})
            self.next_eval = (self.env_steps // cfg.eval_every + 1) * cfg.eval_every
        self.logger.write(row, self.steps_per_update, postfix(row))
        self.last_row = row
        if (update + 1) % cfg.checkpoint_every == 0 or update + 1 == self.n_updates:
            checkpoint.save(self.out / "checkpoint.pt", self.learner, cfg, self.envs, update + 1, self.env_steps, self.wall,
                            self.np_rng, self.history, **state)
        return row

    def close(self) -> dict:
        """Closes the logs; returns {"last": last row, "evaluations": history}."""
        self.logger.close()
        return {"last": self.last_row, "evaluations": self.history}
