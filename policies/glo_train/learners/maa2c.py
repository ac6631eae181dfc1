"""MAA2C (multi-agent advantage actor-critic, EPyMARL's ``maa2c`` / ``actor_critic_learner``),
CleanRL style: one file, every hyperparameter in ``Config`` with its help line.

- GRU actors with factorised heads over [direction, speed, SF, TP] (``actor.Actors``: the same
  networks and ONNX export as GLo-MAPPO, individual parameters like EPyMARL's ``maa2c_ns``);
- a centralised critic V(s) with one value per agent's reward stream R_u (EPyMARL's
  ``cv_critic``), and its target network updated softly (tau);
- advantages are n-step TD errors against the target critic (``q_nstep``), one actor and one
  critic gradient step per batch of whole episodes, entropy bonus, rewards standardised with
  running statistics (``standardise_rewards``), Adam, gradient clipping.

Deviation from EPyMARL: the n-step sum stops at the terminal step (EPyMARL's
``add_value_last_step`` bootstraps past it); the defaults are EPyMARL's published ones
(lr 5e-4, entropy 0.01, q_nstep 5, tau 0.01, 10 episodes per batch, hidden 128, gamma 0.99).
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
from ..heads import evaluate_actions, sample
from ..loop import Progress, buffer_spec, setup
from ..networks import Critic, RunningMeanStd
from ..returns import nstep_returns
from ..runner import run_episodes
from ..storage import EpisodeBuffer

ALGORITHM = "MAA2C"
SUMMARY = "train MAA2C (EPyMARL's maa2c): GRU actors, centralised critic, n-step advantage actor-critic"


@dataclass
class Config(BaseConfig):
    num_envs: int = hp(10, "episodes per update (EPyMARL's batch_size_run = batch_size = 10)")
    lr: float = hp(5e-4, "learning rate of actors and critic (EPyMARL maa2c: 5e-4)")
    adam_eps: float = hp(1e-5, "Adam epsilon")
    gamma: float = hp(0.99, "discount factor (EPyMARL: 0.99)")
    q_nstep: int = hp(5, "steps of the n-step return before bootstrapping from the target critic (EPyMARL: 5)")
    tau: float = hp(0.01, "soft update rate of the target critic per update (EPyMARL target_update_interval_or_tau: 0.01)")
    entropy_coef: float = hp(0.01, "entropy bonus coefficient (EPyMARL maa2c: 0.01)")
    standardise_rewards: bool = hp(True, "standardise rewards with running mean and variance (EPyMARL: True)")
    max_grad_norm: float = hp(10.0, "gradient norm clip (EPyMARL grad_norm_clip: 10)")
    hidden: int = hp(128, "hidden width of actors and critic (EPyMARL maa2c: 128)")
    share_actor: bool = hp(False, "one actor shared by all UAVs (EPyMARL maa2c; default: maa2c_ns, individual actors)")


STATS = ["policy_loss", "value_loss", "entropy", "entropy_direction", "entropy_speed", "entropy_sf", "entropy_tp",
         "grad_norm", "advantage_mean"]


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print, learner: str = "maa2c") -> dict:
    """Trains MAA2C; writes out/progress.csv, out/progress.jsonl, out/checkpoint.pt."""
    out, np_rng, envs, T = setup(cfg, out)
    E, U, H = envs.n, envs.u, cfg.hidden
    actors = Actors(U, envs.obs_dim, envs.nvec, H, share=cfg.share_actor)
    critic = Critic(envs.state_dim, U, H)
    target = copy.deepcopy(critic)
    rew_ms = RunningMeanStd(U)
    opt_a = torch.optim.Adam(actors.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
    steps_per_update = E * T
    n_updates = max(1, cfg.total_steps // steps_per_update)
    modules = {"actors": actors, "critic": critic, "target": target, "rew_ms": rew_ms, "opt_a": opt_a, "opt_c": opt_c}
    prog = Progress(cfg, out, envs, steps_per_update, n_updates, learner, np_rng, resume, modules, log)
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
        rew = buf.rew
        if cfg.standardise_rewards:
            rew_ms.update(rew)
            rew = (rew - rew_ms.mean) / rew_ms.var.sqrt()
        # ---- critic: n-step targets from the target critic; the TD errors are the advantages
        with torch.no_grad():
            v_t = target(buf.state)  # V'(s_t) [T, E, U]
            next_v = torch.cat([v_t[1:], torch.zeros_like(v_t[:1])])  # V'(s_t+1); none after T
            targets = nstep_returns(rew, buf.done, next_v, cfg.gamma, cfg.q_nstep)
        v = critic(buf.state)
        td = targets - v
        value_loss = (td**2).mean()
        opt_c.zero_grad()
        value_loss.backward()
        nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
        opt_c.step()
        with torch.no_grad():
            for tp, p in zip(target.parameters(), critic.parameters()):
                tp.mul_(1 - cfg.tau).add_(cfg.tau * p)
        adv = td.detach()
        # ---- actor: one step on the whole batch, sequences from the zero state
        logits, _ = actors(buf.obs, torch.zeros(E, U, H))
        logp, ent, per_head = evaluate_actions(logits, buf.act)
        pg = -(adv * logp).mean()
        ent_mean = ent.mean()
        opt_a.zero_grad()
        (pg - cfg.entropy_coef * ent_mean).backward()
        gn = nn.utils.clip_grad_norm_(actors.parameters(), cfg.max_grad_norm)
        opt_a.step()
        stats = {"policy_loss": float(pg.detach()), "value_loss": float(value_loss.detach()), "entropy": float(ent_mean.detach()),
                 **{f"entropy_{n}": float(e.detach().mean()) for n, e in zip(["direction", "speed", "sf", "tp"], per_head)},
                 "grad_norm": float(gn), "advantage_mean": float(adv.mean())}
        row = prog.row(update, final, buf.rew)
        row.update({
            **stats,
            "lr": cfg.lr,
        })
        prog.finish(update, row, t_rollout, t_update, actors,
                    {**{k: m.state_dict() for k, m in modules.items()}})
    return prog.close()


def load_policy(path: str | os.PathLike) -> tuple[Actors, dict]:
    """The actors of a checkpoint and the checkpoint itself."""
    ck = checkpoint.load(path)
    c = ck["config"]
    actors = Actors(ck["n_agents"], ck["obs_dim"], ck["nvec"], c["hidden"], share=c["share_actor"])
    actors.load_state_dict(ck["actors"])
    return actors.eval(), ck
