"""GLo-MAPPO (Sec. VI, Algorithm 2, eqs. 30-33, Table V), CleanRL style: one learner, one file,
every hyperparameter in ``Config`` with its help line (``glo-train mappo --help``).

- one GRU actor per UAV (individual parameters as in the paper; ``share_actor`` for parameter
  sharing), factorised categorical heads over [direction, speed, SF, TP];
- one centralised critic V_mu(s) on the global state with one value per agent's reward stream
  (R_u, eq. 28), value normalisation as the official MAPPO does it (running mean/std of the
  returns; the critic predicts normalised values, the stored predictions are its raw outputs);
- GAE (eqs. 30-31, ``gae``), the clipped surrogate with entropy bonus (eq. 32) and the clipped
  value loss (eq. 33); recurrent training on data chunks, minibatches and epochs with an early
  stop on the approximate KL, gradient clipping, orthogonal initialisation, Adam.

Rollouts are whole episodes: every update collects one episode of T steps in each of
``num_envs`` environments, so every phase of the mission (the flight out, the hover, the
flight home and the terminal step) is in every update. With ``layouts = 0`` each environment
flies a fresh ED layout every episode (scenario seeds 1,000,000 x seed + k, disjoint from the
evaluation seeds); ``layouts = K`` cycles the fixed seeds seed .. seed + K - 1.

The return-to-home failsafe (``mobility.return_to_home``) is refused during training: it would
replace the sampled move, and the learner must be credited with the move that was flown.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

import glo_env

from .actor import Actors, orthogonal_init
from .runner import FIELDS, evaluate, scenario_sets

LAYOUT_SEED_BASE = 1_000_000  # fresh training layouts: LAYOUT_SEED_BASE * seed + k


def _f(default, help: str, **kw):
    """A Config field with its --help line."""
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class Config:
    # scenario
    uavs: int = _f(2, "U, the number of UAVs (uav.count)")
    eds: int = _f(50, "V, the number of EDs (ed.count)")
    seed: int = _f(7, "training seed: torch, numpy and the training layouts (paper seeds: 7, 41, 233, 490, 688)")
    preset: str = _f("mission", "reward/observation preset of the scenario: mission, paper, or none (README)")
    sets: list[str] = _f([], "extra scenario overrides KEY=VALUE, applied after the preset")
    layouts: int = _f(0, "training ED layouts: 0 = a fresh layout per environment and episode; K = seeds seed..seed+K-1")
    # budget and rollouts
    total_steps: int = _f(2_000_000, "environment steps to train for (one step of n envs counts n)")
    num_envs: int = _f(16, "environments per update, each flying one whole episode")
    rollout: int = _f(0, "steps per environment and update: 0 = the episode length T (rollouts are whole episodes)")
    # optimisation (paper, Table V: lr 0.003, clip 0.2, gamma 0.9, entropy 0.001, Adam)
    lr: float = _f(1e-3, "actor learning rate (paper: 3e-3)")
    critic_lr: float = _f(1e-3, "critic learning rate (paper: 3e-3)")
    anneal_lr: bool = _f(True, "anneal both learning rates linearly to 0")
    adam_eps: float = _f(1e-5, "Adam epsilon")
    gamma: float = _f(0.99, "discount factor (paper: 0.9, which hides the terminal penalty beyond ~20 steps)")
    gae_lambda: float = _f(0.95, "GAE lambda (eq. 30)")
    clip: float = _f(0.2, "PPO ratio clip epsilon (eq. 32; paper 0.2)")
    value_clip: float = _f(0.2, "value clip (eq. 33), in normalised value units")
    entropy_coef: float = _f(0.01, "entropy bonus coefficient (paper: 0.001)")
    entropy_anneal: bool = _f(True, "anneal the entropy coefficient linearly to 0, so that the greedy policy flown at the end matches the sampled one that learned")
    value_coef: float = _f(1.0, "value loss coefficient")
    ppo_epochs: int = _f(5, "passes over each update's data")
    num_minibatches: int = _f(4, "minibatches per epoch (of recurrent chunks)")
    chunk_len: int = _f(10, "recurrent data chunk length (MAPPO's data_chunk_length); must divide T")
    max_grad_norm: float = _f(10.0, "gradient norm clip")
    value_norm: bool = _f(True, "normalise value targets with running statistics (MAPPO's ValueNorm)")
    target_kl: float = _f(0.02, "stop the epochs of an update once the approximate KL exceeds 1.5 x this (0: never)")
    # networks
    hidden: int = _f(128, "hidden width of actors and critic (paper: 128)")
    share_actor: bool = _f(False, "one actor shared by all UAVs (the paper: individual actors)")
    # evaluation, logging
    eval_every: int = _f(100_000, "environment steps between greedy evaluations")
    eval_seeds: list[int] = _f([1001, 1002, 1003, 1004, 1005], "held-out scenario seeds of the greedy evaluations")
    checkpoint_every: int = _f(20, "updates between checkpoints")
    threads: int = _f(1, "torch threads: on 2 cores one thread is fastest for these small nets")
    progress: bool = _f(True, "show a progress bar")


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


class Episodes:
    """``num_envs`` environments that each fly one whole episode per update, on the layouts of
    ``Config.layouts`` (one ``glo_env.VecEnv`` of one environment per layout seed)."""

    def __init__(self, cfg: Config):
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

    def reset(self, update: int):
        self.vecs = [glo_env.VecEnv(1, seed=s, sets=self.sets) for s in self.layout_seeds(update)]
        outs = [v.reset() for v in self.vecs]
        return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])

    def step(self, actions: np.ndarray):
        outs = [v.step(actions[k : k + 1]) for k, v in enumerate(self.vecs)]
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
    """Summed log-probability of the taken actions, summed entropy of the heads, and the entropy
    of each head."""
    logp, ent, per_head = 0.0, 0.0, []
    for k, l in enumerate(logits):
        lp = torch.log_softmax(l, -1)
        logp = logp + lp.gather(-1, actions[..., k].unsqueeze(-1)).squeeze(-1)
        e = -(lp.exp() * lp).sum(-1)
        ent = ent + e
        per_head.append(e)
    return logp, ent, per_head


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_value: torch.Tensor, gamma: float, lam: float):
    """Generalised advantage estimates (eqs. 30-31): delta_t = r_t + gamma V(s_t+1) (1 - d_t) -
    V(s_t), A_t = sum_l (gamma lambda)^l delta_t+l, over [T, E, U] tensors (dones [T, E]); returns
    (advantages, returns = advantages + values)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    acc = torch.zeros_like(rewards[0])
    for t in reversed(range(T)):
        nv = last_value if t == T - 1 else values[t + 1]
        nonterm = (1.0 - dones[t]).unsqueeze(-1)
        delta = rewards[t] + gamma * nv * nonterm - values[t]
        acc = delta + gamma * lam * nonterm * acc
        adv[t] = acc
    return adv, adv + values


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print) -> dict:
    """Trains GLo-MAPPO; writes out/progress.csv, out/progress.jsonl, out/checkpoint.pt."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    np_rng = np.random.default_rng(cfg.seed)
    envs = Episodes(cfg)
    E, U, H = envs.n, envs.u, cfg.hidden
    T = cfg.rollout or envs.steps
    if T != envs.steps:
        raise ValueError(f"rollout ({cfg.rollout}) must be 0 or the episode length T = {envs.steps}: rollouts are whole episodes")
    L = cfg.chunk_len
    if T % L:
        raise ValueError(f"chunk_len ({L}) must divide the episode length T = {T}")
    actors = Actors(U, envs.obs_dim, envs.nvec, H, share=cfg.share_actor)
    critic = Critic(envs.state_dim, U, H)
    vnorm = ValueNorm(U)
    opt_a = torch.optim.Adam(actors.parameters(), lr=cfg.lr, eps=cfg.adam_eps, foreach=True)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, eps=cfg.adam_eps, foreach=True)
    steps_per_update = E * T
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

    csv_path, jsonl_path = out / "progress.csv", out / "progress.jsonl"
    csv_file = open(csv_path, "a", newline="")
    writer = None
    t0 = time.time() - wall0
    next_eval = (env_steps // cfg.eval_every + 1) * cfg.eval_every
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=n_updates * steps_per_update, initial=env_steps, unit="step", dynamic_ncols=True, smoothing=0.05)
    last_row: dict = {}
    n_chunks = T // L
    for update in range(start_update, n_updates):
        frac = 1.0 - update / n_updates
        if cfg.anneal_lr:
            opt_a.param_groups[0]["lr"] = frac * cfg.lr
            opt_c.param_groups[0]["lr"] = frac * cfg.critic_lr
        ent_coef = cfg.entropy_coef * (frac if cfg.entropy_anneal else 1.0)
        b_obs = torch.zeros(T, E, U, envs.obs_dim)
        b_state = torch.zeros(T, E, envs.state_dim)
        b_act = torch.zeros(T, E, U, 4, dtype=torch.long)
        b_logp = torch.zeros(T, E, U)
        b_vraw = torch.zeros(T, E, U)  # the critic's outputs (normalised values) at collection
        b_val = torch.zeros(T, E, U)  # the same, denormalised with the statistics of that time
        b_rew = torch.zeros(T, E, U)
        b_done = torch.zeros(T, E)
        b_h = torch.zeros(T, E, U, H)
        # ---- rollout: one whole episode per environment (Algorithm 2, lines 6-16)
        t_rollout = time.time()
        obs, state = envs.reset(update)
        h = torch.zeros(E, U, H)
        final = {}
        for t in range(T):
            o = torch.from_numpy(obs)
            s = torch.from_numpy(state)
            with torch.no_grad():
                logits, h_next = actors(o.unsqueeze(0), h)
                a, logp = sample([l.squeeze(0) for l in logits])
                vr = critic(s)
                v = vnorm.denormalize(vr) if cfg.value_norm else vr
            b_obs[t], b_state[t], b_act[t], b_logp[t], b_vraw[t], b_val[t], b_h[t] = o, s, a, logp, vr, v, h
            obs, state, reward, done, info = envs.step(a.numpy())
            b_rew[t] = torch.from_numpy(reward)
            b_done[t] = torch.from_numpy(done.astype(np.float32))
            h = h_next
            if t == T - 1:
                if not done.all():
                    raise RuntimeError("an episode did not end at T")
                final = {k: float(np.mean(info[v])) for k, v in FIELDS.items()}
        env_steps += steps_per_update
        t_update = time.time()
        # ---- GAE (eqs. 30-31); the last step of an episode is terminal (the state carries t/T)
        with torch.no_grad():
            adv, ret = gae(b_rew, b_val, b_done, torch.zeros(E, U), cfg.gamma, cfg.gae_lambda)
        if cfg.value_norm:
            vnorm.update(ret)
        # ---- PPO epochs on recurrent chunks (eqs. 32-33)

        def chunks(x):  # [T, E, ...] -> [L, n_chunks * E, ...]
            return x.reshape(n_chunks, L, E, *x.shape[2:]).transpose(0, 1).reshape(L, n_chunks * E, *x.shape[2:])

        c_obs, c_state, c_act, c_logp = chunks(b_obs), chunks(b_state), chunks(b_act), chunks(b_logp)
        c_adv, c_ret, c_vraw = chunks(adv), chunks(ret), chunks(b_vraw)
        c_h0 = chunks(b_h)[0]  # hidden state at each chunk's first step (zero at t = 0)
        B = n_chunks * E
        mb = max(1, B // cfg.num_minibatches)
        stats = {k: [] for k in ["policy_loss", "value_loss", "entropy", "entropy_direction", "entropy_speed",
                                 "entropy_sf", "entropy_tp", "approx_kl", "clipfrac", "grad_norm"]}
        epochs_run, stopped = 0, False
        for epoch in range(cfg.ppo_epochs):
            perm = torch.from_numpy(np_rng.permutation(B))
            for i in range(0, B, mb):
                j = perm[i : i + mb]
                logits, _ = actors(c_obs[:, j], c_h0[j])
                logp, ent, per_head = evaluate_actions(logits, c_act[:, j])
                log_ratio = logp - c_logp[:, j]
                ratio = log_ratio.exp()
                a_mb = c_adv[:, j]
                a_mb = (a_mb - a_mb.mean()) / (a_mb.std() + 1e-8)
                pg = -torch.min(ratio * a_mb, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a_mb).mean()
                ent_mean = ent.mean()
                actor_loss = pg - ent_coef * ent_mean
                opt_a.zero_grad()
                actor_loss.backward()
                gn = nn.utils.clip_grad_norm_(actors.parameters(), cfg.max_grad_norm)
                opt_a.step()
                v = critic(c_state[:, j])
                target = vnorm.normalize(c_ret[:, j]) if cfg.value_norm else c_ret[:, j]
                old = c_vraw[:, j]
                v_clip = old + (v - old).clamp(-cfg.value_clip, cfg.value_clip)
                value_loss = torch.max((v - target) ** 2, (v_clip - target) ** 2).mean()
                opt_c.zero_grad()
                (cfg.value_coef * value_loss).backward()
                nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
                opt_c.step()
                with torch.no_grad():
                    kl = float(((ratio - 1) - log_ratio).mean())
                    stats["approx_kl"].append(kl)
                    stats["clipfrac"].append(float(((ratio - 1).abs() > cfg.clip).float().mean()))
                stats["policy_loss"].append(float(pg.detach()))
                stats["value_loss"].append(float(value_loss.detach()))
                stats["entropy"].append(float(ent_mean.detach()))
                for name, e in zip(["direction", "speed", "sf", "tp"], per_head):
                    stats[f"entropy_{name}"].append(float(e.detach().mean()))
                stats["grad_norm"].append(float(gn))
                if cfg.target_kl > 0 and kl > 1.5 * cfg.target_kl:
                    stopped = True
                    break
            epochs_run += 1
            if stopped:
                break
        with torch.no_grad():
            y, pred = ret.flatten(), b_val.flatten()
            explained_var = float(1 - (y - pred).var() / y.var().clamp(min=1e-8))
        wall = time.time() - t0
        row = {
            "update": update + 1,
            "env_steps": env_steps,
            "wall_s": round(wall, 3),
            "steps_per_s": round(env_steps / max(wall, 1e-9), 1),
            "episodes": E,
            "episode_return": final["reward_sum"],
            **{k: final[k] for k in FIELDS if k != "reward_sum"},
            "step_reward_mean": float(b_rew.mean()),
            **{k: float(np.mean(v)) for k, v in stats.items()},
            "epochs": epochs_run,
            "kl_stop": int(stopped),
            "explained_variance": explained_var,
            "lr": opt_a.param_groups[0]["lr"],
            "entropy_coef": ent_coef,
            "rollout_s": round(t_update - t_rollout, 3),
            "update_s": round(time.time() - t_update, 3),
        }
        if env_steps >= next_eval or update + 1 == n_updates:
            ev = evaluate(actors, cfg, cfg.eval_seeds)
            row.update({f"eval_{k}": v for k, v in ev["mean"].items()})
            history.append({"env_steps": env_steps, **ev["mean"]})
            next_eval = (env_steps // cfg.eval_every + 1) * cfg.eval_every
        if writer is None:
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
            bar.set_postfix(ret=f"{row['episode_return']:.0f}", served=f"{row['associated_mean']:.1f}",
                            arr=f"{row['arrived']:.2f}", kl=f"{row['approx_kl']:.3f}", ent=f"{row['entropy']:.2f}")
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
