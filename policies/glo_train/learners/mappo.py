"""GLo-MAPPO (Sec. VI, Algorithm 2, eqs. 30-33, Table V), CleanRL style: one learner, one file,
every hyperparameter in ``Config`` with its help line (``glo-train mappo --help``).

- one GRU actor per UAV (individual parameters as in the paper; ``share_actor`` for parameter
  sharing), factorised categorical heads over [direction, speed, SF, TP];
- one centralised critic V_mu(s) on the global state with one value per agent's reward stream
  (R_u, eq. 28), value normalisation as the official MAPPO does it (running mean/std of the
  returns; the critic predicts normalised values, the stored predictions are its raw outputs);
- GAE (eqs. 30-31, ``returns.gae``), the clipped surrogate with entropy bonus (eq. 32) and the
  clipped value loss (eq. 33); recurrent training on data chunks, minibatches and epochs with an
  early stop on the approximate KL, gradient clipping, orthogonal initialisation, Adam.

Rollouts are whole episodes (``runner.run_episodes``): every update collects one episode of T
steps in each of ``num_envs`` environments (``envs.Episodes``), so every phase of the mission
(the flight out, the hover, the flight home and the terminal step) is in every update.

``independent = True`` is IPPO (``glo-train ippo``): each agent's critic sees only its own
observation, V(o_u), instead of the global state.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .. import checkpoint
from ..actor import Actors
from ..config import BaseConfig, hp
from ..heads import evaluate_actions, sample
from ..loop import Progress, buffer_spec, setup
from ..networks import Critic, ValueNorm
from ..returns import gae
from ..runner import run_episodes
from ..storage import EpisodeBuffer, chunks

ALGORITHM = "GLo-MAPPO"
SUMMARY = "train GLo-MAPPO (Sec. VI, Algorithm 2): GRU actors, centralised critic, PPO"


@dataclass
class Config(BaseConfig):
    # optimisation (paper, Table V: lr 0.003, clip 0.2, gamma 0.9, entropy 0.001, Adam)
    lr: float = hp(1e-3, "actor learning rate (paper: 3e-3)")
    critic_lr: float = hp(1e-3, "critic learning rate (paper: 3e-3)")
    anneal_lr: bool = hp(True, "anneal both learning rates linearly to 0")
    adam_eps: float = hp(1e-5, "Adam epsilon")
    gamma: float = hp(0.99, "discount factor (paper: 0.9, which hides the terminal penalty beyond ~20 steps)")
    gae_lambda: float = hp(0.95, "GAE lambda (eq. 30)")
    clip: float = hp(0.2, "PPO ratio clip epsilon (eq. 32; paper 0.2)")
    value_clip: float = hp(0.2, "value clip (eq. 33), in normalised value units")
    entropy_coef: float = hp(0.01, "entropy bonus coefficient (paper: 0.001)")
    entropy_anneal: bool = hp(True, "anneal the entropy coefficient linearly to 0, so that the greedy policy flown at the end matches the sampled one that learned")
    value_coef: float = hp(1.0, "value loss coefficient")
    ppo_epochs: int = hp(5, "passes over each update's data (fewer, or more envs an update, learn the mission later: results/bench/README.md)")
    num_minibatches: int = hp(4, "minibatches per epoch (of recurrent chunks)")
    chunk_len: int = hp(10, "recurrent data chunk length (MAPPO's data_chunk_length); must divide T")
    max_grad_norm: float = hp(10.0, "gradient norm clip")
    value_norm: bool = hp(True, "normalise value targets with running statistics (MAPPO's ValueNorm)")
    target_kl: float = hp(0.02, "stop the epochs of an update once the approximate KL exceeds 1.5 x this (0: never)")
    # networks
    hidden: int = hp(128, "hidden width of actors and critic (paper: 128)")
    share_actor: bool = hp(False, "one actor shared by all UAVs (the paper: individual actors)")
    independent: bool = hp(False, "IPPO: each agent's critic sees only its own observation (no centralised state)")


STATS = ["policy_loss", "value_loss", "entropy", "entropy_direction", "entropy_speed", "entropy_sf", "entropy_tp",
         "approx_kl", "clipfrac", "grad_norm"]


def critic_input(cfg: Config, state: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """What the critic sees: the global state [.., S] (MAPPO), or each agent's observation
    [.., U, D] (IPPO, one value per agent from its own observation)."""
    return obs if cfg.independent else state


def values(cfg: Config, critic: Critic, state: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """The critic's outputs [..., U]: V(s) per agent, or V_u(o_u) (IPPO: the agent's own output)."""
    if not cfg.independent:
        return critic(state)
    v = critic(obs)  # [..., U, U]: agent u reads output u
    return torch.diagonal(v, dim1=-2, dim2=-1)


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print, learner: str = "mappo") -> dict:
    """Trains GLo-MAPPO (IPPO with ``cfg.independent``); writes out/progress.csv,
    out/progress.jsonl, out/checkpoint.pt."""
    out, np_rng, envs, T = setup(cfg, out)
    E, U, H = envs.n, envs.u, cfg.hidden
    L = cfg.chunk_len
    if T % L:
        raise ValueError(f"chunk_len ({L}) must divide the episode length T = {T}")
    actors = Actors(U, envs.obs_dim, envs.nvec, H, share=cfg.share_actor)
    critic = Critic(envs.obs_dim if cfg.independent else envs.state_dim, U, H)
    vnorm = ValueNorm(U)
    opt_a = torch.optim.Adam(actors.parameters(), lr=cfg.lr, eps=cfg.adam_eps, foreach=True)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, eps=cfg.adam_eps, foreach=True)
    modules = {"actors": actors, "critic": critic, "vnorm": vnorm, "opt_a": opt_a, "opt_c": opt_c}
    steps_per_update = E * T
    n_updates = max(1, cfg.total_steps // steps_per_update)
    prog = Progress(cfg, out, envs, steps_per_update, n_updates, learner, np_rng, resume, modules, log)
    n_chunks = T // L
    for update in range(prog.start_update, n_updates):
        frac = 1.0 - update / n_updates
        if cfg.anneal_lr:
            opt_a.param_groups[0]["lr"] = frac * cfg.lr
            opt_c.param_groups[0]["lr"] = frac * cfg.critic_lr
        ent_coef = cfg.entropy_coef * (frac if cfg.entropy_anneal else 1.0)
        buf = EpisodeBuffer(T, E, buffer_spec(
            envs,
            logp=((U,), torch.float32),
            vraw=((U,), torch.float32),  # the critic's outputs (normalised values) at collection
            val=((U,), torch.float32),  # the same, denormalised with the statistics of that time
            h=((U, H), torch.float32),
        ))
        # ---- rollout: one whole episode per environment (Algorithm 2, lines 6-16)
        t_rollout = time.time()
        h = torch.zeros(E, U, H)

        def act(t, o, s):
            nonlocal h
            logits, h_next = actors(o.unsqueeze(0), h)
            a, logp = sample([l.squeeze(0) for l in logits])
            extra = {"logp": logp, "h": h}
            h = h_next
            return a, extra

        final = run_episodes(envs, buf, update, act)
        # The critic on every state of the rollout in one call (it does not change during the
        # rollout, so this is what it would have said at each step).
        with torch.inference_mode():
            vr = values(cfg, critic, buf.state, buf.obs)
            buf.vraw.copy_(vr)
            buf.val.copy_(vnorm.denormalize(vr) if cfg.value_norm else vr)
        prog.env_steps += steps_per_update
        t_update = time.time()
        # ---- GAE (eqs. 30-31); the last step of an episode is terminal (the state carries t/T)
        with torch.no_grad():
            adv, ret = gae(buf.rew, buf.val, buf.done, torch.zeros(E, U), cfg.gamma, cfg.gae_lambda)
        if cfg.value_norm:
            vnorm.update(ret)
        # ---- PPO epochs on recurrent chunks (eqs. 32-33)
        c_obs, c_state, c_act, c_logp = chunks(buf.obs, L), chunks(buf.state, L), chunks(buf.act, L), chunks(buf.logp, L)
        c_adv, c_ret, c_vraw = chunks(adv, L), chunks(ret, L), chunks(buf.vraw, L)
        c_h0 = chunks(buf.h, L)[0]  # hidden state at each chunk's first step (zero at t = 0)
        B = n_chunks * E
        mb = max(1, B // cfg.num_minibatches)
        stats = {k: [] for k in STATS}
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
                v = values(cfg, critic, c_state[:, j], c_obs[:, j])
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
            y, pred = ret.flatten(), buf.val.flatten()
            explained_var = float(1 - (y - pred).var() / y.var().clamp(min=1e-8))
        row = prog.row(update, final, buf.rew)
        row.update({
            **{k: float(np.mean(v)) for k, v in stats.items()},
            "epochs": epochs_run,
            "kl_stop": int(stopped),
            "explained_variance": explained_var,
            "lr": opt_a.param_groups[0]["lr"],
            "entropy_coef": ent_coef,
        })
        prog.finish(update, row, t_rollout, t_update, actors, {k: m.state_dict() for k, m in modules.items()})
    return prog.close()


def load_policy(path: str | os.PathLike) -> tuple[Actors, dict]:
    """The actors of a checkpoint and the checkpoint itself."""
    ck = checkpoint.load(path)
    c = ck["config"]
    actors = Actors(ck["n_agents"], ck["obs_dim"], ck["nvec"], c["hidden"], share=c["share_actor"])
    actors.load_state_dict(ck["actors"])
    return actors.eval(), ck


load_actors = load_policy
