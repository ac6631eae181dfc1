"""GLo-MAPPO (Sec. VI, Algorithm 2, eqs. 30-33, Table V), CleanRL style: one learner, one file,
every hyperparameter visible in ``Config``.

- one GRU actor per UAV (individual parameters as in the paper; ``share_actor`` for parameter
  sharing), factorised categorical heads over [direction, speed, SF, TP];
- one centralised critic V_mu(s) on the global state with one value per agent's reward stream
  (R_u, eq. 28), value normalisation (running mean/std per output, as MAPPO's ValueNorm);
- GAE (eqs. 30-31), the clipped surrogate with entropy bonus (eq. 32) and the clipped value loss
  (eq. 33); recurrent training on data chunks, mini-batches and epochs, gradient clipping,
  orthogonal initialisation, Adam.

Rollouts come from ``glo_env.VecEnv``: ``layouts`` scenarios (scenario seeds seed, seed+1, ...)
of ``num_envs // layouts`` environments each, so the policy sees several ED layouts.
"""

from __future__ import annotations

import csv
import json
from collections import deque
import os
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

import glo_env

from .actor import Actors, orthogonal_init
from .runner import evaluate, scenario_sets


@dataclass
class Config:
    # scenario
    uavs: int = 2
    eds: int = 50
    seed: int = 7
    sets: list[str] = field(default_factory=list)  # extra scenario overrides, key=value
    layouts: int = 8  # training ED layouts: scenario seeds seed .. seed + layouts - 1
    # budget and rollouts
    total_steps: int = 2_000_000  # environment steps (one VecEnv step of n envs counts n)
    num_envs: int = 64
    rollout: int = 50  # steps per environment between updates
    # optimisation (paper, Table V: lr 0.003, clip 0.2, gamma 0.9, entropy 0.001, Adam)
    lr: float = 3e-3
    critic_lr: float = 3e-3
    anneal_lr: bool = True
    adam_eps: float = 1e-5
    gamma: float = 0.9
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2
    entropy_coef: float = 0.001
    value_coef: float = 1.0
    ppo_epochs: int = 5
    num_minibatches: int = 1  # MAPPO reference default
    chunk_len: int = 10  # recurrent data chunk length (MAPPO's data_chunk_length)
    max_grad_norm: float = 10.0
    value_norm: bool = True
    # networks
    hidden: int = 128
    share_actor: bool = False
    # evaluation, logging
    eval_every: int = 100_000  # env steps between greedy evaluations
    eval_seeds: list[int] = field(default_factory=lambda: [1001, 1002, 1003, 1004, 1005])
    checkpoint_every: int = 20  # updates
    threads: int = 1  # torch threads: on 2 cores one thread is fastest for these small nets
    progress: bool = True


class ValueNorm(nn.Module):
    """Running mean and variance of the value targets, per output (MAPPO's ValueNorm)."""

    def __init__(self, n: int, beta: float = 0.99999, eps: float = 1e-5):
        super().__init__()
        self.beta, self.eps = beta, eps
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("mean_sq", torch.zeros(n))
        self.register_buffer("debias", torch.zeros(1))

    def stats(self):
        m = self.mean / self.debias.clamp(min=self.eps)
        v = (self.mean_sq / self.debias.clamp(min=self.eps) - m * m).clamp(min=1e-2)
        return m, v

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1])
        self.mean.mul_(self.beta).add_(x.mean(0) * (1 - self.beta))
        self.mean_sq.mul_(self.beta).add_((x * x).mean(0) * (1 - self.beta))
        self.debias.mul_(self.beta).add_(1 - self.beta)

    def normalize(self, x):
        m, v = self.stats()
        return (x - m) / v.sqrt()

    def denormalize(self, x):
        m, v = self.stats()
        return x * v.sqrt() + m


class Critic(nn.Module):
    """V_mu(s): global state -> one value per agent."""

    def __init__(self, state_dim: int, n_agents: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(state_dim),
            orthogonal_init(nn.Linear(state_dim, hidden)),
            nn.ReLU(),
            orthogonal_init(nn.Linear(hidden, hidden)),
            nn.ReLU(),
            orthogonal_init(nn.Linear(hidden, n_agents), gain=1.0),
        )

    def forward(self, s):
        return self.net(s)


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


class Envs:
    """Several VecEnvs (one per training layout) stepped as one batch of E environments."""

    def __init__(self, cfg: Config):
        per = cfg.num_envs // cfg.layouts
        if per < 1 or per * cfg.layouts != cfg.num_envs:
            raise ValueError(f"num_envs ({cfg.num_envs}) must be a positive multiple of layouts ({cfg.layouts})")
        self.vecs = [
            glo_env.VecEnv(per, seed=cfg.seed + k, sets=scenario_sets(cfg)) for k in range(cfg.layouts)
        ]
        v = self.vecs[0]
        self.n, self.u, self.obs_dim, self.state_dim = cfg.num_envs, v.n_agents, v.obs_dim, v.state_dim
        self.nvec = [int(x) for x in v.action_nvec]
        self.steps = v.episode_length
        self.scenario = v.scenario

    def reset(self):
        outs = [v.reset() for v in self.vecs]
        return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])

    def step(self, actions: np.ndarray):
        per = self.n // len(self.vecs)
        outs = [v.step(actions[k * per : (k + 1) * per]) for k, v in enumerate(self.vecs)]
        obs, state, reward, done = (np.concatenate([o[i] for o in outs]) for i in range(4))
        info = {key: np.concatenate([o[4][key] for o in outs]) for key in outs[0][4]}
        return obs, state, reward, done, info


def sample(logits: list[torch.Tensor]):
    """Samples each factorised head (Gumbel-max); returns actions [..., 4] and the summed
    log-probability."""
    acts, logp = [], 0.0
    for l in logits:
        lp = torch.log_softmax(l, -1)
        g = -torch.log(-torch.log(torch.rand_like(lp).clamp_(1e-20, 1.0)))
        a = (lp + g).argmax(-1)
        acts.append(a)
        logp = logp + lp.gather(-1, a.unsqueeze(-1)).squeeze(-1)
    return torch.stack(acts, -1), logp


def evaluate_actions(logits: list[torch.Tensor], actions: torch.Tensor):
    """Summed log-probability of the taken actions and summed entropy of the heads."""
    logp, ent = 0.0, 0.0
    for k, l in enumerate(logits):
        lp = torch.log_softmax(l, -1)
        logp = logp + lp.gather(-1, actions[..., k].unsqueeze(-1)).squeeze(-1)
        ent = ent - (lp.exp() * lp).sum(-1)
    return logp, ent


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print) -> dict:
    """Trains GLo-MAPPO; writes out/progress.csv, out/progress.jsonl, out/checkpoint.pt."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    np_rng = np.random.default_rng(cfg.seed)
    envs = Envs(cfg)
    E, U, H = envs.n, envs.u, cfg.hidden
    actors = Actors(U, envs.obs_dim, envs.nvec, H, share=cfg.share_actor)
    critic = Critic(envs.state_dim, U, H)
    vnorm = ValueNorm(U)
    opt_a = torch.optim.Adam(actors.parameters(), lr=cfg.lr, eps=cfg.adam_eps, foreach=True)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, eps=cfg.adam_eps, foreach=True)
    steps_per_update = E * cfg.rollout
    n_updates = max(1, cfg.total_steps // steps_per_update)
    start_update, env_steps, wall0, history = 0, 0, 0.0, []
    if resume:
        ck = torch.load(resume, weights_only=False)
        actors.load_state_dict(ck["actors"])
        critic.load_state_dict(ck["critic"])
        vnorm.load_state_dict(ck["vnorm"])
        opt_a.load_state_dict(ck["opt_a"])
        opt_c.load_state_dict(ck["opt_c"])
        start_update, env_steps, wall0 = ck["update"], ck["env_steps"], ck["wall_s"]
        history = ck.get("evaluations", [])
        torch.set_rng_state(ck["torch_rng"])
        np_rng.bit_generator.state = ck["np_rng"]
        log(f"resumed from {resume} at update {start_update} ({env_steps} env steps)")

    obs, state = envs.reset()
    h = torch.zeros(E, U, H)
    starts = torch.ones(E)  # 1 where the next step begins an episode
    csv_path, jsonl_path = out / "progress.csv", out / "progress.jsonl"
    csv_file = open(csv_path, "a", newline="")
    writer = None
    t0 = time.time() - wall0
    next_eval = (env_steps // cfg.eval_every + 1) * cfg.eval_every
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=n_updates * steps_per_update, initial=env_steps, unit="step", dynamic_ncols=True, smoothing=0.05)
    # The last `num_envs` finished episodes (all environments end together every T steps).
    finished = {k: deque(maxlen=cfg.num_envs) for k in ["reward", "ee", "ee_global", "associated", "ed_tx_power_w", "collisions", "arrived"]}
    last_row: dict = {}
    for update in range(start_update, n_updates):
        if cfg.anneal_lr:
            frac = 1.0 - update / n_updates
            opt_a.param_groups[0]["lr"] = frac * cfg.lr
            opt_c.param_groups[0]["lr"] = frac * cfg.critic_lr
        T = cfg.rollout
        b_obs = torch.zeros(T, E, U, envs.obs_dim)
        b_state = torch.zeros(T, E, envs.state_dim)
        b_act = torch.zeros(T, E, U, 4, dtype=torch.long)
        b_logp = torch.zeros(T, E, U)
        b_val = torch.zeros(T, E, U)
        b_rew = torch.zeros(T, E, U)
        b_done = torch.zeros(T, E)
        b_start = torch.zeros(T, E)
        b_h = torch.zeros(T, E, U, H)
        # ---- rollout (Algorithm 2, lines 6-16)
        for t in range(T):
            o = torch.from_numpy(obs)
            s = torch.from_numpy(state)
            h = h * (1.0 - starts).view(E, 1, 1)
            with torch.no_grad():
                logits, h_next = actors(o.unsqueeze(0), h)
                a, logp = sample([l.squeeze(0) for l in logits])
                v = critic(s)
                if cfg.value_norm:
                    v = vnorm.denormalize(v)
            b_obs[t], b_state[t], b_act[t], b_logp[t], b_val[t], b_h[t], b_start[t] = o, s, a, logp, v, h, starts
            obs, state, reward, done, info = envs.step(a.numpy())
            b_rew[t] = torch.from_numpy(reward)
            d = torch.from_numpy(done.astype(np.float32))
            b_done[t] = d
            starts = d
            h = h_next
            if done.any():
                idx = np.nonzero(done)[0]
                finished["reward"].extend(info["final_reward_sum"][idx])
                finished["ee"].extend(info["final_ee_mbit_per_j"][idx])
                finished["ee_global"].extend(info["final_ee_global_mbit_per_j"][idx])
                finished["associated"].extend(info["final_associated_mean"][idx])
                finished["ed_tx_power_w"].extend(info["final_ed_tx_power_w"][idx])
                finished["collisions"].extend(info["final_collisions"][idx])
                finished["arrived"].extend(info["final_arrived"][idx])
        env_steps += steps_per_update
        # ---- GAE (eqs. 30-31); a done step is terminal (the state carries t/T)
        with torch.no_grad():
            v_last = critic(torch.from_numpy(state))
            if cfg.value_norm:
                v_last = vnorm.denormalize(v_last)
            adv = torch.zeros(T, E, U)
            gae = torch.zeros(E, U)
            for t in reversed(range(T)):
                nv = v_last if t == T - 1 else b_val[t + 1]
                nonterm = (1.0 - b_done[t]).unsqueeze(-1)
                delta = b_rew[t] + cfg.gamma * nv * nonterm - b_val[t]
                gae = delta + cfg.gamma * cfg.gae_lambda * nonterm * gae
                adv[t] = gae
            ret = adv + b_val
        if cfg.value_norm:
            vnorm.update(ret)
        # ---- PPO epochs on recurrent chunks (eqs. 32-33)
        L = cfg.chunk_len
        n_chunks = T // L
        assert n_chunks * L == T, "rollout must be a multiple of chunk_len"

        def chunks(x):  # [T, E, ...] -> [L, n_chunks * E, ...]
            return x.reshape(n_chunks, L, E, *x.shape[2:]).transpose(0, 1).reshape(L, n_chunks * E, *x.shape[2:])

        c_obs, c_state, c_act, c_logp = chunks(b_obs), chunks(b_state), chunks(b_act), chunks(b_logp)
        c_adv, c_ret, c_val, c_start = chunks(adv), chunks(ret), chunks(b_val), chunks(b_start)
        c_h0 = chunks(b_h)[0]  # hidden state at each chunk's first step
        B = n_chunks * E
        mb = max(1, B // cfg.num_minibatches)
        stats = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [], "clipfrac": [], "grad_norm": []}
        for epoch in range(cfg.ppo_epochs):
            perm = torch.from_numpy(np_rng.permutation(B))
            for i in range(0, B, mb):
                j = perm[i : i + mb]
                logits, _ = actors(c_obs[:, j], c_h0[j], reset=c_start[:, j])
                logp, ent = evaluate_actions(logits, c_act[:, j])
                ratio = (logp - c_logp[:, j]).exp()
                a_mb = c_adv[:, j]
                a_mb = (a_mb - a_mb.mean()) / (a_mb.std() + 1e-8)
                pg = -torch.min(ratio * a_mb, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a_mb).mean()
                ent_mean = ent.mean()
                actor_loss = pg - cfg.entropy_coef * ent_mean
                opt_a.zero_grad()
                actor_loss.backward()
                gn = nn.utils.clip_grad_norm_(actors.parameters(), cfg.max_grad_norm)
                opt_a.step()
                v = critic(c_state[:, j])
                target = c_ret[:, j]
                old = c_val[:, j]
                if cfg.value_norm:
                    target = vnorm.normalize(target)
                    old = vnorm.normalize(old)
                v_clip = old + (v - old).clamp(-cfg.value_clip, cfg.value_clip)
                value_loss = torch.max((v - target) ** 2, (v_clip - target) ** 2).mean()
                opt_c.zero_grad()
                (cfg.value_coef * value_loss).backward()
                nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
                opt_c.step()
                with torch.no_grad():
                    lr_ = logp - c_logp[:, j]
                    stats["approx_kl"].append(float(((lr_.exp() - 1) - lr_).mean()))
                    stats["clipfrac"].append(float(((ratio - 1).abs() > cfg.clip).float().mean()))
                stats["policy_loss"].append(float(pg.detach()))
                stats["value_loss"].append(float(value_loss.detach()))
                stats["entropy"].append(float(ent_mean.detach()))
                stats["grad_norm"].append(float(gn))
        wall = time.time() - t0
        row = {
            "update": update + 1,
            "env_steps": env_steps,
            "wall_s": round(wall, 3),
            "steps_per_s": round(env_steps / max(wall, 1e-9), 1),
            "episodes": len(finished["reward"]),  # in the rolling window of the last num_envs
            "episode_return": float(np.mean(finished["reward"])) if finished["reward"] else float("nan"),
            "ee_mbit_per_j": float(np.mean(finished["ee"])) if finished["ee"] else float("nan"),
            "ee_global_mbit_per_j": float(np.mean(finished["ee_global"])) if finished["ee_global"] else float("nan"),
            "associated_mean": float(np.mean(finished["associated"])) if finished["associated"] else float("nan"),
            "ed_tx_power_w": float(np.mean(finished["ed_tx_power_w"])) if finished["ed_tx_power_w"] else float("nan"),
            "collisions": float(np.mean(finished["collisions"])) if finished["collisions"] else float("nan"),
            "arrived": float(np.mean(finished["arrived"])) if finished["arrived"] else float("nan"),
            "step_reward_mean": float(b_rew.mean()),
            **{k: float(np.mean(v)) for k, v in stats.items()},
        }
        if env_steps >= next_eval or update + 1 == n_updates:
            ev = evaluate(actors, cfg, cfg.eval_seeds)
            row.update({f"eval_{k}": v for k, v in ev["mean"].items()})
            history.append({"env_steps": env_steps, **ev["mean"]})
            next_eval = (env_steps // cfg.eval_every + 1) * cfg.eval_every
        if writer is None:
            from .runner import FIELDS

            names = [k for k in row if not k.startswith("eval_")] + [f"eval_{k}" for k in FIELDS]
            writer = csv.DictWriter(csv_file, fieldnames=names, extrasaction="ignore")
            if csv_file.tell() == 0:
                writer.writeheader()
        writer.writerow(row)
        csv_file.flush()
        with open(jsonl_path, "a") as f:
            f.write(json.dumps(row) + "\n")
        last_row = row
        if bar is not None:
            bar.update(steps_per_update)
            bar.set_postfix(ret=f"{row['episode_return']:.0f}", ee=f"{row['ee_mbit_per_j']:.2f}", vloss=f"{row['value_loss']:.3f}", arr=f"{row['arrived']:.2f}")
        if (update + 1) % cfg.checkpoint_every == 0 or update + 1 == n_updates:
            torch.save(
                {
                    "config": asdict(cfg),
                    "actors": actors.state_dict(),
                    "critic": critic.state_dict(),
                    "vnorm": vnorm.state_dict(),
                    "opt_a": opt_a.state_dict(),
                    "opt_c": opt_c.state_dict(),
                    "update": update + 1,
                    "env_steps": env_steps,
                    "wall_s": wall,
                    "torch_rng": torch.get_rng_state(),
                    "np_rng": np_rng.bit_generator.state,
                    "evaluations": history,
                    "commit": git_commit(),
                    "torch_version": torch.__version__,
                    "obs_dim": envs.obs_dim,
                    "nvec": envs.nvec,
                    "n_agents": U,
                },
                out / "checkpoint.pt",
            )
    if bar is not None:
        bar.close()
    csv_file.close()
    return {"last": last_row, "evaluations": history}


def load_actors(checkpoint: str | os.PathLike) -> tuple[Actors, dict]:
    """The actors of a checkpoint and the checkpoint itself."""
    ck = torch.load(checkpoint, weights_only=False)
    c = ck["config"]
    actors = Actors(ck["n_agents"], ck["obs_dim"], ck["nvec"], c["hidden"], share=c["share_actor"])
    actors.load_state_dict(ck["actors"])
    return actors.eval(), ck
