"""COMA (counterfactual multi-agent policy gradients, Foerster et al. 2018; EPyMARL's ``coma`` /
``coma_learner``), CleanRL style: one file, every hyperparameter in ``Config`` with its help line.

- GRU actors with factorised heads over [direction, speed, SF, TP] (``actor.Actors``, exported
  and flown like GLo-MAPPO's); the joint policy over the 3,060 flat actions is their product;
- a centralised critic Q(s, o_u, a_-u, u) over agent u's 3,060 flat actions
  (``networks.ComaCritic``), trained on n-step targets (``q_nstep``) of the team reward (eq. 29)
  bootstrapped from a target critic at the next taken actions, copied every
  ``target_update_interval`` critic steps;
- the counterfactual advantage A_u = Q(s, a) - sum_a' pi_u(a') Q(s, (a_-u, a')) in the policy
  gradient, with an entropy bonus; one critic and one actor step per batch of whole episodes,
  rewards standardised with running statistics, Adam, gradient clipping.

Defaults are EPyMARL's coma.yaml (lr 3e-4, entropy 0.001, q_nstep 10, target every 200 critic
steps, 10 episodes per batch, hidden 64 for the actors, 128 for the critic). Deviations: the other
agents' actions enter the critic one-hot per component (4 x 34 inputs) rather than one-hot over
3,060, which carries the same information; the n-step sum stops at the terminal step.
"""

from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass

import torch
from torch import nn

from .. import checkpoint
from ..actor import Actors
from ..config import BaseConfig, hp
from ..flat import flat_len, joint_log_probs, to_flat
from ..heads import evaluate_actions, sample
from ..loop import Progress, buffer_spec, setup
from ..networks import ComaCritic, RunningMeanStd
from ..returns import nstep_returns
from ..runner import run_episodes
from ..storage import EpisodeBuffer

ALGORITHM = "COMA"
SUMMARY = "train COMA (EPyMARL's coma): GRU actors, counterfactual baseline from a central Q critic"


@dataclass
class Config(BaseConfig):
    num_envs: int = hp(10, "episodes per update (EPyMARL's batch_size_run = batch_size = 10)")
    lr: float = hp(3e-4, "learning rate of actors and critic (EPyMARL coma: 3e-4)")
    gamma: float = hp(0.99, "discount factor (EPyMARL: 0.99)")
    q_nstep: int = hp(10, "steps of the n-step critic target (EPyMARL coma: 10)")
    target_update_interval: int = hp(200, "critic steps between target critic copies (EPyMARL: 200)")
    entropy_coef: float = hp(0.001, "entropy bonus coefficient (EPyMARL coma: 0.001)")
    standardise_rewards: bool = hp(True, "standardise the team reward with running mean and variance (EPyMARL: True)")
    max_grad_norm: float = hp(10.0, "gradient norm clip (EPyMARL grad_norm_clip: 10)")
    hidden: int = hp(64, "hidden width of the actors (EPyMARL coma hidden_dim: 64)")
    critic_hidden: int = hp(128, "hidden width of the critic (EPyMARL's COMACritic: 128)")
    share_actor: bool = hp(False, "one actor shared by all UAVs (EPyMARL coma; default: individual actors, coma_ns)")


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print, learner: str = "coma") -> dict:
    """Trains COMA; writes out/progress.csv, out/progress.jsonl, out/checkpoint.pt."""
    out, np_rng, envs, T = setup(cfg, out)
    E, U, H = envs.n, envs.u, cfg.hidden
    A = flat_len(envs.nvec)
    actors = Actors(U, envs.obs_dim, envs.nvec, H, share=cfg.share_actor)
    critic = ComaCritic(envs.state_dim, envs.obs_dim, U, envs.nvec, A, cfg.critic_hidden)
    target = copy.deepcopy(critic)
    rew_ms = RunningMeanStd(1)
    opt_a = torch.optim.Adam(actors.parameters(), lr=cfg.lr)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.lr)
    steps_per_update = E * T
    n_updates = max(1, cfg.total_steps // steps_per_update)
    modules = {"actors": actors, "critic": critic, "target": target, "rew_ms": rew_ms, "opt_a": opt_a, "opt_c": opt_c}
    prog = Progress(cfg, out, envs, steps_per_update, n_updates, learner, np_rng, resume, modules, log)
    critic_steps, last_target = prog.extra.get("critic_steps", 0), prog.extra.get("last_target", 0)
    for update in range(prog.start_update, n_updates):
        buf = EpisodeBuffer(T, E, buffer_spec(envs))
        t_rollout = time.time()
        h = torch.zeros(E, U, H)

        def act(t, o, s):
            nonlocal h
            logits, h = actors(o.unsqueeze(0), h)
            a, _ = sample([l.squeeze(0) for l in logits])
            return a, {}

        final = run_episodes(envs, buf, update, act)
        prog.env_steps += steps_per_update
        t_update = time.time()
        r = buf.rew.sum(-1)  # team reward [T, E]
        if cfg.standardise_rewards:
            rew_ms.update(r.reshape(-1, 1))
            r = (r - rew_ms.mean) / rew_ms.var.sqrt()
        flat = to_flat(buf.act, envs.nvec)  # [T, E, U]
        # ---- critic: Q(s_t, a_t) per agent against n-step targets from the target critic
        with torch.no_grad():
            tq = target.q_of(target.features(buf.state, buf.obs, buf.act), flat)  # Q'(s_t, a_t) [T, E, U]
            next_q = torch.cat([tq[1:], torch.zeros_like(tq[:1])])
            y = nstep_returns(r.unsqueeze(-1).expand(-1, -1, U), buf.done, next_q, cfg.gamma, cfg.q_nstep)
        z = critic.features(buf.state, buf.obs, buf.act)  # [T, E, U, critic_hidden]
        q_taken = critic.q_of(z, flat)
        value_loss = ((q_taken - y) ** 2).mean()
        opt_c.zero_grad()
        value_loss.backward()
        nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
        # ---- actor: counterfactual advantage (the critic's Q before its step)
        logits, _ = actors(buf.obs, torch.zeros(E, U, H))
        logp, ent, per_head = evaluate_actions(logits, buf.act)
        with torch.no_grad():
            pi = joint_log_probs([l.detach() for l in logits]).exp()  # [T, E, U, A]
            baseline = critic.expected_q(z.detach(), pi)
            adv = q_taken.detach() - baseline
        opt_c.step()
        critic_steps += 1
        if critic_steps - last_target >= cfg.target_update_interval:
            target.load_state_dict(critic.state_dict())
            last_target = critic_steps
        pg = -(adv * logp).mean()
        ent_mean = ent.mean()
        opt_a.zero_grad()
        (pg - cfg.entropy_coef * ent_mean).backward()
        gn = nn.utils.clip_grad_norm_(actors.parameters(), cfg.max_grad_norm)
        opt_a.step()
        stats = {"policy_loss": float(pg.detach()), "value_loss": float(value_loss.detach()), "entropy": float(ent_mean.detach()),
                 **{f"entropy_{n}": float(e.detach().mean()) for n, e in zip(["direction", "speed", "sf", "tp"], per_head)},
                 "grad_norm": float(gn), "advantage_mean": float(adv.mean()), "q_taken_mean": float(q_taken.detach().mean())}
        row = prog.row(update, final, buf.rew)
        row.update({
            **stats,
            "lr": cfg.lr,
        })
        prog.finish(update, row, t_rollout, t_update, actors,
                    {**{k: m.state_dict() for k, m in modules.items()}, "critic_steps": critic_steps, "last_target": last_target})
    return prog.close()


def load_policy(path: str | os.PathLike) -> tuple[Actors, dict]:
    """The actors of a checkpoint and the checkpoint itself."""
    ck = checkpoint.load(path)
    c = ck["config"]
    actors = Actors(ck["n_agents"], ck["obs_dim"], ck["nvec"], c["hidden"], share=c["share_actor"])
    actors.load_state_dict(ck["actors"])
    return actors.eval(), ck
